"""`adapt servo`, `adapt robot` and `adapt emulate` end to end on a pseudo-terminal."""

import json
import os
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import pytest

from hal import shipped
from hal.dynamixel import PtyServer, ServoChain
from hal.signals import Terminated
from tools.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def hexapod_port():
    chain = ServoChain.from_description(shipped("hexapod"), return_delay=0)
    with PtyServer(chain) as server:
        yield server


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    return code, json.loads(out), err


def test_scan_finds_the_hexapod(capsys, hexapod_port):
    code, doc, _ = run_json(capsys, "servo", "scan", "--port", hexapod_port.path)
    assert code == 0
    assert [s["id"] for s in doc["servos"]] == list(range(1, 19))
    assert {s["model"] for s in doc["servos"]} == {"MX-28(2.0)"} and doc["servos"][0]["firmware"] == 46


def test_scan_all_bauds_finds_a_servo_at_its_factory_baud(capsys):
    from hal.dynamixel import EmulatedServo, find_model

    chain = ServoChain([EmulatedServo(find_model("XL430-W250"), 1, 0)])  # new servo: id 1, 57600
    with PtyServer(chain) as server:
        code, out, _ = run(capsys, "servo", "scan", "--port", server.path)
        assert code == 1 and "--all-bauds" in out
        code, doc, _ = run_json(capsys, "servo", "scan", "--port", server.path, "--all-bauds")
    assert code == 0 and [(s["id"], s["baud"], s["model"]) for s in doc["servos"]] == [(1, 57600, "XL430-W250")]


def test_scan_retries_corrupt_replies_and_says_how_many(capsys, hexapod_port):
    p, faults = ("--port", hexapod_port.path), hexapod_port.chain.faults
    faults.corrupt(2, ids=[3, 11])
    code, doc, _ = run_json(capsys, "servo", "scan", *p)
    assert code == 0 and [s["id"] for s in doc["servos"]] == list(range(1, 19))
    assert doc["corrupt_replies"] == 2 and doc["retry_rounds"] == 1 and doc["complete"]
    faults.corrupt(2, ids=[3, 11])
    code, out, _ = run(capsys, "servo", "scan", *p)
    assert code == 0 and "18 servo(s)" in out and "2 corrupt or incomplete replies, 1 retry round(s)" in out
    faults.corrupt(1000, ids=[3])  # corruption that outlasts every retry
    code, doc, _ = run_json(capsys, "servo", "scan", *p)
    assert code == 1 and not doc["complete"] and len(doc["servos"]) == 17 and doc["corrupt_replies"] == 4
    code, out, _ = run(capsys, "servo", "scan", *p)
    assert code == 1 and "a servo may be missing: 4 corrupt or incomplete replies" in out
    code, _, err = run(capsys, "servo", "torque", *p, "--id", "all", "off")
    assert code == 2 and "may have missed a servo" in err and err.count("\n") == 1
    faults.clear()


def test_protocol1_scan_and_read(capsys):
    chain = ServoChain.from_description(shipped("hexapod"), protocol=1.0, return_delay=0)
    with PtyServer(chain) as server:
        code, doc, _ = run_json(capsys, "servo", "scan", "--port", server.path, "--protocol", "1", "--ids", "1-3")
        assert code == 0 and [(s["id"], s["model"]) for s in doc["servos"]] == [(i, "MX-28(1.0)") for i in (1, 2, 3)]
        code, doc, _ = run_json(capsys, "servo", "read", "--port", server.path, "--protocol", "1", "--id", "2",
                                "present_speed", "present_load", "present_temperature")
        assert code == 0 and [v["raw"] for v in doc["servos"][0]["values"]] == [0, 0, 25]
        code, _, err = run(capsys, "servo", "reboot", "--port", server.path, "--protocol", "1", "--id", "2")
        assert code == 2 and "no REBOOT" in err


@pytest.mark.parametrize("interruption", [KeyboardInterrupt, lambda: Terminated(15)])
def test_an_interrupted_move_leaves_its_servos_limp(capsys, hexapod_port, monkeypatch, interruption):
    def interrupt(seconds):
        raise interruption()

    # Ctrl-C (or SIGTERM) while the servos are still on their way: torque off, not left pushing
    monkeypatch.setattr("tools.cmd_servo.time", types.SimpleNamespace(monotonic=time.monotonic, sleep=interrupt))
    code, _, err = run(capsys, "servo", "move", "--port", hexapod_port.path, "--id", "2,5", "60", "--deg")
    assert code == (130 if interruption is KeyboardInterrupt else 143)
    assert "torque off on servo(s) 2, 5" in err
    assert not hexapod_port.chain.servo(2).torque and not hexapod_port.chain.servo(5).torque


def test_a_servo_lost_mid_move_leaves_the_others_limp_and_is_named(capsys, hexapod_port, monkeypatch):
    def unplug(seconds):
        if 5 in [servo.id for servo in hexapod_port.chain.servos]:
            hexapod_port.chain.remove(5)

    monkeypatch.setattr("tools.cmd_servo.time", types.SimpleNamespace(monotonic=time.monotonic, sleep=unplug))
    code, _, err = run(capsys, "servo", "move", "--port", hexapod_port.path, "--id", "2,5", "60", "--deg")
    assert code != 0 and "torque off on servo(s) 2\n" in err and "servo(s) 5 did not answer" in err
    assert not hexapod_port.chain.servo(2).torque


def test_ping_read_write_move_torque_reboot(capsys, hexapod_port):
    p = ("--port", hexapod_port.path)
    code, doc, _ = run_json(capsys, "servo", "ping", *p, "--id", "2")
    assert code == 0 and doc["servos"][0]["model_number"] == 30
    code, doc, _ = run_json(capsys, "servo", "read", *p, "--id", "2", "present_position", "132", "baud_rate")
    assert code == 0
    values = doc["servos"][0]["values"]
    assert doc["ids"] == [2] and doc["servos"][0]["id"] == 2
    assert [(v["register"], v["raw"]) for v in values] == [
        ("present_position", 2048), ("present_position", 2048), ("baud_rate", 3)]
    assert values[0]["si"] == 0.0 and values[2]["si"] == 1_000_000
    code, doc, _ = run_json(capsys, "servo", "move", *p, "--id", "2", "20", "--deg")
    assert code == 0 and doc["reached"] and doc["servos"][0]["id"] == 2 and abs(doc["servos"][0]["position"] - 0.349) < 0.02
    code, doc, _ = run_json(capsys, "servo", "write", *p, "--id", "2", "goal_position", "0", "--si")
    assert code == 0 and doc["servos"] == [{"id": 2, "register": "goal_position", "raw": 2048, "si": 0.0, "unit": "rad"}]
    code, out, _ = run(capsys, "servo", "torque", *p, "--id", "1-3", "off")
    assert code == 0 and not any(s.torque for s in hexapod_port.chain.servos[:3])
    hexapod_port.chain.latch(5, "overload")
    code, doc, _ = run_json(capsys, "servo", "read", *p, "--id", "5", "hardware_error_status")
    assert doc["servos"][0]["values"][0]["raw"] == 32
    code, out, _ = run(capsys, "servo", "reboot", *p, "--id", "5")
    assert code == 0 and hexapod_port.chain.servo(5).hardware_errors == 0


def test_list_prints_the_control_table(capsys, hexapod_port):
    code, doc, _ = run_json(capsys, "servo", "read", "--port", hexapod_port.path, "--id", "1", "--list")
    assert code == 0 and doc["model"] == "MX-28(2.0)"
    assert {"name": "goal_position", "address": 116} .items() <= next(
        r for r in doc["registers"] if r["name"] == "goal_position").items()


def test_set_id_and_set_baud(capsys, hexapod_port):
    p = ("--port", hexapod_port.path)
    code, out, err = run(capsys, "servo", "set-id", *p, "--id", "18", "2")
    assert code == 2 and "already taken" in err
    code, doc, _ = run_json(capsys, "servo", "set-id", *p, "--id", "18", "40")
    assert code == 0 and hexapod_port.chain.servos[17].id == 40
    code, doc, _ = run_json(capsys, "servo", "set-baud", *p, "--id", "40", "57600")
    assert code == 0 and doc["servos"] == [{"id": 40, "baud": 57600, "code": 1}]
    code, doc, _ = run_json(capsys, "servo", "ping", *p, "--baud", "57600", "--id", "40")
    assert code == 0


def test_monitor_json_samples(capsys, hexapod_port):
    code, doc, _ = run_json(capsys, "servo", "monitor", "--port", hexapod_port.path, "--ids", "1-4",
                            "--rate", "50", "--count", "3")
    assert code == 0 and len(doc["samples"]) == 3
    assert [s["id"] for s in doc["samples"][0]["servos"]] == [1, 2, 3, 4]
    assert doc["samples"][0]["servos"][0]["temperature"] == 25.0


@pytest.mark.parametrize(("argv", "needle"), [
    (("servo", "ping", "--port", "/dev/ttyNOPE", "--id", "1"), "port /dev/ttyNOPE does not exist"),
    (("servo", "ping", "--port", "{port}", "--id", "77"), "servo id 77 does not answer"),
    (("servo", "read", "--port", "{port}", "--id", "1", "present_pos"), "no register named 'present_pos'"),
    (("servo", "write", "--port", "{port}", "--id", "1", "operating_mode", "99"), "out of range"),
    (("servo", "write", "--port", "{port}", "--id", "1", "present_position", "5"), "read-only"),
    (("servo", "write", "--port", "{port}", "--id", "1", "goal_position", "abc"), "is not an integer"),
    (("servo", "ping", "--port", "{port}", "--baud", "57600", "--id", "1"), "does not answer"),
])
def test_bad_input_gives_one_line_errors(capsys, hexapod_port, argv, needle):
    argv = [a.replace("{port}", hexapod_port.path) for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 2 and needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_a_port_that_goes_away_mid_command_is_one_line_and_exit_2(capsys, hexapod_port):
    def kill_after_some_samples():  # the emulator dies while the command runs
        while hexapod_port.chain.received < 30:
            time.sleep(0.005)
        hexapod_port.stop()

    killer = threading.Thread(target=kill_after_some_samples, daemon=True)
    killer.start()
    code, out, err = run(capsys, "servo", "monitor", "--port", hexapod_port.path, "--ids", "1-3", "--rate", "50",
                         "--count", "1000")
    killer.join()
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"error: {hexapod_port.path}: the port went away") and "emulator still runs" in err


def test_eeprom_write_with_torque_on_names_the_fix(capsys, hexapod_port):
    p = ("--port", hexapod_port.path)
    run(capsys, "servo", "torque", *p, "--id", "3", "on")
    code, out, err = run(capsys, "servo", "write", *p, "--id", "3", "return_delay_time", "0")
    assert code == 2 and "access" in err and "torque off" in err
    assert hexapod_port.chain.servo(3).get("return_delay_time") == 0  # the fixture's value, untouched


def test_a_write_to_several_servos_checks_all_values_first(capsys, hexapod_port):
    code, _, err = run(capsys, "servo", "write", "--port", hexapod_port.path, "--id", "1,2", "goal_position",
                       "9999999999")
    assert code == 2 and all(s.get("goal_position") == 2048 for s in hexapod_port.chain.servos)


def test_robot_check_reports_problems_with_fixes(capsys):
    chain = ServoChain.from_description(shipped("hexapod"))  # factory return delay 500 us
    chain.remove(9)
    chain.servo(4).set("operating_mode", 1)
    with PtyServer(chain) as server:
        code, doc, _ = run_json(capsys, "robot", "check", "hexapod", "--port", server.path)
        assert code == 1 and not doc["ok"]
        problems = {(tuple(p["ids"]), p["severity"]): p for p in doc["problems"]}
        assert "does not answer" in problems[((9,), "error")]["problem"]
        assert "--id 4 operating_mode 3" in problems[((4,), "error")]["fix"]
        delay = problems[(tuple(i for i in range(1, 19) if i != 9), "warning")]  # one fix for all that answer
        assert "--id 1-8,10-18 return_delay_time 0" in delay["fix"] and delay["problem"].startswith("return delay")
        code, out, _ = run(capsys, "robot", "check", "hexapod", "--port", server.path)
        assert out.count("return delay is 500 us") == 1 and "warning: ids 1-8,10-18: return delay" in out
        chain.restore(9)
        chain.servo(4).set("operating_mode", 3)
        for s in chain.servos:
            s.set("return_delay_time", 0)
        code, out, _ = run(capsys, "robot", "check", "hexapod", "--port", server.path)
    assert code == 0 and "18/18 servos present, 0 error(s), 0 warning(s)" in out


def test_robot_check_names_the_protocol_the_servos_answer_on(capsys):
    chain = ServoChain.from_description(shipped("hexapod"), protocol=1.0, return_delay=0)
    chain.remove(4)
    with PtyServer(chain) as server:
        code, doc, _ = run_json(capsys, "robot", "check", "hexapod", "--port", server.path)
        assert code == 1 and doc["protocol"] == 2.0
        fixes = {i: p["fix"] for p in doc["problems"] for i in p["ids"]}
        assert "answers on protocol 1.0" in fixes[1] and "--protocol 1" in fixes[1] and "--all-bauds" not in fixes[1]
        assert "--protocol" not in fixes[4] and "--all-bauds" in fixes[4]  # id 4 answers on neither
        code, doc, _ = run_json(capsys, "robot", "check", "hexapod", "--port", server.path, "--protocol", "1")
        assert code == 1 and doc["protocol"] == 1.0 and [p["ids"] for p in doc["problems"]] == [[4]]
        for i in range(1, 19):
            chain.remove(i)
        code, doc, _ = run_json(capsys, "robot", "check", "hexapod", "--port", server.path)
    assert code == 1 and all("protocol 1.0 or 2.0" in p["fix"] and "--all-bauds --protocol 1" in p["fix"]
                             for p in doc["problems"])


def test_robot_check_flags_limits_beyond_the_servo(capsys, tmp_path):
    text = (REPO / "hal/descriptions/arm.toml").read_text().replace(
        "limits = [-1.5707963267948966, 1.5707963267948966]", "limits = [-1.0, 1.0]", 1)
    chain = ServoChain.from_description(shipped("arm"), return_delay=0)
    chain.servo(1).set("max_position_limit", 2048 + 300)
    with PtyServer(chain) as server:
        path = tmp_path / "arm.toml"
        path.write_text(text.replace('port = "/dev/ttyUSB0"', f'port = "{server.path}"'))
        code, doc, _ = run_json(capsys, "robot", "check", path)
    assert code == 1
    (p,) = doc["problems"]
    assert p["ids"] == [1] and "max_position_limit" in p["fix"]


def test_robot_show(capsys):
    code, out, _ = run(capsys, "robot", "show", "hexapod")
    assert code == 0 and 'model = "MX-28"' in out
    code, doc, _ = run_json(capsys, "robot", "show", "arm")
    assert code == 0 and len(doc["description"]["joints"]) == 8
    code, out, err = run(capsys, "robot", "show", "nothing")
    assert code == 2 and err.startswith("error:")


def test_emulate_arm_refuses_protocol1(capsys):
    code, out, err = run(capsys, "emulate", "--robot", "arm", "--protocol", "1")
    assert code == 2 and "protocol 2.0 only" in err and "--protocol 2" in err


@pytest.mark.slow
def test_emulate_serves_a_port_for_another_process(tmp_path):
    link = tmp_path / "hexapod"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "emulate", "--robot", "hexapod", "--link", str(link),
                             "--json", "--duration", "30"], stdout=subprocess.PIPE, cwd=REPO, env=env, text=True)
    try:
        doc = json.loads(proc.stdout.readline())
        assert doc["ids"] == list(range(1, 19)) and link.is_symlink() and os.readlink(link) == doc["port"]
        scan = subprocess.run([sys.executable, "-m", "tools.cli", "servo", "scan", "--port", str(link), "--json"],
                              capture_output=True, cwd=REPO, env=env, text=True, timeout=30)
        assert scan.returncode == 0 and len(json.loads(scan.stdout)["servos"]) == 18
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0
    assert proc.stdout.read() == ""  # one JSON document only
    time.sleep(0.05)
    assert not link.exists()


def test_corrupt_replies_are_one_line_errors(capsys):
    chain = ServoChain.from_description(shipped("arm"), return_delay=0)
    chain.faults.corrupt_rate = 1.0
    with PtyServer(chain) as server:
        code, out, err = run(capsys, "servo", "ping", "--port", server.path, "--id", "1")
    assert code == 2 and "corrupt" in err and err.count("\n") == 1


def test_emulate_in_process_for_a_moment(capsys, tmp_path):
    link = tmp_path / "arm"
    code, out, err = run(capsys, "emulate", "--robot", "arm", "--link", link, "--duration", "0.2")
    assert code == 0 and "emulating arm: 8 x XM430-W350" in out and "stopped after 0 instruction packets" in out
    assert not link.exists()


def test_monitor_text_frames(capsys, hexapod_port):
    code, out, _ = run(capsys, "servo", "monitor", "--port", hexapod_port.path, "--ids", "1,2", "--count", "2",
                       "--rate", "20")
    assert code == 0 and out.count("position rad") == 2 and "2 sample(s)" in out


@pytest.mark.parametrize("register", ["id", "7"])  # by name and by address (protocol 2.0)
def test_writing_a_taken_id_is_refused_like_set_id(capsys, hexapod_port, register):
    p = ("--port", hexapod_port.path)
    code, out, err = run(capsys, "servo", "write", *p, "--id", "3", register, "4")
    assert code == 2 and err.count("\n") == 1
    assert "cannot give servo 3 id 4: id 4 is already taken" in err
    assert [s.id for s in hexapod_port.chain.servos] == list(range(1, 19))
    code, doc, _ = run_json(capsys, "servo", "write", *p, "--id", "3", register, "40")
    assert code == 0 and hexapod_port.chain.servos[2].id == 40 and not hexapod_port.chain.servos[2].torque
