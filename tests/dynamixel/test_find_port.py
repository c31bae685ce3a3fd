"""`adapt servo find-port`: ports with their USB descriptions, pseudo-terminals by --include, the unplug diff."""

import json
from types import SimpleNamespace

from hal import shipped
from hal.dynamixel import PtyServer, ServoChain
from hal.dynamixel import ports as serial_ports
from hal.dynamixel.ports import PortInfo, adapter_name, removed, wait_for_removal
from tools.cli import main

FTDI = PortInfo("/dev/ttyUSB0", "FT232R USB UART", "USB VID:PID=0403:6001 SER=A12345", 0x0403, 0x6001, "A12345")
BY_ID = PortInfo("/dev/serial/by-id/usb-FTDI_FT232R_A12345-if00-port0", "FT232R USB UART",
                 FTDI.hwid, 0x0403, 0x6001, "A12345", target="/dev/ttyUSB0")
ACM = PortInfo("/dev/ttyACM0", "OpenRB-150", "USB VID:PID=2f5d:2202", 0x2F5D, 0x2202, "B1")


class FakeLister:
    """The ports, as they are after each call: the adapter goes away after ``unplug_after`` listings."""

    def __init__(self, unplug_after: int | None):
        self.calls = 0
        self.unplug_after = unplug_after

    def __call__(self) -> list[PortInfo]:
        self.calls += 1
        if self.unplug_after is not None and self.calls > self.unplug_after:
            return [ACM]
        return [ACM, BY_ID, FTDI]


class FakeTime:
    def __init__(self):
        self.t = 0.0

    def clock(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def test_the_port_that_goes_is_named_by_its_stable_link():
    lister, time = FakeLister(unplug_after=3), FakeTime()
    before = lister()
    gone = wait_for_removal(before, lister, timeout=30, poll=0.5, clock=time.clock, sleep=time.sleep)
    assert gone == [BY_ID, FTDI] and time.t == 1.0
    assert adapter_name(gone) is BY_ID and FTDI.vid_pid == "0403:6001"
    assert removed([ACM, FTDI], [ACM]) == [FTDI] and adapter_name([FTDI]) is FTDI


def test_waiting_is_bounded_when_nothing_goes():
    lister, time = FakeLister(unplug_after=None), FakeTime()
    assert wait_for_removal(lister(), lister, timeout=2.0, poll=0.5, clock=time.clock, sleep=time.sleep) == []
    assert time.t == 2.0 and lister.calls == 6


def test_a_pty_backed_port_is_listed_by_include(tmp_path, capsys):
    link = tmp_path / "hexapod"
    with PtyServer(ServoChain.from_description(shipped("hexapod")), link=link) as server:
        found = {p.device: p for p in serial_ports.list_ports([str(link), str(tmp_path / "*")])}
        assert str(link) in found and found[str(link)].target == server.path
        assert found[str(link)].description.startswith("pseudo-terminal")
        assert main(["servo", "find-port", "--include", str(link), "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert any(p["device"] == str(link) and p["target"] == server.path for p in doc["ports"])
        assert main(["servo", "find-port", "--include", server.path]) == 0
        assert server.path in capsys.readouterr().out
    assert main(["servo", "find-port", "--include", str(link), "--json"]) == 0  # gone with its emulator
    doc = json.loads(capsys.readouterr().out)
    assert all(p["device"] != str(link) for p in doc["ports"]) and doc["warnings"] == [f"{link} is not a serial device"]


def _fake_comports(monkeypatch, unplug_after):
    lister = FakeLister(unplug_after)

    def comports(include_links=False):
        return [SimpleNamespace(device=p.device, description=p.description, hwid=p.hwid, vid=p.vid, pid=p.pid,
                                serial_number=p.serial_number) for p in lister()]

    monkeypatch.setattr(serial_ports._pyserial, "comports", comports)
    monkeypatch.setattr(serial_ports, "_target", lambda path: "/dev/ttyUSB0" if "by-id" in path else None)
    return lister


def test_find_port_wait_names_the_unplugged_adapter(monkeypatch, capsys):
    _fake_comports(monkeypatch, unplug_after=2)
    assert main(["servo", "find-port", "--wait", "--yes", "--timeout", "5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["port"] == BY_ID.device and {p["device"] for p in doc["gone"]} == {BY_ID.device, FTDI.device}
    _fake_comports(monkeypatch, unplug_after=1)
    monkeypatch.setattr("builtins.input", lambda prompt="": "")
    assert main(["servo", "find-port", "--wait"]) == 0
    out = capsys.readouterr().out
    assert f"the adapter is {BY_ID.device} (FT232R USB UART, 0403:6001, serial A12345)" in out
    assert "also /dev/ttyUSB0" in out


def test_find_port_wait_without_an_unplug_or_an_answer(monkeypatch, capsys):
    _fake_comports(monkeypatch, unplug_after=None)
    assert main(["servo", "find-port", "--wait", "--yes", "--timeout", "0.3"]) == 1
    assert "no port disappeared within 0.3 s" in capsys.readouterr().out

    def no_terminal(prompt=""):
        raise EOFError

    monkeypatch.setattr("builtins.input", no_terminal)
    assert main(["servo", "find-port", "--wait"]) == 2
    assert "pass --yes" in capsys.readouterr().err

    def ctrl_c(prompt=""):
        raise KeyboardInterrupt

    monkeypatch.setattr("builtins.input", ctrl_c)
    assert main(["servo", "find-port", "--wait"]) == 130
    assert capsys.readouterr().err.strip() == "interrupted"
