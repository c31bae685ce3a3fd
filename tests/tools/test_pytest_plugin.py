"""The pytest plugin as its users meet it: the README's example, the real-port switch, the markers."""

from __future__ import annotations

import re
import textwrap
from importlib.metadata import entry_points
from pathlib import Path

import pytest

import hal.connect  # noqa: F401 - imported once here: in-process pytest runs drop what they import
from hal import load_description
from hal.interfaces import WallClock
from hal.testing import EmulatedChain

pytest_plugins = ["pytester"]

README = Path(__file__).resolve().parents[2] / "README.md"


def _readme_example() -> str:
    """The test file the README shows under "Testing your robot code"."""
    section = README.read_text().split("## Testing your robot code", 1)[1]
    return re.search(r"```python\n(# test_pan_tilt\.py.*?)```", section, re.S).group(1)


def _pan_tilt_toml(example: str) -> str:
    return re.search(r'PAN_TILT = """(.*?)"""', example, re.S).group(1)


def _run(pytester, *args):
    """An in-process run without the hypothesis plugin (it imports hypothesis anew in every run: a second each)."""
    return pytester.runpytest("-p", "no:hypothesispytest", *args)


def test_the_plugin_is_installed_with_the_package():
    assert "tools.pytest_plugin" in [e.value for e in entry_points(group="pytest11") if e.name == "adapt"]


def test_the_readme_example_runs_on_the_emulator_faster_than_real_time(pytester):
    pytester.makepyfile(test_pan_tilt=_readme_example())
    result = _run(pytester, "-rs")
    result.assert_outcomes(passed=3, skipped=1)
    result.stdout.fnmatch_lines(["*needs the real robot: run with --robot-port*"])


def test_the_readme_example_on_a_real_port_skips_what_needs_the_emulator(pytester, tmp_path):
    example = _readme_example()
    config = tmp_path / "pan_tilt.toml"
    config.write_text(_pan_tilt_toml(example))
    pytester.makepyfile(test_pan_tilt=example)
    robot = EmulatedChain(load_description(config), clock=WallClock(), initial={"pan": 0.3})
    server = robot.serve()  # a serial port with the two servos on it, as the real robot's would be
    try:
        result = _run(pytester, "-rs", "--robot-port", server.path, "--robot-config", str(config))
    finally:
        server.stop()
    result.assert_outcomes(passed=2, skipped=2)
    result.stdout.fnmatch_lines([f"*needs the emulated servos*the robot at {server.path} is under test*"])


def test_the_fixtures_share_one_virtual_clock_and_reach_shipped_robots(pytester):
    pytester.makepyfile(textwrap.dedent("""
        import time
        import pytest
        from hal.errors import MissingServo

        pytestmark = pytest.mark.robot_description("arm")

        def test_one_clock(robot, servo_bus, emulated_chain, virtual_clock):
            assert robot.clock is virtual_clock and servo_bus.clock is virtual_clock
            assert emulated_chain.clock is virtual_clock and len(robot.joint_names) == 8

        def test_a_lost_reply_costs_a_timeout_of_robot_time_only(robot, fault_injector, virtual_clock):
            before, wall = virtual_clock.now(), time.perf_counter()
            fault_injector.drop(count=2)
            robot.read_positions()
            assert virtual_clock.now() - before > 2 * 0.015  # two timeouts of the port's 15 ms margin
            assert time.perf_counter() - wall < 2 * 0.015  # waited for real, the timeouts alone would take this

        def test_a_removed_servo_is_missing(robot, fault_injector):
            fault_injector.remove("joint3")
            with pytest.raises(MissingServo) as info:
                robot.read_positions()
            assert info.value.servo_id == 4
            fault_injector.restore("joint3")
            assert robot.read_positions().shape == (8,)

        def test_a_serial_port_path(servo_port, pty_chain):
            from hal.dynamixel import DynamixelPort, SerialTransport
            with DynamixelPort(SerialTransport(servo_port)) as port:
                assert [p.id for p in port.scan()] == list(range(1, 9))
    """))
    _run(pytester).assert_outcomes(passed=4)


def test_a_test_without_a_robot_is_told_how_to_name_one(pytester):
    pytester.makepyfile("def test_it(robot):\n    pass\n")
    result = _run(pytester)
    result.assert_outcomes(errors=1)
    result.stdout.fnmatch_lines(["*no robot to test: mark the test @pytest.mark.robot_description*"])


def test_the_markers_are_registered(pytester):
    result = _run(pytester, "--markers")
    result.stdout.fnmatch_lines(["*hardware: needs the real robot*", "*emulator: needs the emulated servos*"])
    pytester.makepyfile(textwrap.dedent("""
        import pytest

        @pytest.mark.emulator
        def test_emulated():
            pass
    """))
    _run(pytester, "--strict-markers").assert_outcomes(passed=1)
    _run(pytester, "--robot-port", "/dev/null").assert_outcomes(skipped=1)


@pytest.mark.slow
def test_the_sim_robot_fixture(pytester):
    pytester.makepyfile(textwrap.dedent("""
        import pytest

        @pytest.mark.sim_robot("arm")
        def test_arm(sim_robot):
            sim_robot.enable()
            sim_robot.clock.sleep(0.1)
            assert sim_robot.kind == "arm" and sim_robot.clock.now() >= 0.1
    """))
    pytester.runpytest_subprocess().assert_outcomes(passed=1)
