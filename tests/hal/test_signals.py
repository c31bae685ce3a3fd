"""SIGTERM and SIGHUP leave every servo limp and the process exits non-zero, as Ctrl-C does."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from hal import shipped
from hal.dynamixel import PtyServer, ServoChain
from hal.signals import Terminated, terminate_as_interrupt

REPO = Path(__file__).resolve().parents[2]
HEXAPOD_MAP = REPO / "sim" / "maps" / "hexapod-duty.npz"
DESCRIPTION = REPO / "hal" / "descriptions" / "hexapod.toml"


def blind_hexapod(folder: Path) -> Path:
    """The shipped hexapod with marker odometry on a "camera" that plays a blank video: trials run (torque
    on, commands sent) and see no marker, as a real robot whose camera looks away."""
    import cv2
    import numpy as np

    video = folder / "blank.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    for _ in range(3000):
        writer.write(np.zeros((48, 64, 3), np.uint8))
    writer.release()
    path = folder / "hexapod.toml"
    path.write_text(DESCRIPTION.read_text() + f"""
[camera]
type = "opencv"
device = "{video}"
width = 64
height = 48

[odometry]
type = "marker"
""")
    return path


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": "egl"}


def _default_signals() -> None:
    """The child starts with SIGHUP at its default, whatever this run inherited (nohup ignores it, and an
    ignored signal is left ignored on purpose)."""
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def _wait_for_torque(chain: ServoChain, proc: subprocess.Popen[str], timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the command ended before enabling torque: {proc.communicate()[1]}")
        if any(s.torque for s in chain.servos):
            return
        time.sleep(0.05)
    pytest.fail("torque was never enabled")


def _terminate(chain: ServoChain, proc: subprocess.Popen[str], signum: int) -> tuple[int, str]:
    _wait_for_torque(chain, proc)
    time.sleep(0.3)  # inside the trial loop, not at its first command
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the command did not exit after the signal")
    return proc.returncode, err


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_cli_recover_on_the_serial_robot_turns_torque_off_on_termination(signum: int, tmp_path: Path) -> None:
    chain = ServoChain.from_description(shipped("hexapod"), return_delay=0)
    with PtyServer(chain) as server:
        proc = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", "recover", "--map", str(HEXAPOD_MAP), "--robot", "hexapod",
             "--backend", "hardware", "--config", str(blind_hexapod(tmp_path)), "--port", server.path,
             "--max-trials", "5"],
            cwd=REPO, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            preexec_fn=_default_signals)
        code, err = _terminate(chain, proc, signum)
        assert code == 128 + signum, err
        assert signal.Signals(signum).name in err
        assert [s.id for s in chain.servos if s.torque] == []


def test_python_api_with_robot_turns_torque_off_on_sigterm() -> None:
    chain = ServoChain.from_description(shipped("hexapod"), return_delay=0)
    script = textwrap.dedent("""
        import time
        from hal import shipped
        from hal.dynamixel import open_robot
        with open_robot(shipped("hexapod"), port={port!r}) as robot:
            robot.enable()
            while True:
                robot.write_positions(robot.read_positions())
                time.sleep(0.01)
    """)
    with PtyServer(chain) as server:
        proc = subprocess.Popen([sys.executable, "-c", script.format(port=server.path)], cwd=REPO, env=_env(),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        code, err = _terminate(chain, proc, signal.SIGTERM)
        assert code != 0 and "Terminated" in err
        assert [s.id for s in chain.servos if s.torque] == []


def test_guard_raises_once_ignores_a_second_signal_during_cleanup_and_restores_the_default() -> None:
    cleaned = []
    with pytest.raises(Terminated) as caught, terminate_as_interrupt() as guard:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        finally:
            os.kill(os.getpid(), signal.SIGTERM)  # a second signal must not cut the cleanup short
            cleaned.append(True)
    assert caught.value.exit_code == 128 + signal.SIGTERM and guard.received == signal.SIGTERM
    assert cleaned == [True]
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_guard_leaves_an_ignored_sighup_alone() -> None:
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with terminate_as_interrupt():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) != signal.SIG_DFL
    finally:
        signal.signal(signal.SIGHUP, previous)
