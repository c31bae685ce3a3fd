"""Calibration by hand (offsets, signs, limits) against emulated servos that the test moves like a person would."""

import json
import math
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from hal import ConfigurationError, load_description, shipped
from hal.description import SHIPPED_DIR, parse_description, rewrite_joints, save_description, tomllib
from hal.dynamixel import DynamixelBus, MemoryTransport, PtyServer, ServoChain
from hal.homing import CalibrationError, CalibrationPlan, Step, calibrate, uncalibrated
from tests.hal.fakes import FakeClock
from tools.cli import main

TICK = 2 * math.pi / 4096

# the robot as built: servo angle at neutral, direction, reachable joint range (rad)
TRUE = {
    "joint0": (0.30, 1, (-1.2, 1.0)),
    "joint1": (-0.45, -1, (-0.8, 1.3)),
    "joint2": (0.0, -1, (-1.5, 0.4)),
}


class Hands:
    """The person at the robot: poses joints in the emulator's plant when the procedure asks.

    During a range step the joint sweeps from its lowest to its highest angle and back as the clock
    runs (a cosine over the recording time), so the recording must see both ends.
    """

    def __init__(self, chain, names, truth, clock=None, swap=(), lazy=()):
        self.chain, self.names, self.truth, self.clock = chain, list(names), truth, clock
        self.q = dict.fromkeys(self.names, 0.0)  # joint angles
        self.swap, self.lazy = set(swap), set(lazy)
        self.sweep = None
        self.said = []
        self.pose()

    def pose(self):
        for i, name in enumerate(self.names):
            offset, sign, _ = self.truth.get(name, (0.0, 1, None))
            self.chain.plant.position[i] = offset + sign * self.q[name]

    def confirm(self, step):
        self.q = dict.fromkeys(self.names, 0.0)
        self.sweep = None
        if step.kind == "positive" and step.joint not in self.lazy:
            moved = next(iter(self.swap - {step.joint})) if step.joint in self.swap else step.joint
            self.q[moved] = 0.3
        if step.kind == "range":
            self.sweep = (step.joint, self.clock.now(), step.seconds)
        self.tick(None)

    def tick(self, _t):
        if self.sweep is not None:
            name, start, seconds = self.sweep
            low, high = self.truth[name][2]
            phase = (self.clock.now() - start) / seconds
            self.q[name] = low + (high - low) * (0.5 - 0.5 * math.cos(2 * math.pi * phase))
        self.pose()

    def say(self, text):
        self.said.append(text)


class MovingClock(FakeClock):
    """Simulated time that tells the hands each time it moves."""

    def __init__(self):
        super().__init__()
        self.listeners = []

    def sleep_until(self, t):
        super().sleep_until(t)
        for listener in self.listeners:
            listener(self.t)


def arm3(tmp_path, port="/dev/ttyUSB0"):
    """The shipped arm's file cut to its first three joints, comments and all."""
    text = (SHIPPED_DIR / "arm.toml").read_text()
    head, *tables = text.split("[[joints]]")
    text = head + "[[joints]]" + "[[joints]]".join(tables[:3])
    path = tmp_path / "arm3.toml"
    path.write_text(text.replace('port = "/dev/ttyUSB0"', f'port = "{port}"'))
    return path


def run_calibration(d, plan, truth=TRUE, **hands_options):
    clock = MovingClock()
    chain = ServoChain.from_description(uncalibrated(d), return_delay=0, clock=clock.now)
    hands = Hands(chain, d.joint_names, truth, clock, **hands_options)
    clock.listeners.append(hands.tick)
    bus = DynamixelBus.from_description(uncalibrated(d), transport=MemoryTransport(chain), margin=0.003)
    try:
        return calibrate(bus, d, hands, clock, plan), hands, clock
    finally:
        bus.close()


PLAN = CalibrationPlan(margin=0.05, range_time=2.0, rate=25.0, samples=3)


def test_offsets_signs_and_limits_come_from_the_motions(tmp_path):
    path = arm3(tmp_path)
    d = load_description(path)
    result, hands, clock = run_calibration(d, PLAN)
    assert clock.t >= 3 * PLAN.range_time and "torque is off" in hands.said[0]
    for j in result.description.joints:
        offset, sign, (low, high) = TRUE[j.name]
        assert j.sign == sign and abs(j.offset - offset) <= TICK
        assert abs(j.limits[0] - (low + PLAN.margin)) <= 2 * TICK and abs(j.limits[1] - (high - PLAN.margin)) <= 2 * TICK
        assert low < j.limits[0] < 0 < j.limits[1] < high  # inside what was reached
    assert [r.name for r in result.joints] == list(TRUE)
    text = path.read_text()
    new = rewrite_joints(text, result.description.joints, str(path), path.parent)
    backup = save_description(path, new)
    assert backup == tmp_path / "arm3.toml.bak" and backup.read_text() == text
    written = load_description(path)
    assert written.joints == result.description.joints and written.bus == d.bus
    assert "# The 8-joint planar arm" in path.read_text()  # the file's comments are kept
    assert not list(tmp_path.glob(".arm3.toml.*"))  # no temporary left behind


def test_a_plan_picks_joints_and_the_others_keep_their_calibration(tmp_path):
    d = load_description(arm3(tmp_path))
    plan = replace(PLAN, joints=("joint2", "joint0"))
    result, _, _ = run_calibration(d, plan)
    assert [r.name for r in result.joints] == ["joint2", "joint0"]
    assert result.description.joints[1] == d.joints[1]
    assert result.description.joints[2].sign == -1


def test_a_plan_file_is_validated(tmp_path):
    path = tmp_path / "plan.toml"
    path.write_text('joints = ["joint1"]\nmargin = 0.1\nrange_time = 4\n')
    assert CalibrationPlan.from_toml(path) == CalibrationPlan(joints=("joint1",), margin=0.1, range_time=4.0)
    path.write_text("margn = 0.1\n")
    with pytest.raises(ConfigurationError) as info:
        CalibrationPlan.from_toml(path)
    assert "did you mean 'margin'?" in info.value.one_line()
    with pytest.raises(ConfigurationError, match="a joint of arm"):
        run_calibration(load_description(arm3(tmp_path)), replace(PLAN, joints=("elbow",)))


def test_a_joint_that_does_not_move_or_moves_another_is_named(tmp_path):
    d = load_description(arm3(tmp_path))
    with pytest.raises(CalibrationError, match=r"joint1 \(id 2\) moved \+0.000 rad"):
        run_calibration(d, PLAN, lazy={"joint1"})
    with pytest.raises(CalibrationError, match="joint1 \\(id 2\\) moved most when joint0 \\(id 1\\)") as info:
        run_calibration(d, PLAN, swap={"joint0", "joint1"})
    assert "ids look swapped" in info.value.hint


def test_a_range_that_misses_the_neutral_pose_is_refused(tmp_path):
    d = load_description(arm3(tmp_path))
    truth = dict(TRUE, joint0=(0.3, 1, (0.2, 1.0)))
    with pytest.raises(CalibrationError, match="does not hold the neutral pose"):
        run_calibration(d, PLAN, truth=truth)


def test_save_refuses_an_invalid_description_and_keeps_the_old_file(tmp_path):
    path = arm3(tmp_path)
    text = path.read_text()
    with pytest.raises(Exception, match="limits"):
        save_description(path, text.replace("limits = [-1.5707963267948966", "limits = [9.0", 1))
    assert path.read_text() == text and not (tmp_path / "arm3.toml.bak").exists()


def test_rewrite_falls_back_to_the_whole_file_when_the_layout_is_unusual(tmp_path):
    path = arm3(tmp_path)
    text = path.read_text().replace("limits = [-1.5707963267948966, 1.5707963267948966]",
                                    "limits = [\n  -1.5707963267948966,\n  1.5707963267948966,\n]", 1)
    d = load_description(path)
    joints = (replace(d.joints[0], sign=-1, offset=0.1, limits=(-0.5, 0.5)),) + d.joints[1:]
    out = rewrite_joints(text, joints)
    assert parse_description(tomllib.loads(out)).joints == joints


def test_calibrate_command_with_a_person_at_the_keyboard(tmp_path, monkeypatch, capsys):
    """The CLI over a serial port: prompts answered in order, the joint swept by a thread while recording."""
    d0 = load_description(arm3(tmp_path))
    chain = ServoChain.from_description(uncalibrated(d0), return_delay=0)
    with PtyServer(chain) as server:
        path = arm3(tmp_path, server.path)
        plan = tmp_path / "plan.toml"
        plan.write_text('joints = ["joint0", "joint1"]\nrange_time = 0.8\nrate = 50\nsamples = 2\n')
        hands = Hands(chain, d0.joint_names, TRUE)
        steps = [Step("neutral", None, ""), Step("positive", "joint0", ""), Step("positive", "joint1", ""),
                 Step("range", "joint0", ""), Step("range", "joint1", "")]
        answers = iter(steps + ["y"])

        def person(prompt=""):
            step = next(answers)
            if step == "y":
                return "y"
            hands.confirm(replace(step, kind="neutral") if step.kind == "range" else step)
            if step.kind == "range":
                _, sign, (low, high) = TRUE[step.joint]
                hands.q[step.joint] = low
                hands.pose()

                def sweep():
                    time.sleep(0.25)
                    hands.q[step.joint] = high
                    hands.pose()
                    time.sleep(0.2)
                    hands.q[step.joint] = 0.0
                    hands.pose()

                threading.Thread(target=sweep, daemon=True).start()
            return ""

        monkeypatch.setattr("builtins.input", person)
        code = main(["robot", "calibrate", str(path), "--plan", str(plan), "--json"])
        out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(out)
    assert doc["written"] and doc["backup"] == f"{path}.bak" and "+sign = -1" in doc["diff"]
    assert "press Enter" in err  # prompts go to stderr with --json
    written = load_description(path)
    for j in written.joints[:2]:
        offset, sign, (low, high) = TRUE[j.name]
        assert j.sign == sign and abs(j.offset - offset) <= TICK
        assert np.allclose(j.limits, (low + 0.05, high - 0.05), atol=2 * TICK)
    assert written.joints[2] == d0.joints[2]


def test_calibrate_refuses_a_shipped_description_and_needs_an_answer(tmp_path, capsys, monkeypatch):
    assert main(["robot", "calibrate", "hexapod"]) == 2
    err = capsys.readouterr().err
    assert "ships with the package" in err and "`cp " in err
    chain = ServoChain.from_description(shipped("arm"), return_delay=0)

    def no_terminal(prompt=""):
        raise EOFError

    monkeypatch.setattr("builtins.input", no_terminal)
    with PtyServer(chain) as server:
        path = arm3(tmp_path, server.path)
        assert main(["robot", "calibrate", str(path)]) == 2
    assert "pass --yes" in capsys.readouterr().err
    assert not chain.servo(1).torque  # the procedure switched torque off and left it off
