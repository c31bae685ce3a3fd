"""Turning a simulated hexapod over, as a gait that flips it would."""

import mujoco


def turn_over(robot) -> None:
    """Lay the robot on its back and let it come to rest there (1 s)."""
    world = robot.world
    root = world.sim.root_qpos_adr
    world.data.qpos[root + 2] += 0.1
    world.data.qpos[root + 3: root + 7] = [0.0, 1.0, 0.0, 0.0]  # half a turn about the body's x axis
    mujoco.mj_forward(world.model, world.data)
    robot.clock.sleep(1.0)
