"""Physics settings shared by every simulated robot, chosen for speed while keeping gaits physical.

``FAST`` (every model's default): dt = 10 ms (a 30-ms control tick is 3 steps), semi-implicit Euler
(joint damping, where the servos' damping lives, is integrated implicitly), Newton solver capped at 10
iterations and 10 line-search steps (it stops earlier at its tolerance; fewer iterations cost accuracy),
explicit contact pairs only (no broadphase). ``REFERENCE`` is the fine check: dt = 2 ms, implicitfast, a
converged solver. FAST costs 1/5 of REFERENCE's steps per simulated second.

``bench/bench_physics.py`` measures how far FAST (and its variants: 3 iterations, dt 5 ms) is from
REFERENCE: the tripod's distance in 5 s and, over random gaits, the rank correlation of the forward
displacement, the final-position error and the duty-factor error. ``tests/sim/test_physics.py`` holds the
tolerances FAST must keep.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco


@dataclass(frozen=True)
class PhysicsSettings:
    """Time step and solver. ``FAST`` is the default of every model; ``REFERENCE`` the fine check."""

    timestep: float = 0.01
    integrator: str = "euler"
    iterations: int = 10
    ls_iterations: int = 10

    def apply(self, spec: mujoco.MjSpec) -> None:
        spec.option.timestep = self.timestep
        spec.option.integrator = {
            "euler": mujoco.mjtIntegrator.mjINT_EULER,
            "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        }[self.integrator]
        spec.option.iterations = self.iterations
        spec.option.ls_iterations = self.ls_iterations


FAST = PhysicsSettings()
REFERENCE = PhysicsSettings(timestep=0.002, integrator="implicitfast", iterations=100, ls_iterations=50)
