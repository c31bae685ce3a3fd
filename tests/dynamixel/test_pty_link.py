"""The emulator's ``link``: it replaces nothing but a stale link of an earlier emulator, and removes only its own."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hal import shipped
from hal.dynamixel import PtyServer, ServoChain
from hal.errors import AdaptError
from tools.cli import main


def _chain() -> ServoChain:
    return ServoChain.from_description(shipped("arm"), return_delay=0)


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else 0


def _refused(link: Path, match: str) -> AdaptError:
    before = _open_fds()
    with pytest.raises(AdaptError, match=match) as info:
        PtyServer(_chain(), link=link)
    assert str(link) in str(info.value) and info.value.hint and "\n" not in info.value.one_line()
    assert _open_fds() == before  # the refused server's pty is closed
    return info.value


def test_a_regular_file_is_refused_and_kept(tmp_path):
    link = tmp_path / "v.md"
    link.write_text("notes")
    _refused(link, "exists and is not a link")
    assert link.read_text() == "notes" and not link.is_symlink()


def test_a_directory_is_refused_and_kept(tmp_path):
    link = tmp_path / "d"
    (link / "inside").mkdir(parents=True)
    _refused(link, "is a directory")
    assert (link / "inside").is_dir()


def test_a_link_elsewhere_is_refused_even_when_dangling(tmp_path):
    for target in (tmp_path / "data.txt", tmp_path / "gone.txt"):
        link = tmp_path / f"to-{target.name}"
        if target.name == "data.txt":
            target.write_text("x")
        link.symlink_to(target)
        _refused(link, "not a pseudo-terminal")
        assert os.readlink(link) == str(target)


def test_a_live_link_is_refused_and_stays_with_its_server(tmp_path):
    link = tmp_path / "arm"
    with PtyServer(_chain(), link=link) as first:
        error = _refused(link, "still served")
        assert "stop the emulator" in error.hint
        assert os.readlink(link) == first.path
    assert not link.is_symlink()


def test_a_stale_link_of_a_dead_emulator_is_replaced(tmp_path):
    link = tmp_path / "arm"
    dead = PtyServer(_chain(), link=link)
    dead._close_pty()  # as if killed: the pty is gone, the link stays behind
    assert link.is_symlink() and not link.exists()
    with PtyServer(_chain(), link=link) as server:  # often on the very pty number the dead one had
        assert os.readlink(link) == server.path
    assert not link.is_symlink()
    stale = tmp_path / "other"
    stale.symlink_to(Path(server.path).with_name(Path(server.path).name.rstrip("0123456789") + "987654"))
    with PtyServer(_chain(), link=stale) as server:
        assert os.readlink(stale) == server.path


def test_stop_removes_only_the_link_it_made(tmp_path):
    link = tmp_path / "arm"
    server = PtyServer(_chain(), link=link)
    link.unlink()
    link.symlink_to(tmp_path / "someone-else")
    server.stop()
    assert os.readlink(link) == str(tmp_path / "someone-else")
    link.unlink()
    first = PtyServer(_chain(), link=link)
    first.stop()
    with PtyServer(_chain(), link=link) as second:
        first.stop()  # a second stop must not take the successor's link, even on the same pty number
        assert os.readlink(link) == second.path


def test_the_command_refuses_an_existing_file_in_one_line(tmp_path, capsys):
    path = tmp_path / "v.md"
    path.write_text("keep me")
    code = main(["emulate", "--robot", "arm", "--link", str(path), "--duration", "0.1"])
    out, err = capsys.readouterr()
    assert code == 2 and err.startswith("error:") and str(path) in err and err.count("\n") == 1
    assert path.read_text() == "keep me"


def test_the_emulated_robot_refuses_a_taken_link(tmp_path):
    from sim.emulated import make_emulated_robot

    path = tmp_path / "arm"
    path.write_text("keep me")
    with pytest.raises(AdaptError, match="exists and is not a link"):
        make_emulated_robot("arm", link=str(path))
    assert path.read_text() == "keep me"
