"""Physics settings shared by every simulated robot: ``FAST`` for learning, ``REFERENCE`` for the real robot.

Both are chosen by ``bench/bench_fidelity.py``, which measures candidates (time step, integrator, Newton
iteration cap and tolerance, the floor contacts' time constant) against the finest setting it runs and
writes the table and the reasons to ``docs/simulation.md``. ``FAST`` is the cheapest setting that ranks
random gaits as the finest one does and whose reaction to a one-tick change of every servo goal stays within
twice the finest one's: coarser steps still rank gaits well but turn a tick into several times the change.
Euler, because the servos' only velocity-dependent force is joint damping, which MuJoCo's Euler integrates
implicitly (implicitfast computes the same); a cap of 10 Newton iterations, which the solver, converging in
a few, never reaches. ``REFERENCE`` (the reality gap's physics, ``sim.reality_gap``) is the finest time step
whose episodes cost a few learning episodes. Time steps must divide the 30-ms control tick.
``tests/sim/test_physics.py`` holds the tolerances ``FAST`` must keep.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from sim.hexapod import FLOOR

MUJOCO_TIMECONST = 0.02  # s: MuJoCo's default contact time constant (solref[0])
_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass(frozen=True)
class PhysicsSettings:
    """Time step, integrator, Newton solver limits and the floor contacts' time constant."""

    timestep: float = 0.002
    integrator: str = "euler"
    iterations: int = 10
    ls_iterations: int = 10
    tolerance: float = 1e-8  # MuJoCo's default: Newton stops once its cost's improvement or gradient is below it
    contact_timeconst: float = MUJOCO_TIMECONST  # s; MuJoCo raises anything below 2 timesteps to 2 timesteps

    def apply(self, spec: mujoco.MjSpec) -> None:
        """Set the options, and the time constant of every contact with the floor. A floor already softened
        or hardened (the reality gap's) keeps its factor: it applies to this time constant."""
        spec.option.timestep = self.timestep
        spec.option.integrator = _INTEGRATORS[self.integrator]
        spec.option.iterations = self.iterations
        spec.option.ls_iterations = self.ls_iterations
        spec.option.tolerance = self.tolerance
        if self.contact_timeconst != MUJOCO_TIMECONST:
            for pair in spec.pairs:
                if FLOOR in (pair.geomname1, pair.geomname2):
                    pair.solref = [pair.solref[0] * self.contact_timeconst / MUJOCO_TIMECONST, pair.solref[1]]


FAST = PhysicsSettings()
REFERENCE = PhysicsSettings(timestep=0.001, integrator="implicitfast", iterations=100, ls_iterations=50)
