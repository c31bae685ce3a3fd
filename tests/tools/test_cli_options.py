"""Bad numbers and bad damage on the command line: exit 2 and one line that names the option, before any work."""

from __future__ import annotations

import pytest

from tools.cli import main

MAP = "sim/maps/hexapod-duty.npz"


@pytest.mark.parametrize(("argv", "option"), [
    (["recover", "--map", MAP, "--runs", "0"], "--runs"),
    (["recover", "--map", MAP, "--max-trials", "0"], "--max-trials"),
    (["recover", "--map", MAP, "--seed", "-1"], "--seed"),
    (["recover", "--map", MAP, "--settle", "nan"], "--settle"),
    (["recover", "--map", MAP, "--settle", "1e12"], "--settle"),
    (["recover", "--map", MAP, "--reality-gap", "-1"], "--reality-gap"),
    (["recover", "--map", MAP, "--damage", "C4", "--leg", "7"], "--leg"),
    (["recover", "--map", MAP, "--robot", "arm", "--target", "inf", "0"], "--target"),
    (["demo", "--elites", "-1"], "--elites"),
    (["sim", "run", "--duration", "inf"], "--duration"),
    (["sim", "run", "--period", "0"], "--period"),
    (["sim", "bench", "--episodes", "0"], "--episodes"),
    (["sim", "bench", "--threads", "-2"], "--threads"),
    (["tbr", "--out", "x.npz", "--generations", "0"], "--generations"),
    (["tbr", "--out", "x.npz", "--rho", "-0.1"], "--rho"),
    (["t-resilience", "--budget", "0"], "--budget"),
    (["map", "new", "--task", "arm", "--out", "x.npz", "--evals", "0"], "--evals"),
    (["map", "new", "--task", "arm", "--out", "x.npz", "--evals", "10", "--workers", "-3"], "--workers"),
    (["map", "new", "--task", "arm", "--out", "x.npz", "--evals", "10", "--batch", "-5"], "--batch"),
    (["map", "new", "--task", "arm", "--out", "x.npz", "--evals", "10", "--cvt", "-5"], "--cvt"),
    (["map", "new", "--task", "arm", "--out", "x.npz", "--evals", "10", "--seed", "-1"], "--seed"),
    (["map", "new", "--task", "arm", "--out", "x.npz", "--evals", "10", "--dask", "local:1",
      "--dask-timeout", "0"], "--dask-timeout"),
    (["servo", "move", "--port", "/dev/null", "--id", "1", "nan"], "POSITION"),
    (["servo", "set-id", "--port", "/dev/null", "--id", "1", "300"], "NEW_ID"),
    (["servo", "monitor", "--port", "/dev/null", "--rate", "0"], "--rate"),
    (["emulate", "--robot", "hexapod", "--drop-rate", "1.5"], "--drop-rate"),
    (["emulate", "--robot", "hexapod", "--speed", "-1"], "--speed"),
])
def test_out_of_range_numbers_exit_2_on_one_line(capsys, argv, option):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and f"argument {option}" in captured.err and "expected" in captured.err


@pytest.mark.parametrize("value", ["inf", "nan", "1e300"])
def test_a_non_finite_or_huge_si_value_is_one_line(capsys, value):
    from hal import shipped
    from hal.dynamixel import PtyServer, ServoChain

    with PtyServer(ServoChain.from_description(shipped("arm"), return_delay=0)) as server:
        assert main(["servo", "write", "--port", server.path, "--id", "1", "goal_position", value, "--si"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "goal_position" in err


@pytest.mark.parametrize(("argv", "message"), [
    (["sim", "run", "--damage", "stuck3"], "stuck3 is a condition of the arm, not of the hexapod"),
    (["sim", "run", "--robot", "arm", "--damage", "C4"], "C4 is a condition of the hexapod, not of the arm"),
    (["sim", "run", "--damage", "C9"], "unknown damage 'C9'"),
    (["sim", "run", "--damage", "C4:9"], "leg must be 0..5, got 9"),
    (["sim", "run", "--damage", "C4:2", "--leg", "3"], "C4:2 names leg(s) [2] but legs [3]"),
    (["sim", "run", "--robot", "arm", "--damage", "stuck9"], "arm joint must be 0..7, got 9"),
    (["recover", "--map", MAP, "--leg", "2"], "--leg 2 without --damage"),
    (["tbr", "--out", "x.npz", "--backend", "hardware"], "--backend hardware needs the robot's description"),
])
def test_damage_and_backend_errors_name_what_is_wrong(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert "adapt recover" not in err

