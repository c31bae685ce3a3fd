"""``SimWorld``: one simulated robot that the MuJoCo HAL (bus, clock, odometry, camera) and any
emulated servo chain share. Joints are addressed by the robot's layout names (``hal.layouts``), or an
imported robot's description.

The world keeps time as a whole number of physics steps (``time = steps * dt``), applies servo
targets when the reality gap's bus delivers them, and reads servos as their encoders would (backlash
included, damaged-joint offsets subtracted, an imported robot's calibration applied). Joints of a
removed leg read 0 and ignore targets.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from sim import hexapod
from sim.descriptors import FLIPPED, planar_displacement, quat_relative, quat_to_rpy, upright
from sim.model import SimModel, reset_data

_STEP_EPS = 1e-9


class SimWorld:
    """A MuJoCo model and its data, stepped in whole physics steps."""

    def __init__(self, sim: SimModel):
        self.sim = sim
        # A private copy: torque off edits the actuator gains of this world only.
        self.model: mujoco.MjModel = copy.copy(sim.model)
        self.data = mujoco.MjData(self.model)
        self._leg_sensors = sim.leg_sensor_adr
        self._root = sim.root_qpos_adr
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.reset()

    # --- identity --------------------------------------------------------------------------------

    @property
    def robot(self) -> str:
        return self.sim.robot

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Every joint of the robot's layout (including those of removed legs)."""
        return self.sim.joint_names

    @property
    def present_joints(self) -> tuple[str, ...]:
        return tuple(n for n, p in zip(self.sim.joint_names, self.sim.present, strict=True) if p)

    @property
    def timestep(self) -> float:
        return self.sim.timestep

    @property
    def time(self) -> float:
        return self._steps * self.timestep

    @property
    def steps(self) -> int:
        return self._steps

    def _indices(self, names: Sequence[str] | None) -> np.ndarray:
        if names is None:
            return np.arange(len(self.sim.joint_names))
        try:
            return np.array([self.sim.joint_names.index(n) for n in names], dtype=int)
        except ValueError:
            unknown = [n for n in names if n not in self.sim.joint_names]
            raise KeyError(f"unknown joints {unknown}; joints are {', '.join(self.sim.joint_names)}") from None

    # --- lifecycle -------------------------------------------------------------------------------

    def reset(self) -> None:
        """Back to the settled start state at time 0, torque on, targets at zero."""
        self.model.actuator_gainprm[:] = self.sim.model.actuator_gainprm
        self.model.actuator_biasprm[:] = self.sim.model.actuator_biasprm
        reset_data(self.sim, self.data)
        mujoco.mj_forward(self.model, self.data)
        self.data.qacc_warmstart[:] = self.sim.init_warmstart
        self._steps = 0
        self._pending: deque[tuple[int, np.ndarray]] = deque()
        self._delays = self.sim.command_delays()
        self._torso_touched = False
        self._legs_touched = False
        root = self._root
        self._start_pos = self.data.qpos[root: root + 3].copy() if root >= 0 else np.zeros(3)
        self._start_quat = self.data.qpos[root + 3: root + 7].copy() if root >= 0 else np.array([1.0, 0, 0, 0])

    def capsized(self) -> bool:
        """Whether the body has turned over (tilted past 90 degrees, as ``sim.descriptors.alive`` counts it);
        a robot without a free-floating body never has."""
        return self._root >= 0 and float(upright(self.body_pose()[1])) <= FLIPPED

    def right(self) -> None:
        """What an experimenter's hands do to a robot that turned over: set it back on its feet in the settled
        start state. Unlike ``reset`` the clock runs on and the servos keep their torque, targets and the
        commands still on their way, so the robot's time and the trials' order stay those of one session."""
        steps, ctrl = self._steps, self.data.ctrl.copy()
        reset_data(self.sim, self.data)
        self.data.ctrl[:] = ctrl
        self.data.time = steps * self.timestep
        mujoco.mj_forward(self.model, self.data)
        self._torso_touched = False
        self._legs_touched = False

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    # --- servos ----------------------------------------------------------------------------------

    def positions(self, names: Sequence[str] | None = None) -> np.ndarray:
        """Joint readings (rad) as the servos' encoders give them."""
        idx = self._indices(names)
        out = np.zeros(idx.size)
        for k, i in enumerate(idx):
            adr = self.sim.qpos_adr[i]
            if adr < 0:
                continue
            value = self.data.qpos[adr]
            if self.sim.backlash_qpos_adr[i] >= 0:
                value += self.data.qpos[self.sim.backlash_qpos_adr[i]]
            out[k] = self.sim.reading_sign[i] * (value - self.sim.reading_offset[i])
        return out

    def velocities(self, names: Sequence[str] | None = None) -> np.ndarray:
        idx = self._indices(names)
        out = np.zeros(idx.size)
        for k, i in enumerate(idx):
            adr = self.sim.dof_adr[i]
            if adr < 0:
                continue
            value = self.data.qvel[adr]
            if self.sim.backlash_dof_adr[i] >= 0:
                value += self.data.qvel[self.sim.backlash_dof_adr[i]]
            out[k] = self.sim.reading_sign[i] * value
        return out

    def efforts(self, names: Sequence[str] | None = None) -> np.ndarray:
        """Servo torques (N m)."""
        idx = self._indices(names)
        act = self.sim.actuator_id[idx]
        out = np.zeros(idx.size)
        out[act >= 0] = self.data.actuator_force[act[act >= 0]]
        return self.sim.reading_sign[idx] * out

    def targets(self) -> np.ndarray:
        """The targets the servos act on now (after latency), in joint order; 0 for missing joints."""
        out = np.zeros(len(self.sim.joint_names))
        ok = self.sim.actuator_id >= 0
        out[ok] = self.data.ctrl[self.sim.actuator_id[ok]]
        return out

    def set_targets(self, values: np.ndarray | Mapping[str, float], names: Sequence[str] | None = None) -> None:
        """Goal positions (rad) in joint order, for ``names``, or as a {name: value} mapping. They reach
        the servos after the bus's delay (``SimModel.command_delays``); joints of removed legs ignore them."""
        if isinstance(values, Mapping):
            names, values = list(values.keys()), list(values.values())
        idx = self._indices(names)
        ctrl = (self._pending[-1][1] if self._pending else self.data.ctrl).copy()
        act = self.sim.actuator_id[idx]
        vals = np.asarray(values, dtype=float).reshape(-1)
        ctrl[act[act >= 0]] = vals[act >= 0]
        self._pending.append((self._delays.arrival(self._steps), ctrl))
        self._apply_due()

    def set_torque(self, enabled: bool, names: Sequence[str] | None = None) -> None:
        """Torque off makes the servos limp (no stiffness), as on hardware; on restores them."""
        act = self.sim.actuator_id[self._indices(names)]
        act = act[act >= 0]
        if enabled:
            self.model.actuator_gainprm[act] = self.sim.model.actuator_gainprm[act]
            self.model.actuator_biasprm[act] = self.sim.model.actuator_biasprm[act]
        else:
            self.model.actuator_gainprm[act, 0] = 0.0
            self.model.actuator_biasprm[act, :3] = 0.0

    def _apply_due(self) -> None:
        while self._pending and self._pending[0][0] <= self._steps:
            self.data.ctrl[:] = self._pending.popleft()[1]

    # --- time ------------------------------------------------------------------------------------

    def step(self, n: int = 1) -> None:
        torso, legs = self.sim.torso_sensor_adr, self._leg_sensors
        for _ in range(n):
            self._apply_due()
            mujoco.mj_step(self.model, self.data)
            self._steps += 1
            if torso >= 0 and self.data.sensordata[torso] > 0:
                self._torso_touched = True
            if legs.size and self.data.sensordata[legs].any():
                self._legs_touched = True

    def step_to(self, t: float) -> None:
        """Advance the physics until ``time >= t`` (whole steps)."""
        target = math.ceil(t / self.timestep - _STEP_EPS)
        if target > self._steps:
            self.step(target - self._steps)

    # --- ground truth ----------------------------------------------------------------------------

    def body_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Body position (3,) and quaternion (4, w x y z) in the world frame (the free-floating body's)."""
        root = self._root
        return self.data.qpos[root: root + 3].copy(), self.data.qpos[root + 3: root + 7].copy()

    def planar_pose(self) -> np.ndarray:
        """(x, y, yaw) of the body relative to its start, x along the start heading."""
        yaw0 = quat_to_rpy(self._start_quat)[2]
        xy = planar_displacement(self._start_pos, yaw0, self.body_pose()[0][None])[0]
        return np.array([xy[0], xy[1], self.attitude()[2]])

    def attitude(self) -> np.ndarray:
        """Roll, pitch, yaw of the body relative to its start attitude."""
        return quat_to_rpy(quat_relative(self._start_quat, self.body_pose()[1][None])[0])

    def foot_contacts(self) -> np.ndarray:
        """(legs,) bool: which feet touch the floor (False for missing legs)."""
        adr = self.sim.foot_sensor_adr
        out = np.zeros(adr.size, dtype=bool)
        out[adr >= 0] = self.data.sensordata[adr[adr >= 0]] > 0
        return out

    def end_effector(self) -> np.ndarray:
        """Arm end-effector position (3,) in the world frame."""
        return self.data.site(0).xpos.copy()

    def sense(self) -> dict[str, np.ndarray | float | bool]:
        """What a simulated robot can report beyond the HAL: foot contacts, body attitude, height, and what
        decides whether the episode is still valid (spec 3.1, ``sim.descriptors.alive``): whether the body
        touched the ground or two legs touched (at any physics step since the last reset), how upright the
        body is now, its speed and whether the state is finite. The arm reports its end effector; a robot
        imported without legs, nothing."""
        if not self.sim.legged:
            return {"end_effector": self.end_effector()} if self.robot == "arm" else {}
        finite = bool(np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel)))
        position, quat = self.body_pose()
        return {
            "contacts": self.foot_contacts(),
            "attitude": self.attitude(),
            "height": float(position[2]),
            "speed": float(np.max(np.abs(self.data.qvel))) if finite else math.inf,
            "torso_touched": self._torso_touched,
            "legs_touched": self._legs_touched,
            "upright": float(upright(quat)),
            "finite": finite,
        }

    # --- rendering -------------------------------------------------------------------------------

    def render(self, camera: str | int = hexapod.TRACKING_CAMERA, width: int = 640, height: int = 480) -> np.ndarray:
        """RGB image (H x W x 3, uint8) from one of the model's cameras (offscreen)."""
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height=height, width=width)
        renderer = self._renderers[key]
        renderer.update_scene(self.data, camera=camera)
        return renderer.render().copy()

