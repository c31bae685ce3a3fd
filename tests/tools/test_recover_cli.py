"""`adapt recover` end to end on the simulated arm (shipped map) and hexapod (a small map written here)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controllers import TRIPOD_PARAMS
from learning import mapfile
from learning.archive import GridArchive
from tools.cli import main

ARM_MAP = Path(__file__).resolve().parents[2] / "sim" / "maps" / "arm.npz"


def run_cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def hexapod_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Tripod variants with made-up descriptors and performances: enough for M-BOA to pick gaits."""
    rng = np.random.default_rng(0)
    archive = GridArchive.centred([5] * 6, [0.0] * 6, [1.0] * 6, 36)
    params = np.clip(TRIPOD_PARAMS + rng.choice([-0.1, 0.0, 0.1], (80, 36)), 0, 1)
    descriptors = rng.uniform(0, 1, (80, 6)).round(2)
    performance = rng.uniform(0.1, 0.6, 80)
    archive.add(params, descriptors, performance)
    return mapfile.save(tmp_path_factory.mktemp("maps") / "hexapod.npz", archive,
                        {"robot": "hexapod", "task": "hexapod-duty", "duration": 5.0})


def test_arm_json_document(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(capsys, "recover", "--map", str(ARM_MAP), "--robot", "arm", "--damage", "stuck3",
                           "--runs", "2", "--seed", "1", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["robot"] == "arm" and doc["damage"] == "stuck3" and len(doc["runs"]) == 2
    for run in doc["runs"]:
        assert isinstance(run["trials"], int) and 1 <= run["trials"] <= 20
        assert isinstance(run["best"], float) and isinstance(run["stopped"], str)
        assert run["stopped"].startswith(("threshold", "cap"))
        assert run["best"] >= -0.05 or run["trials"] == 20
        assert len(run["log"]) == run["trials"]
        assert {"cell", "predicted", "measured", "elapsed"} <= set(run["log"][0])


def test_hexapod_live_table_summary_and_plot(capsys: pytest.CaptureFixture[str], hexapod_map: Path,
                                             tmp_path: Path) -> None:
    plot = tmp_path / "recovery.png"
    code, out, _ = run_cli(capsys, "recover", "--map", str(hexapod_map), "--robot", "hexapod", "--damage", "C4",
                           "--leg", "2", "--max-trials", "2", "--settle", "0.5", "--plot", str(plot))
    assert code == 0
    lines = out.splitlines()
    assert lines[0].split() == ["run", "trial", "cell", "predicted", "measured", "elapsed_s"]
    end = next(i for i, line in enumerate(lines) if line.split()[:2] == ["run", "trials"])
    rows = [line.split() for line in lines[1:end]]
    assert 1 <= len(rows) <= 2 and all(float(r[5]) == pytest.approx(5.5, abs=0.05) for r in rows)
    assert lines[end + 2].split()[1] == str(len(rows))  # the summary's trial count
    assert plot.exists() and plot.stat().st_size > 1000


def test_bad_damage_is_one_error_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_cli(capsys, "recover", "--map", str(ARM_MAP), "--robot", "arm", "--damage", "C9")
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1


def test_map_of_another_robot_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(capsys, "recover", "--map", str(ARM_MAP), "--robot", "hexapod", "--damage", "C4",
                           "--leg", "1")
    assert code == 2 and "arm" in err


def test_state_model_with_learned_prior_on_the_arm(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(capsys, "recover", "--map", str(ARM_MAP), "--robot", "arm", "--damage", "offset3",
                           "--model", "state", "--learn-prior", "--no-reality-gap", "--json")
    assert code == 0
    doc = json.loads(out)
    (run,) = doc["runs"]
    assert doc["model"] == "state" and doc["learn_prior"] and run["method"] == "it&e-state"
    assert run["best"] >= -0.05 or run["trials"] == 20
    code, _, err = run_cli(capsys, "recover", "--map", str(ARM_MAP), "--robot", "hexapod", "--model", "state")
    assert code == 2 and "arm" in err


@pytest.mark.slow
def test_emulated_backend_measures_what_the_simulated_one_does(capsys: pytest.CaptureFixture[str]) -> None:
    docs = []
    for backend in ("sim", "emulated"):
        code, out, _ = run_cli(capsys, "recover", "--map", str(ARM_MAP), "--robot", "arm", "--damage", "offset4",
                               "--backend", backend, "--no-reality-gap", "--settle", "0.5", "--json")
        assert code == 0
        docs.append(json.loads(out))
    sim_log, emu_log = (d["runs"][0]["log"] for d in docs)
    # the first trial is the map's best on both; later ones can part where two cells are nearly tied, since the
    # emulated goals are servo ticks (tests/learning/test_ite_emulated.py compares at the servos' resolution)
    assert emu_log[0]["cell"] == sim_log[0]["cell"]
    assert emu_log[0]["measured"] == pytest.approx(sim_log[0]["measured"], abs=1e-3)


@pytest.mark.slow
def test_hardware_backend_runs_a_description_on_a_serial_port(capsys: pytest.CaptureFixture[str],
                                                               tmp_path: Path) -> None:
    """A real-time trial on the servo emulator's pty (kinematic servos, wall clock) through the hardware path."""
    from hal.description import shipped
    from hal.dynamixel import PtyServer, ServoChain

    description = shipped("arm")
    with PtyServer(ServoChain.from_description(description)) as server:
        config = tmp_path / "arm.toml"
        config.write_text(description.to_toml().replace("/dev/ttyUSB0", server.path))
        code, out, _ = run_cli(capsys, "recover", "--map", str(ARM_MAP), "--robot", "arm", "--backend", "hardware",
                               "--config", str(config), "--max-trials", "1", "--settle", "0", "--json")
    assert code == 0
    doc = json.loads(out)
    (run,) = doc["runs"]
    assert doc["damage"] is None and run["trials"] == 1 and run["stopped"] == "cap: 1 trials"
    # this arm has no end-effector tracker in its description: the trial measured nothing (blacklisted)
    assert run["best"] is None and run["log"][0]["measured"] is None
    assert run["log"][0]["elapsed"] == pytest.approx(3.0, abs=0.5)


def test_recover_on_hardware_without_odometry_fails_naming_the_sensor(capsys: pytest.CaptureFixture[str],
                                                                     tmp_path: Path) -> None:
    from hal import shipped
    from hal.dynamixel import PtyServer, ServoChain

    rng = np.random.default_rng(1)
    archive = GridArchive.centred([5] * 6, [0.0] * 6, [1.0] * 6, 36)
    archive.add(np.clip(TRIPOD_PARAMS + rng.choice([-0.1, 0.1], (5, 36)), 0, 1), rng.uniform(0, 1, (5, 6)),
                rng.uniform(0.1, 0.6, 5))
    short = mapfile.save(tmp_path / "short.npz", archive, {"robot": "hexapod", "task": "hexapod-duty",
                                                           "duration": 0.3})
    description = Path(__file__).resolve().parents[2] / "hal" / "descriptions" / "hexapod.toml"
    with PtyServer(ServoChain.from_description(shipped("hexapod"), return_delay=0)) as server:
        code, _, err = run_cli(capsys, "recover", "--map", str(short), "--backend", "hardware", "--config",
                               str(description), "--port", server.path, "--max-trials", "2", "--settle", "0")
    assert code == 2
    assert err.count("\n") == 1 and "has no odometry" in err and "[odometry]" in err


def test_recover_fails_when_the_odometry_never_saw_the_robot(capsys: pytest.CaptureFixture[str],
                                                              tmp_path: Path) -> None:
    from hal import shipped
    from hal.dynamixel import PtyServer, ServoChain
    from tests.hal.test_signals import blind_hexapod

    archive = GridArchive.centred([5] * 6, [0.0] * 6, [1.0] * 6, 36)
    archive.add(TRIPOD_PARAMS[None], np.full((1, 6), 0.5), np.array([0.5]))
    short = mapfile.save(tmp_path / "short.npz", archive, {"robot": "hexapod", "task": "hexapod-duty",
                                                           "duration": 0.3})
    with PtyServer(ServoChain.from_description(shipped("hexapod"), return_delay=0)) as server:
        code, _, err = run_cli(capsys, "recover", "--map", str(short), "--backend", "hardware", "--config",
                               str(blind_hexapod(tmp_path)), "--port", server.path, "--max-trials", "2",
                               "--settle", "0", "--json")
    assert code == 2
    assert err.count("\n") == 1 and "marker 0 not visible" in err


def test_the_live_table_says_when_a_trial_began_by_setting_the_robot_back_on_its_feet():
    import io

    from learning.ite import TrialRecord
    from tools.common import trial_printer

    out = io.StringIO()
    show = trial_printer(out)
    show(0, TrialRecord(1, 7, 0.5, 0.1, 0.4, 6.0, 1.0))
    show(0, TrialRecord(2, 9, 0.5, 0.1, 0.3, 6.0, 1.0, righted=True))
    header, standing, righted = out.getvalue().splitlines()
    assert "set back on its feet" not in standing and righted.endswith("(set back on its feet first)")
