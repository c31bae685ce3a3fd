"""Trial logs: `--log` of recover, tbr and sim run, loading them, replaying a trial, exporting an elite."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hal import shipped
from hal.errors import AdaptError, ConfigurationError
from hal.interfaces import WallClock
from hal.robot import JointLimits, Robot
from hal.testing import EmulatedChain
from learning import logs, mapfile
from learning.transferability import RobotEpisodes
from tests.hal.fakes import FakeBus, FakeClock, FakeOdometry
from tests.learning.test_tbr_fakes import FakeEndpointSim
from tools import cmd_tbr, scenarios
from tools.cli import main

ARM_MAP = Path(__file__).resolve().parents[2] / "sim" / "maps" / "arm.npz"


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    code = main([*argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def arm_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One logged trial of the simulated arm moving to a random posture."""
    path = tmp_path_factory.mktemp("logs") / "arm.npz"
    code = main(["sim", "run", "--robot", "arm", "--gait", "random", "--seed", "4", "--duration", "0.6",
                 "--log", str(path), "--json"])
    assert code == 0
    return path


def test_sim_run_log_loads_with_one_call(arm_log):
    path = arm_log
    log = logs.load(path)
    assert log.header["command"] == "sim run" and log.header["metadata"]["robot"] == "arm" and len(log) == 1
    trial = log.trial(0)
    assert trial.commands.shape == trial.joint_positions.shape == (20, 8)
    assert np.allclose(trial.command_times, 0.03 * np.arange(20)) and trial.timestamps[-1] == pytest.approx(0.6)
    assert trial.info["controller"] == "ArmPosture" and len(trial.info["params"]) == 8
    assert trial.info["joints"] == list(shipped("arm").joint_names) and trial.info["settle"] == 0.0
    assert "end_effector" in trial.sensed and len(trial.scores["end_effector"]) == 2
    columns = log.columns()
    assert len(columns["t"]) == 20 and np.array_equal(columns["command.joint3"], trial.commands[:, 3])
    assert "arr_0" not in np.load(path).files  # numpy opens it as an archive of arrays too
    with pytest.raises(Exception, match="a trial in 0..0"):
        log.trial(3)


def test_a_logged_trial_replays_on_the_emulator(arm_log):
    """On the in-memory emulator (virtual clock): the replayed joints follow the logged commands."""
    trial = logs.load(arm_log).trial(0)
    chain = EmulatedChain(shipped("arm"))
    with chain.robot() as robot:
        robot.enable()
        replayed = logs.replay(trial, robot).trajectory
    assert np.array_equal(replayed.commands, trial.commands)
    assert np.allclose(replayed.joint_positions[-1], trial.commands[-1], atol=0.003)  # a tick is 0.0015 rad
    assert np.allclose(chain.joint_positions(), trial.commands[-1], atol=0.003)
    assert chain.clock.now() == pytest.approx(0.6, abs=0.05)


def test_adapt_replay_on_a_serial_port_and_in_simulation(arm_log, tmp_path, capsys):
    path = arm_log
    emulator = EmulatedChain(shipped("arm"), clock=WallClock(), return_delay=0)
    server = emulator.serve()
    try:
        doc = run_cli(capsys, "replay", str(path), "--trial", "0", "--port", server.path,
                      "--log", str(tmp_path / "replay.npz"))
    finally:
        server.stop()
    assert doc["commands_match"] and doc["ticks"] == 20
    assert max(doc["final_error"]) < 0.003
    replay = logs.load(tmp_path / "replay.npz")
    assert replay.header["command"] == "replay" and replay[0].scores["replay_of"] == str(path)
    assert np.array_equal(replay[0].commands, logs.load(path)[0].commands)
    doc = run_cli(capsys, "replay", str(path), "--sim")
    assert doc["max_difference_from_log"] < 1e-9  # the simulation replays exactly what it logged


def test_replay_refuses_another_robot_and_a_missing_trial(arm_log, capsys):
    trial = logs.load(arm_log).trial(0)
    hexapod = EmulatedChain(shipped("hexapod"))
    with pytest.raises(ConfigurationError, match="the joints of hexapod") as info:
        logs.replay(trial, hexapod.robot())
    assert info.value.hint == "replay a trial on the kind of robot that ran it"
    assert main(["replay", str(arm_log), "--trial", "5", "--sim"]) == 2
    assert "a trial in 0..0" in capsys.readouterr().err


def test_recover_logs_every_trial_with_its_map_cell(tmp_path, capsys):
    path = tmp_path / "recover.npz"
    code = main(["recover", "--map", str(ARM_MAP), "--robot", "arm", "--damage", "stuck3", "--max-trials", "2",
                 "--log", str(path)])
    out = capsys.readouterr().out
    assert code == 0
    elites = mapfile.load(ARM_MAP)
    shown = [int(line.split()[2]) for line in out.splitlines()[1:3]]
    log = logs.load(path)
    assert len(log) == 2 and [t.scores["map_cell"] for t in log] == shown
    assert [int(elites.cells[t.scores["row"]]) for t in log] == shown  # the grid cell, not the row
    assert all(shown[i] != log[i].scores["row"] for i in range(2))
    for t in log:
        assert np.allclose(t.info["params"], elites.params[t.scores["row"]])
        assert t.info["settle"] == 1.0 and isinstance(t.score, float)
    assert main(["recover", "--map", str(ARM_MAP), "--robot", "arm", "--max-trials", "1", "--log", str(path)]) == 2
    assert "exists" in capsys.readouterr().err  # a log is the record of one run: never overwritten


def test_tbr_logs_each_transfer(tmp_path, capsys, monkeypatch):
    names = shipped("hexapod").joint_names

    def robot():
        clock = FakeClock()
        return Robot(FakeBus(names, clock), JointLimits(names, np.full(18, -2.0), np.full(18, 2.0)), clock,
                     FakeOdometry(clock))

    monkeypatch.setattr(cmd_tbr, "_simulator", lambda *a, **k: FakeEndpointSim())
    monkeypatch.setattr(cmd_tbr, "_transfer_robot", lambda args, duration: RobotEpisodes(
        robot, scenarios.scenario("hexapod").needs("endpoint_controller"), duration=duration))
    path = tmp_path / "tbr.npz"
    doc = run_cli(capsys, "tbr", "--generations", "8", "--pop-size", "8", "--transfer-every", "4",
                  "--out", str(tmp_path / "rep.npz"), "--log", str(path))
    log = logs.load(path)
    assert len(log) == doc["transfers"] == 2 and log.header["command"] == "tbr"
    for t, row in zip(log, doc["transfer_log"], strict=True):
        assert t.scores["generation"] == row["generation"] and t.scores["error_m"] == pytest.approx(row["error_m"])
        assert t.poses[-1, 0] == pytest.approx(0.3, abs=0.01)  # the fake odometry walks 0.1 m/s for 3 s


def test_map_export_round_trips_through_sim_run(tmp_path, capsys):
    elites = mapfile.load(ARM_MAP)
    cell = int(elites.cells[17])
    out = tmp_path / "elite.json"
    exported = run_cli(capsys, "map", "export", str(ARM_MAP), "--cell", str(cell), "--out", str(out))
    assert exported["cell"] == cell and np.allclose(exported["params"], elites.params[17])
    ran = run_cli(capsys, "sim", "run", "--robot", "arm", "--gait", str(out), "--duration", "0.3")
    assert np.allclose(ran["params"], elites.params[17])
    assert np.allclose(ran["expected"], elites.descriptors[17], atol=1e-6)
    best = run_cli(capsys, "map", "export", str(ARM_MAP), "--cell", "best", "--out", str(tmp_path / "best.npy"))
    assert np.allclose(np.load(tmp_path / "best.npy"), elites.params[int(np.argmax(elites.performance))])
    assert best["performance"] == pytest.approx(float(elites.performance.max()))
    empty = next(c for c in range(10**6) if c not in set(elites.cells.tolist()))
    assert main(["map", "export", str(ARM_MAP), "--cell", str(empty), "--out", str(out)]) == 2
    assert "holds no elite" in capsys.readouterr().err


def test_the_log_as_a_data_frame(arm_log):
    log = logs.load(arm_log)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(AdaptError, match="needs pandas"):
            log.frame()
        return
    frame = log.frame()
    assert len(frame) == 20 and {"trial", "t", "command.joint0", "position.joint7"} <= set(frame.columns)
