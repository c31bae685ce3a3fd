"""Physics settings shared by every simulated robot, chosen for speed while keeping gaits physical.

``FAST`` (every model's default): dt = 10 ms (a 30-ms control tick is 3 steps), semi-implicit Euler
(joint damping, where the servos' damping lives, is integrated implicitly), Newton solver capped at 10
iterations and 10 line-search steps (it stops earlier at its tolerance; 3 iterations cost accuracy:
rank correlation 0.96 instead of 0.98), explicit floor contact pairs only. Against ``REFERENCE``
(dt = 2 ms, implicitfast, converged solver), measured with ``tests/sim/test_physics.py``:

=======================================  ======  =======  ========  ==========
                                         FAST    dt 5 ms  REFERENCE dt 1 ms
=======================================  ======  =======  ========  ==========
tripod, forward displacement in 5 s (m)  1.28    1.25     1.21      1.21
64 random gaits: Spearman rho, forward   0.984   0.99     1
64 random gaits: mean end error (cm)     2.4     1.5      0
64 random gaits: mean duty-factor error  0.023   0.013    0
=======================================  ======  =======  ========  ==========

FAST costs 1/5 of REFERENCE's steps per simulated second.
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
