"""The "real robot" stand-in: seeded perturbations the learning code is never told.

``RealityGap.draw(seed)`` draws, once per seed, the differences between the model used to learn and
the robot the result is tested on. Magnitudes (uniform draws unless said otherwise):

=====================  ==========================================================================
perturbation           draw
=====================  ==========================================================================
floor friction         x U(0.7, 1.3), one factor for every foot-floor and body-floor contact
masses                 x U(0.85, 1.15) per body (torso, each leg segment, each arm link)
servo gain (kp)        x U(0.75, 1.25) per servo
backlash               U(0.005, 0.02) rad of free play per servo (0.3-1.1 degrees), a passive
                       hinge in series with the servo whose reading includes the play
control latency        U(0, 40 ms) between a command and the servo acting on it, rounded to whole
                       physics steps; the same for every servo
odometry noise         white Gaussian, sigma 1 cm on x and y and 0.01 rad on yaw per reading
                       (HAL odometry only; batched episodes report ground truth)
=====================  ==========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

FRICTION_RANGE = (0.7, 1.3)
MASS_RANGE = (0.85, 1.15)
GAIN_RANGE = (0.75, 1.25)
BACKLASH_RANGE = (0.005, 0.02)
LATENCY_RANGE = (0.0, 0.04)
ODOMETRY_POSITION_SIGMA = 0.01
ODOMETRY_YAW_SIGMA = 0.01
_BACKLASH_DAMPING = 0.01
_BACKLASH_ARMATURE = 0.0002
_MAX_DRAWS = 64  # per-part draws are indexed by part, so damage never shifts the others' values


@dataclass(frozen=True)
class RealityGap:
    """One drawn set of perturbations (see the module docstring for the magnitudes)."""

    seed: int
    friction_scale: float
    mass_scales: tuple[float, ...]
    gain_scales: tuple[float, ...]
    backlash: tuple[float, ...]
    latency: float
    odometry_position_sigma: float = ODOMETRY_POSITION_SIGMA
    odometry_yaw_sigma: float = ODOMETRY_YAW_SIGMA

    @classmethod
    def draw(cls, seed: int) -> RealityGap:
        rng = np.random.default_rng([seed, 0x5EA1])
        return cls(
            seed=int(seed),
            friction_scale=float(rng.uniform(*FRICTION_RANGE)),
            mass_scales=tuple(float(v) for v in rng.uniform(*MASS_RANGE, _MAX_DRAWS)),
            gain_scales=tuple(float(v) for v in rng.uniform(*GAIN_RANGE, _MAX_DRAWS)),
            backlash=tuple(float(v) for v in rng.uniform(*BACKLASH_RANGE, _MAX_DRAWS)),
            latency=float(rng.uniform(*LATENCY_RANGE)),
        )

    def latency_steps(self, timestep: float) -> int:
        return int(round(self.latency / timestep))

    def edit_spec(self, spec: mujoco.MjSpec, bodies: tuple[str, ...], servos: tuple[str, ...]) -> None:
        """Scale masses of ``bodies`` and gains of ``servos`` (by their index in these tuples, so a
        removed leg leaves the others' draws unchanged) and add backlash joints behind the servos."""
        for i, name in enumerate(bodies):
            body = spec.body(name)
            if body is None:
                continue
            for geom in body.geoms:
                geom.mass = geom.mass * self.mass_scales[i]
        for i, name in enumerate(servos):
            act = spec.actuator(name)
            if act is None:
                continue
            act.gainprm[0] = act.gainprm[0] * self.gain_scales[i]
            act.biasprm[1] = act.biasprm[1] * self.gain_scales[i]
            joint = spec.joint(name)
            body = joint.parent
            play = self.backlash[i]
            body.add_joint(name=backlash_joint(name), type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(joint.axis),
                           range=[-play, play], damping=_BACKLASH_DAMPING, armature=_BACKLASH_ARMATURE)


def backlash_joint(servo: str) -> str:
    return f"{servo}_backlash"


def as_gap(reality_gap: int | RealityGap | None) -> RealityGap | None:
    if reality_gap is None or isinstance(reality_gap, RealityGap):
        return reality_gap
    return RealityGap.draw(int(reality_gap))
