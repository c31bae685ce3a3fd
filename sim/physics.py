"""Physics settings shared by every simulated robot, chosen for speed while keeping gaits physical.

Measured (``bench/bench_sim.py`` and ``tests/sim/test_physics.py``): against a reference at
dt = 2 ms with MuJoCo's default solver, these settings leave the tripod's 5-s displacement and duty
factors nearly unchanged while running about 5x faster per simulated second; see the module docstring
of ``sim.hexapod`` for the figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco


@dataclass(frozen=True)
class PhysicsSettings:
    """Time step and solver. ``FAST`` is the default of every model; ``REFERENCE`` the fine check."""

    timestep: float = 0.01
    integrator: str = "euler"
    iterations: int = 3
    ls_iterations: int = 5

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
