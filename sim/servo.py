"""Dynamixel position servos as MuJoCo actuators, built from the e-Manual's figures.

Gain. In position mode the firmware turns the position error (encoder ticks) into a PWM duty,
``PWM = K_PP x error`` with ``K_PP = Position P Gain (84) / 128``, and 885 PWM units are 100 % duty
(PWM Limit (36) at its default). A motor at rest gives its stall torque at 100 % duty, and a torque
proportional to the duty below it, so in SI units::

    kp = stall torque x (P Gain / 128) x (4096 / 2 pi) / 885   [N m/rad]

(MX-28(2.0): P Gain 850, 2.5 N m at 12 V: 12.2 N m/rad; the PWM saturates 133 ticks, 11.7 degrees, from
the goal.)

Torque-speed curve. A DC motor driven at duty ``d`` gives ``tau_s (d - omega / omega_0)``: stall torque at
rest, falling linearly to zero at the no-load speed at full duty. The duty part is a MuJoCo general
actuator, ``force = gainprm[0] ctrl + biasprm[0] + biasprm[1] q + biasprm[2] qdot`` with gainprm[0] = kp,
biasprm = (0, -kp, 0), i.e. ``kp (goal - q)``, clamped by forcerange +-tau_s as the PWM is by its limit. The
back-EMF part, ``-(tau_s / omega_0) qdot``, is joint damping: it sits outside the clamp (a clamped
biasprm[2] term would still give torque at the no-load speed whenever the P term is saturated) and both
integrators (Euler, implicitfast) integrate joint damping implicitly, which keeps stiff servos stable at any
time step the fidelity study tried (up to 10 ms).

Deadband. MuJoCo's actuators are affine, so a dead zone in the controller cannot be written as one. A
dry friction of ``kp x deadband`` on the joint (``frictionloss``) stops the servo wherever its P torque
is below that, i.e. within ``deadband`` of the goal, and holds it there: the same stall band, in the
model, so every simulator of a robot (HAL, emulated bus, batched episodes) has it. MuJoCo's friction is
a soft constraint that lets a joint creep under a constant load, so it is made as stiff as the time step
allows (``STIFF_SOLREF``, ``STIFF_SOLIMP``).

Backlash. A passive hinge in series with the servo joint, free within +-backlash/2 (the datasheet gives
the total play) and stopped there as stiffly as the step allows (gear teeth meeting; MuJoCo's default
limit would be a spring several times softer than the play is wide); the servo drives the motor side of
it, the encoder reads the output (both joints).

Angles are radians: the spec must have ``compiler.degree = False``.

The learning model uses the datasheet servo with ideal gears (no play, no deadband); the reality gap
(``sim.reality_gap``) varies every servo around it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco

TICKS_PER_TURN = 4096
PWM_FULL = 885  # PWM units at 100 % duty
P_GAIN_UNIT = 128  # K_PP = Position P Gain / 128
RPM = 2 * math.pi / 60
ARCMIN = math.pi / (180 * 60)
TICK = 2 * math.pi / TICKS_PER_TURN  # rad per encoder tick
BACKLASH_DAMPING = 0.01  # N m s/rad and kg m^2 of the play's hinge: enough to keep it stable
BACKLASH_ARMATURE = 0.0002
STIFF_SOLREF = [1e-6, 1.0]  # MuJoCo raises a time constant below 2 dt to 2 dt: the stiffest stable one
STIFF_SOLIMP = [0.99, 0.999, 0.001, 0.5, 2.0]


def backlash_joint(servo: str) -> str:
    return f"{servo}_backlash"


@dataclass(frozen=True)
class Servo:
    """One position servo: datasheet figures (at 12 V) and what the model makes of them."""

    name: str
    stall_torque: float  # N m
    no_load_speed: float  # rad/s
    p_gain: float  # Position P Gain (84), control-table units
    armature: float  # kg m^2: rotor inertia times the gear ratio squared
    datasheet_backlash: float  # rad of total play, as the e-Manual gives it
    backlash: float = 0.0  # rad of total play in the model
    deadband: float = 0.0  # rad
    gain_scale: float = 1.0  # effective P gain relative to the datasheet's

    @property
    def kp(self) -> float:
        """Stiffness (N m/rad) of the unsaturated P controller (see the module docstring)."""
        return (self.gain_scale * self.stall_torque * (self.p_gain / P_GAIN_UNIT) * (TICKS_PER_TURN / (2 * math.pi))
                / PWM_FULL)

    @property
    def back_emf(self) -> float:
        """Joint damping (N m s/rad) that takes the full-duty torque to zero at the no-load speed."""
        return self.stall_torque / self.no_load_speed

    def varied(self, gain: float = 1.0, torque: float = 1.0, speed: float = 1.0, deadband: float = 0.0,
               backlash: float = 0.0) -> Servo:
        """This servo with its P gain, stall torque and no-load speed scaled and a deadband and play (rad).
        A weaker motor (lower supply, worn brushes) also gives less torque per tick, so ``torque`` scales
        kp too."""
        return replace(self, gain_scale=self.gain_scale * gain, stall_torque=self.stall_torque * torque,
                       no_load_speed=self.no_load_speed * speed, deadband=deadband, backlash=backlash)

    def add(self, spec: mujoco.MjSpec, body: mujoco.MjsBody, name: str, axis: list[float], limit: float) -> None:
        """A hinge ``name`` on ``body`` within +-limit, driven by an actuator of the same name."""
        body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis, range=[-limit, limit])
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.ctrlrange = [-limit, limit]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        self.configure(spec, name)

    def configure(self, spec: mujoco.MjSpec, name: str) -> None:
        """Give the joint and actuator ``name`` this servo's parameters (and its play, if any)."""
        joint = spec.joint(name)
        joint.damping = [self.back_emf, 0.0, 0.0]  # linear damping only
        joint.armature = self.armature
        joint.frictionloss = self.kp * self.deadband
        joint.solref_friction, joint.solimp_friction = STIFF_SOLREF, STIFF_SOLIMP
        act = spec.actuator(name)
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0] = self.kp
        act.biasprm[0], act.biasprm[1], act.biasprm[2] = 0.0, -self.kp, 0.0
        act.forcerange = [-self.stall_torque, self.stall_torque]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        play = spec.joint(backlash_joint(name))
        if self.backlash <= 0:
            if play is not None:
                spec.delete(play)
            return
        if play is None:
            play = joint.parent.add_joint(name=backlash_joint(name), type=mujoco.mjtJoint.mjJNT_HINGE,
                                          axis=list(joint.axis), damping=BACKLASH_DAMPING,
                                          armature=BACKLASH_ARMATURE)
            play.solref_limit, play.solimp_limit = STIFF_SOLREF, STIFF_SOLIMP
        play.range = [-self.backlash / 2, self.backlash / 2]


MX28 = Servo("MX-28(2.0)", stall_torque=2.5, no_load_speed=55 * RPM, p_gain=850, armature=0.003,
             datasheet_backlash=20 * ARCMIN)
"""MX-28AR/AT, protocol 2.0 firmware (e-Manual): 2.5 N m and 55 rpm at 12 V, Position P Gain 850 by default,
193:1 gears with 20 arcmin (0.33 degrees) of backlash."""

XM430_W350 = Servo("XM430-W350", stall_torque=4.1, no_load_speed=46 * RPM, p_gain=800, armature=0.01,
                   datasheet_backlash=15 * ARCMIN)
"""XM430-W350 (e-Manual): 4.1 N m and 46 rpm at 12 V, Position P Gain 800 by default, 353.5:1 gears; its page
gives no backlash, so 15 arcmin, the figure of the X series' pages."""
