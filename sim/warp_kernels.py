"""Warp kernels of ``sim.warp_engine``, in a module of their own because importing it imports Warp (and
Warp reads the kernels' annotations, so this module does not postpone them)."""

import warp as wp


@wp.kernel
def hold(step: wp.array(dtype=wp.int32), held: wp.array(dtype=wp.int32),
         commands: wp.array3d(dtype=wp.float32), ctrl: wp.array2d(dtype=wp.float32)):
    """Per world and actuator: the control of this step, the command it holds (zero before the first)."""
    w, a = wp.tid()
    k = held[step[0]]
    value = wp.float32(0.0)
    if k >= 0:
        value = commands[w, k, a]
    ctrl[w, a] = value


@wp.kernel
def record(step: wp.array(dtype=wp.int32), sample_of_step: wp.array(dtype=wp.int32), root: int,
           qpos: wp.array2d(dtype=wp.float32), qvel: wp.array2d(dtype=wp.float32),
           sensordata: wp.array2d(dtype=wp.float32), feet_adr: wp.array(dtype=wp.int32), torso_adr: int,
           legs_adr: wp.array(dtype=wp.int32), pose: wp.array3d(dtype=wp.float32),
           speed: wp.array2d(dtype=wp.float32), feet: wp.array3d(dtype=wp.float32),
           finite: wp.array(dtype=wp.int32), torso: wp.array(dtype=wp.float32),
           legs: wp.array(dtype=wp.float32)):
    """Per world, after a physics step: the body contacts that make an episode invalid, at every step; the
    pose (the free joint's, at qpos address ``root``), the largest speed, finiteness and the foot contacts
    where the step ends a tick."""
    w = wp.tid()
    s = step[0]
    torso[w] = wp.max(torso[w], sensordata[w, torso_adr])
    for i in range(legs_adr.shape[0]):
        legs[w] = wp.max(legs[w], sensordata[w, legs_adr[i]])
    k = sample_of_step[s]
    if k >= 0:
        ok = wp.int32(1)
        for i in range(qpos.shape[1]):
            x = qpos[w, i]
            if not wp.isfinite(x):
                ok = 0
            if i >= root and i < root + 7:
                pose[w, k, i - root] = x
        fastest = wp.float32(0.0)
        for i in range(qvel.shape[1]):
            v = qvel[w, i]
            if wp.isfinite(v):
                fastest = wp.max(fastest, wp.abs(v))
            else:
                ok = 0
                fastest = wp.float32(wp.inf)
        speed[w, k] = fastest
        if ok == 0:
            finite[w] = 0
        for leg in range(feet_adr.shape[0]):
            adr = feet_adr[leg]
            if adr >= 0:
                feet[w, k, leg] = sensordata[w, adr]


@wp.kernel
def advance(step: wp.array(dtype=wp.int32)):
    """The step counter lives on the device, so that a captured graph of one step can be replayed."""
    step[0] = step[0] + 1
