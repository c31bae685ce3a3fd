"""The batched episodes of ``sim.batch`` on MuJoCo Warp: many worlds stepped by NVIDIA Warp kernels, on a
GPU, or on Warp's CPU device where there is none (slow, but the same code: that is how the tests run it).

The model is the one ``sim.model.build`` compiles (damage and reality gap included); MuJoCo Warp copies it
to the device in float32. The commands of every world (``(N, ticks, nu)``, computed on the host by the
vectorised controllers, one upload per batch) and the step at which each command acts (the bus delays of
``sim.reality_gap.CommandDelays``, shared by all worlds) stay on the device; a kernel before each physics
step sets every world's controls from them, and one after it keeps what the descriptors need, sampled
at the end of every tick as ``BatchSimulator.describe`` samples a CPU rollout. Only those samples come back
to the host, once per batch. On a GPU one physics step (with the two kernels) is a captured CUDA graph,
replayed step after step.

Worlds are allocated once, ``worlds`` at a time; a larger batch runs in chunks of that size (the last one
padded), so memory stays bounded. MuJoCo Warp has no automatic reset of a diverged world (its loaders
refuse ``mjDSBL_AUTORESET`` on the model, which is cleared on the copy it gets): a diverging episode stays
non-finite and is invalid, as on the CPU engine. A chunk whose contacts or constraints overflowed the
allocation is run again with twice the room.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from hal.errors import AdaptError
from sim.model import SimModel

INSTALL = "pip install -e '.[gpu]'"
DEFAULT_WORLDS = {"cpu": 256, "cuda": 16384}
_MEMORY_FRACTION = 0.6  # of the device's free memory that the worlds may take
_MAX_GROWTH = 3  # doublings of the contact and constraint room before an overflow is an error


class EngineUnavailable(AdaptError, ImportError):
    """The warp engine cannot run here: MuJoCo Warp is not installed, or the device asked for is absent."""


def _import():
    try:
        import warp as wp

        wp.config.log_level = wp.LOG_WARNING  # no banner, no line per compiled module
        import mujoco_warp as mjw
    except ImportError as e:
        raise EngineUnavailable(f"the warp engine needs MuJoCo Warp, and {e.name} is not installed",
                                INSTALL) from e
    return wp, mjw


def default_device() -> str:
    """``cuda`` where Warp sees a GPU, else ``cpu``."""
    wp, _ = _import()
    return "cuda" if wp.is_cuda_available() else "cpu"


@dataclass
class Samples:
    """What the descriptors read from a batch of episodes, sampled at the end of each control tick (T of
    them), with the contact flags that validity reads at every physics step."""

    pose: np.ndarray  # (N, T, 7) the free joint: position, quaternion
    speed: np.ndarray  # (N, T) largest |generalised velocity|, inf where not finite
    feet: np.ndarray  # (N, T, legs) foot contact sensors (0 for a missing leg)
    finite: np.ndarray  # (N,) bool: the state stayed finite at every sample
    torso_touched: np.ndarray  # (N,) bool: the body touched the floor at some step
    legs_touched: np.ndarray  # (N,) bool: two legs touched at some step


class WarpEngine:
    """``run`` turns the commands of N episodes into their ``Samples``, ``worlds`` episodes at a time."""

    def __init__(self, sim: SimModel, leg_sensors: np.ndarray, n_steps: int, sample_steps: np.ndarray,
                 device: str | None = None, worlds: int | None = None):
        self.wp, self.mjw = _import()
        self.device = device or default_device()
        if self.device.split(":")[0] not in DEFAULT_WORLDS:
            raise AdaptError(f"the warp engine's device must be cuda, cuda:N or cpu, got {self.device!r}")
        if self.device.startswith("cuda") and not self.wp.is_cuda_available():
            raise EngineUnavailable(f"the warp engine's device {self.device!r} is not available: Warp sees no GPU",
                                    "use the device cpu (slow), or the cpu engine")
        self.sim = sim
        self.n_steps = int(n_steps)
        sample_of_step = np.full(self.n_steps, -1, dtype=np.int32)
        sample_of_step[np.asarray(sample_steps)] = np.arange(len(sample_steps), dtype=np.int32)
        self.n_samples = len(sample_steps)
        from sim import warp_kernels

        self._hold, self._record, self._advance = warp_kernels.hold, warp_kernels.record, warp_kernels.advance
        model = copy.copy(sim.model)
        model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        self._host_model = model
        self._start = mujoco.MjData(model)
        mujoco.mj_setState(model, self._start, sim.init_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self._start.qacc_warmstart[:] = sim.init_warmstart
        mujoco.mj_forward(model, self._start)
        with self.wp.ScopedDevice(self.device):
            try:
                self._model = self.mjw.put_model(model)
            except NotImplementedError as e:
                raise AdaptError(f"the warp engine cannot model this robot: {e}", "use the cpu engine") from e
            self._model.opt.warn_overflow = 0  # overflows are checked after each chunk, and the chunk rerun
            # Bit-identical reruns on a GPU too (contacts are gathered with atomics): same seed, same map.
            self._model.opt.deterministic = int(self.mjw.DeterminismType.ALL)
            self._sample_of_step = self.wp.array(sample_of_step, dtype=self.wp.int32)
            feet = np.where(sim.foot_sensor_adr >= 0, sim.foot_sensor_adr, -1).astype(np.int32)
            self._feet_adr = self.wp.array(feet, dtype=self.wp.int32)
            self._legs_adr = self.wp.array(np.asarray(leg_sensors, dtype=np.int32), dtype=self.wp.int32)
        kinds = self.mjw.OverflowType  # those that lose contacts or constraints (not a solver's iteration cap)
        self._room_overflows = int(kinds.NEFC | kinds.NJMAX_NNZ | kinds.BROADPHASE | kinds.NARROWPHASE | kinds.CCD)
        self._room = 1  # multiplier of MuJoCo Warp's default contact and constraint allocation
        self.worlds = int(worlds) if worlds else self._fitting_worlds(DEFAULT_WORLDS[self.device.split(":")[0]])
        self._allocate()

    # --- allocation --------------------------------------------------------------------------------

    def _limits(self) -> dict[str, int]:
        """Room per world: contacts as MuJoCo Warp guesses them, constraint rows for every dry-friction
        and limited joint plus four pyramid rows per contact; both times the growth after overflows."""
        m = self._host_model
        nconmax = max(48, int(self._start.ncon) * 2)
        njmax = int((m.dof_frictionloss > 0).sum() + m.jnt_limited.sum() + 4 * nconmax)
        return {"nconmax": nconmax * self._room, "njmax": njmax * self._room}

    def _fitting_worlds(self, wanted: int) -> int:
        if not self.device.startswith("cuda"):
            return wanted
        free = self.wp.get_device(self.device).free_memory
        probe = 64
        return max(1, min(wanted, int(_MEMORY_FRACTION * free / self._bytes_per_world(probe))))

    def _bytes_per_world(self, probe: int) -> float:
        with self.wp.ScopedDevice(self.device):
            data = self.mjw.put_data(self._host_model, self._start, nworld=probe, **self._limits())
        return _nbytes(data) / probe + self._sample_bytes()

    def _sample_bytes(self) -> int:
        """Device bytes per world of the commands and samples."""
        return 4 * (self.n_samples * (self._host_model.nu + 7 + 1 + len(self.sim.foot_sensor_adr)) + 4)

    @property
    def bytes_per_world(self) -> float:
        return _nbytes(self._data) / self.worlds + self._sample_bytes()

    def _allocate(self) -> None:
        wp, w, t = self.wp, self.worlds, self.n_samples
        with wp.ScopedDevice(self.device):
            self._data = self.mjw.put_data(self._host_model, self._start, nworld=w, **self._limits())
            self._step = wp.zeros(1, dtype=wp.int32)
            self._held = wp.zeros(self.n_steps, dtype=wp.int32)
            self._commands = wp.zeros((w, t, self._host_model.nu), dtype=wp.float32)
            self._pose = wp.zeros((w, t, 7), dtype=wp.float32)
            self._speed = wp.zeros((w, t), dtype=wp.float32)
            self._feet = wp.zeros((w, t, len(self.sim.foot_sensor_adr)), dtype=wp.float32)
            self._finite = wp.zeros(w, dtype=wp.int32)
            self._torso = wp.zeros(w, dtype=wp.float32)
            self._legs = wp.zeros(w, dtype=wp.float32)
            self._start_fields = {name: np.broadcast_to(getattr(self._start, name), (w,) + getattr(self._start, name).shape)
                                  for name in ("qpos", "qvel", "act", "qacc_warmstart", "ctrl")}
        self._graph = None

    # --- running -----------------------------------------------------------------------------------

    def _physics_step(self) -> None:
        wp, d = self.wp, self._data
        wp.launch(self._hold, dim=(self.worlds, self._host_model.nu),
                  inputs=[self._step, self._held, self._commands, d.ctrl])
        self.mjw.step(self._model, d)
        wp.launch(self._record, dim=self.worlds,
                  inputs=[self._step, self._sample_of_step, int(self.sim.root_qpos_adr), d.qpos, d.qvel,
                          d.sensordata, self._feet_adr,
                          int(self.sim.torso_sensor_adr), self._legs_adr, self._pose, self._speed, self._feet,
                          self._finite, self._torso, self._legs])
        wp.launch(self._advance, dim=1, inputs=[self._step])

    def _reset(self, commands: np.ndarray, held: np.ndarray) -> None:
        d = self._data
        for name, value in self._start_fields.items():
            if value.size:
                getattr(d, name).assign(value)
        d.time.fill_(float(self._start.time))
        d.overflow.zero_()
        self._commands.assign(commands.astype(np.float32))
        self._held.assign(held.astype(np.int32))
        for a in (self._step, self._pose, self._speed, self._feet, self._torso, self._legs):
            a.zero_()
        self._finite.fill_(1)

    def _run_chunk(self, commands: np.ndarray, held: np.ndarray) -> np.ndarray:
        """Step one chunk of ``worlds`` episodes; the per-world overflow flags."""
        wp = self.wp
        with wp.ScopedDevice(self.device):
            self._reset(commands, held)
            if self.device.startswith("cuda"):
                if self._graph is None:
                    with wp.ScopedCapture() as capture:
                        self._physics_step()
                    self._graph = capture.graph
                    self._reset(commands, held)
                for _ in range(self.n_steps):
                    wp.capture_launch(self._graph)
            else:
                for _ in range(self.n_steps):
                    self._physics_step()
            wp.synchronize()
            return self._data.overflow.numpy()

    def run(self, commands: np.ndarray, held: np.ndarray) -> Samples:
        """Samples of episodes with per-tick commands ``(N, T, nu)`` (actuator order), each step ``s``
        holding command ``held[s]`` (none, zero controls, where negative)."""
        commands = np.asarray(commands)
        n = len(commands)
        parts = []
        for first in range(0, n, self.worlds):
            chunk = commands[first: first + self.worlds]
            padded = np.concatenate([chunk, np.repeat(chunk[-1:], self.worlds - len(chunk), axis=0)])
            for _ in range(_MAX_GROWTH + 1):
                overflow = self._run_chunk(padded, held)
                if not (overflow[: len(chunk)] & self._room_overflows).any():
                    break
                self._room *= 2
                self._allocate()
            else:
                raise RuntimeError(f"contacts or constraints overflowed {2 ** _MAX_GROWTH}x MuJoCo Warp's room "
                                   "for them: the robot is in an unphysical state")
            parts.append(self._fetch(len(chunk)))
        return Samples(*(np.concatenate([getattr(p, f) for p in parts]) for f in Samples.__dataclass_fields__))

    def _fetch(self, n: int) -> Samples:
        return Samples(
            pose=self._pose.numpy()[:n].astype(float), speed=self._speed.numpy()[:n].astype(float),
            feet=self._feet.numpy()[:n].astype(float), finite=self._finite.numpy()[:n] > 0,
            torso_touched=self._torso.numpy()[:n] > 0, legs_touched=self._legs.numpy()[:n] > 0)


def _nbytes(obj, seen: set[int] | None = None) -> int:
    """Bytes of the Warp arrays held by a MuJoCo Warp structure (its fields and nested structures)."""
    import warp as wp

    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, wp.array):
        return int(obj.capacity) if obj.capacity else 0
    fields = getattr(obj, "__dataclass_fields__", None)
    if fields is None:
        return 0
    return sum(_nbytes(getattr(obj, name), seen) for name in fields)
