"""The "real robot" stand-in: a finer simulation of the learning model, with seeded perturbations the
learning code is never told.

``RealityGap.draw(seed, severity)`` draws, once per seed, how the robot a result is tested on differs from
the model it was learned on. It differs in fidelity (``REFERENCE`` physics: 1-ms steps, implicitfast, a converged
solver, instead of ``FAST``), in its servos (each one varied around the datasheet servo of ``sim.servo``), its bus,
its sensors, its body and its floor. ``SEVERITY`` multiplies the magnitude of every perturbation: 0 is the
learning model at reference physics, 1 the defaults below, 2 twice as far. Factors are drawn log-uniformly
between their bounds (``x e^(s u)``, u uniform in ln lo .. ln hi: always positive), amounts uniformly and
then times s.

=======================  ===================================  ========================================
perturbation             at severity 1                        drawn
=======================  ===================================  ========================================
servo P gain             x 1/1.6 .. 1.6                       per servo
servo stall torque       x 1/1.8 .. 1.1 (kp with it)          per servo
servo no-load speed      x 1/1.5 .. 1.1                       per servo
servo deadband           1 .. 6 encoder ticks (0.09-0.5 deg)  per servo
gear backlash            1 .. 3 x the datasheet's play        per servo
bus latency              10 .. 45 ms                          per robot
bus jitter               0 .. 16 ms more                      per transaction
joint reading noise      sigma 1 tick (0.088 deg)             per joint and physics step
odometry noise           sigma 1 cm on x, y; 0.01 rad on yaw  per reading
floor friction           x 1/1.5 .. 1.5                       per robot (every floor contact)
masses                   x 1/1.25 .. 1.25                     per body
centre of mass           +-2 cm in x and y                    torso (a quarter of its mass moved)
floor slope              0 .. 1.5 deg, any direction          per robot (gravity tilted)
floor stiffness          solref time constant x 1/2 .. 2      per robot
floor damping            solref damping ratio x 1/1.3 .. 1.3  per robot
floor hardness           solimp 1 - d x 1/2 .. 2              per robot
=======================  ===================================  ========================================

Stall torque and speed lean low: the e-Manual's stall torque is a transient peak, above the highest torque
of its own torque-speed graph, and a battery sags below the datasheet's 12 V. The magnitudes go beyond
datasheet tolerances on purpose: they stand for everything a simulation leaves out, and are calibrated with
``bench/bench_reality_gap.py`` against what the thesis saw on its physical robot (a simulator's best gaits
lose a large part of their performance, and IT&E needs a few trials even undamaged).

Per-part draws are indexed by the part's place in the robot's layout, so damage (a removed leg) never
shifts the others' values. Delays are whole physics steps, in the order the commands were sent (a bus
delivers in order), and the k-th transaction after a reset gets the same delay on every simulator of one
robot (``CommandDelays``), so the HAL robot, the emulated one and the batched simulator agree. Sensor
noise is seeded by the robot's own seed (``sim.make_robot(seed=...)``); batched episodes report ground
truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from hal.errors import AdaptError
from sim.physics import REFERENCE, PhysicsSettings
from sim.servo import TICK, Servo

GAIN_RANGE = (1 / 1.6, 1.6)  # factors: drawn log-uniformly between the bounds
TORQUE_RANGE = (1 / 1.8, 1.1)
SPEED_RANGE = (1 / 1.5, 1.1)
FRICTION_RANGE = (1 / 1.5, 1.5)
MASS_RANGE = (1 / 1.25, 1.25)
TIMECONST_RANGE = (1 / 2, 2.0)
DAMPRATIO_RANGE = (1 / 1.3, 1.3)
IMPEDANCE_RANGE = (1 / 2, 2.0)
DEADBAND_RANGE = (1 * TICK, 6 * TICK)  # amounts: drawn uniformly, then times the severity
BACKLASH_RANGE = (1.0, 3.0)  # multiples of the datasheet's play
LATENCY_RANGE = (0.010, 0.045)
JITTER = 0.016
COM_OFFSET = 0.02
SLOPE = math.radians(1.5)
JOINT_SIGMA = TICK
ODOMETRY_POSITION_SIGMA = 0.01
ODOMETRY_YAW_SIGMA = 0.01
COM_SHARE = 0.25  # of the torso's mass moved to shift its centre of mass (a battery, the electronics)
MAX_SEVERITY = 10.0
MAX_SEED = 2**32 - 1
_MAX_DRAWS = 64
_JITTER_BLOCK = 1024


class RealityGapError(AdaptError, ValueError):
    """A reality gap that cannot be drawn."""

    hint = "write SEED[:SEVERITY], e.g. 3 or 3:1.5; SEVERITY defaults to 1, and 0 is the learning model at reference physics"


def parse(text: str) -> tuple[int, float]:
    """``"SEED[:SEVERITY]"`` -> (seed, severity)."""
    seed_text, sep, severity_text = str(text).strip().partition(":")
    try:
        seed = int(seed_text)
    except ValueError:
        raise RealityGapError(f"expected a reality gap SEED[:SEVERITY] with a whole-number seed, got {text!r}") from None
    severity = 1.0
    if sep:
        try:
            severity = float(severity_text)
        except ValueError:
            raise RealityGapError(f"expected a reality gap SEED[:SEVERITY] with a numeric severity, got {text!r}") from None
    check(seed, severity)
    return seed, severity


def canonical(seed: int, severity: float) -> int | str:
    """The one way to write a gap: the seed alone at severity 1, else ``"SEED:SEVERITY"``."""
    return int(seed) if severity == 1.0 else f"{int(seed)}:{severity:.12g}"


def check(seed: int, severity: float) -> None:
    if not 0 <= seed <= MAX_SEED:
        raise RealityGapError(f"expected a reality gap seed in 0..{MAX_SEED}, got {seed}")
    if not (math.isfinite(severity) and 0 <= severity <= MAX_SEVERITY):
        raise RealityGapError(f"expected a reality gap severity in 0..{MAX_SEVERITY:g}, got {severity:g}")


def _factor(rng: np.random.Generator, bounds: tuple[float, float], severity: float,
            n: int | None = None) -> np.ndarray:
    return np.exp(severity * rng.uniform(math.log(bounds[0]), math.log(bounds[1]), n))


@dataclass(frozen=True)
class RealityGap:
    """One drawn set of perturbations (see the module docstring for the magnitudes)."""

    seed: int
    severity: float
    friction_scale: float
    mass_scales: tuple[float, ...]
    servo_gain: tuple[float, ...]
    servo_torque: tuple[float, ...]
    servo_speed: tuple[float, ...]
    servo_deadband: tuple[float, ...]  # rad
    servo_backlash: tuple[float, ...]  # multiples of the datasheet's play
    latency: float  # s
    jitter: float  # s: each command waits up to this much more
    com_offset: tuple[float, float]  # m, torso frame
    slope: float  # rad
    slope_direction: float  # rad, the downhill direction from +x
    floor_timeconst: float  # factors on the floor contacts' solref and on 1 - solimp (dmin, dmax)
    floor_dampratio: float
    floor_impedance: float
    joint_sigma: float = JOINT_SIGMA
    odometry_position_sigma: float = ODOMETRY_POSITION_SIGMA
    odometry_yaw_sigma: float = ODOMETRY_YAW_SIGMA
    physics: PhysicsSettings = field(default=REFERENCE)

    @classmethod
    def draw(cls, seed: int, severity: float = 1.0) -> RealityGap:
        seed, severity = int(seed), float(severity)
        check(seed, severity)
        rng = np.random.default_rng([seed, 0x5EA1])
        s = severity

        def uniform(bounds: tuple[float, float], n: int | None = None) -> np.ndarray:
            return s * rng.uniform(*bounds, n)

        def floats(values: np.ndarray) -> tuple[float, ...]:
            return tuple(float(v) for v in values)

        return cls(
            seed=seed, severity=severity,
            friction_scale=float(_factor(rng, FRICTION_RANGE, s)),
            mass_scales=floats(_factor(rng, MASS_RANGE, s, _MAX_DRAWS)),
            servo_gain=floats(_factor(rng, GAIN_RANGE, s, _MAX_DRAWS)),
            servo_torque=floats(_factor(rng, TORQUE_RANGE, s, _MAX_DRAWS)),
            servo_speed=floats(_factor(rng, SPEED_RANGE, s, _MAX_DRAWS)),
            servo_deadband=floats(uniform(DEADBAND_RANGE, _MAX_DRAWS)),
            servo_backlash=floats(uniform(BACKLASH_RANGE, _MAX_DRAWS)),
            latency=float(uniform(LATENCY_RANGE)),
            jitter=s * JITTER,
            com_offset=(float(uniform((-COM_OFFSET, COM_OFFSET))), float(uniform((-COM_OFFSET, COM_OFFSET)))),
            slope=float(uniform((0.0, SLOPE))),
            slope_direction=float(rng.uniform(-math.pi, math.pi)),
            floor_timeconst=float(_factor(rng, TIMECONST_RANGE, s)),
            floor_dampratio=float(_factor(rng, DAMPRATIO_RANGE, s)),
            floor_impedance=float(_factor(rng, IMPEDANCE_RANGE, s)),
            joint_sigma=s * JOINT_SIGMA,
            odometry_position_sigma=s * ODOMETRY_POSITION_SIGMA,
            odometry_yaw_sigma=s * ODOMETRY_YAW_SIGMA,
        )

    @property
    def name(self) -> str:
        """The ``SEED[:SEVERITY]`` this gap is drawn from."""
        return str(canonical(self.seed, self.severity))

    # --- the model -------------------------------------------------------------------------------

    def servo(self, index: int, nominal: Servo) -> Servo:
        """Servo ``index`` of the layout: ``nominal`` with this robot's variations."""
        return nominal.varied(gain=self.servo_gain[index], torque=self.servo_torque[index],
                              speed=self.servo_speed[index], deadband=self.servo_deadband[index],
                              backlash=self.servo_backlash[index] * nominal.datasheet_backlash)

    def edit_servos(self, spec: mujoco.MjSpec, servos: tuple[str, ...], nominal: Servo) -> None:
        """Vary every servo of ``servos`` present in ``spec`` (before damage, which edits them further)."""
        for i, name in enumerate(servos):
            if spec.actuator(name) is not None:
                self.servo(i, nominal).configure(spec, name)

    def edit_bodies(self, spec: mujoco.MjSpec, bodies: tuple[str, ...], torso: str | None = None) -> None:
        """Scale the masses of ``bodies`` (by their index) and move the centre of mass of ``torso``."""
        for i, name in enumerate(bodies):
            body = spec.body(name)
            if body is None:
                continue
            for geom in body.geoms:
                geom.mass = geom.mass * self.mass_scales[i]
        if torso is None or not any(self.com_offset):
            return
        body = spec.body(torso)
        heaviest = max(body.geoms, key=lambda g: g.mass)
        share = COM_SHARE * heaviest.mass
        heaviest.mass = heaviest.mass - share
        body.add_geom(name=f"{torso}_ballast", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.005, 0, 0], mass=share,
                      pos=[self.com_offset[0] / COM_SHARE, self.com_offset[1] / COM_SHARE, 0.0], contype=0,
                      conaffinity=0, group=3)

    def edit_floor(self, spec: mujoco.MjSpec, floor: str) -> None:
        """Tilt gravity by the slope (the floor's frame stays the world's, so poses and heights are measured
        along the floor) and soften or harden every contact with ``floor``."""
        if self.slope:
            g = float(np.linalg.norm(spec.option.gravity))
            spec.option.gravity = [g * math.sin(self.slope) * math.cos(self.slope_direction),
                                   g * math.sin(self.slope) * math.sin(self.slope_direction),
                                   -g * math.cos(self.slope)]
        for pair in spec.pairs:
            if floor not in (pair.geomname1, pair.geomname2):
                continue
            pair.solref = [pair.solref[0] * self.floor_timeconst, pair.solref[1] * self.floor_dampratio]
            solimp = list(pair.solimp)
            for k in (0, 1):
                solimp[k] = float(np.clip(1 - (1 - solimp[k]) * self.floor_impedance, 1e-4, 1 - 1e-4))
            pair.solimp = solimp

    # --- the bus ---------------------------------------------------------------------------------

    def latency_steps(self, timestep: float) -> int:
        return int(round(self.latency / timestep))

    def command_delays(self, timestep: float) -> CommandDelays:
        return CommandDelays(timestep, self.latency, self.jitter, self.seed)


@dataclass
class CommandDelays:
    """When each command reaches the servos: ``latency`` plus a uniform 0..``jitter`` more, rounded to whole
    physics steps, never before the command sent earlier. Commands sent in one physics step are one bus
    transaction (a sync write, which the emulated servos apply servo by servo) and arrive together. The k-th
    transaction's extra delay is a function of (seed, k) alone, so a robot fresh from a reset and a batched
    episode see the same timing. One instance follows one stream of commands; a nominal robot's (no gap)
    delivers every command at once."""

    timestep: float
    latency: float = 0.0
    jitter: float = 0.0
    seed: int = 0
    _sent: int = 0  # transactions so far
    _last_sent: int = -1
    _last: int = -1
    _block: tuple[int, np.ndarray] | None = None

    def arrival(self, sent_step: int) -> int:
        """The physics step at which a command sent at ``sent_step`` acts."""
        if sent_step != self._last_sent:
            self._last = max(self._last, sent_step + int(self._delays(self._sent, 1)[0]))
            self._last_sent = sent_step
            self._sent += 1
        return self._last

    def arrivals(self, sent_steps: np.ndarray) -> np.ndarray:
        """``arrival`` for a whole stream of commands (from the first), sent at non-decreasing steps."""
        sent = np.asarray(sent_steps, dtype=np.int64)
        if not len(sent):
            return sent
        transaction = np.cumsum(np.r_[True, np.diff(sent) != 0]) - 1
        delays = self._delays(0, int(transaction[-1]) + 1)
        return np.maximum.accumulate(sent + delays[transaction])

    def held(self, ticks: int, steps_per_tick: int, n_steps: int) -> np.ndarray:
        """For commands sent every ``steps_per_tick`` from step 0, the one each of ``n_steps`` physics steps
        holds: the last that has arrived, -1 before the first."""
        arrive = self.arrivals(np.arange(ticks) * steps_per_tick)
        return np.searchsorted(arrive, np.arange(n_steps), side="right") - 1

    def _delays(self, first: int, n: int) -> np.ndarray:
        if self.jitter <= 0:
            return np.full(n, int(round(self.latency / self.timestep)), dtype=np.int64)
        k = np.arange(first, first + n)
        extra = np.empty(n)
        for block in np.unique(k // _JITTER_BLOCK):
            at = k // _JITTER_BLOCK == block
            extra[at] = self._jitter_block(int(block))[k[at] % _JITTER_BLOCK]
        return np.rint((self.latency + extra) / self.timestep).astype(np.int64)

    def _jitter_block(self, block: int) -> np.ndarray:
        if self._block is None or self._block[0] != block:
            u = np.random.default_rng([self.seed, 0xB05, block]).random(_JITTER_BLOCK)
            self._block = (block, self.jitter * u)
        return self._block[1]


def hold(commands: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Per-step controls (N, steps, nu) from commands (N, ticks, nu) and the command each step holds
    (``CommandDelays.held``; zero controls where none has arrived)."""
    out = commands[:, np.maximum(held, 0)]
    out[:, held < 0] = 0.0
    return out


def as_gap(reality_gap: int | str | RealityGap | None) -> RealityGap | None:
    """A reality gap from ``None`` (none), a seed, ``"SEED[:SEVERITY]"`` or a ``RealityGap``."""
    if reality_gap is None or isinstance(reality_gap, RealityGap):
        return reality_gap
    if isinstance(reality_gap, (int, np.integer)) and not isinstance(reality_gap, bool):
        return RealityGap.draw(int(reality_gap))
    if isinstance(reality_gap, str):
        return RealityGap.draw(*parse(reality_gap))
    raise RealityGapError(f"expected a reality gap seed, \"SEED:SEVERITY\" or RealityGap, got {reality_gap!r}")


GapLike = int | str | RealityGap | None
