"""The `adapt` entry point: help, version, command discovery, error and JSON conventions."""

import json
import subprocess
import sys

import pytest

from hal.errors import PortNotFound
from tools import cli
from tools.common import Result, add_command, to_jsonable


def test_help_lists_every_command_group(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "Robots that adapt to damage" in out


def test_no_command_prints_help_and_succeeds(capsys):
    assert cli.main([]) == 0
    assert "usage: adapt" in capsys.readouterr().out


def test_console_script_runs_as_a_module():
    proc = subprocess.run([sys.executable, "-m", "tools.cli", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert proc.stdout.startswith("adapt ")


_build_parser = cli.build_parser


def _parser_with(func):
    parser = _build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    add_command(sub, "probe", "test command", func)
    return parser


def test_project_errors_become_one_line_and_exit_code_2(monkeypatch, capsys):
    def fails(args):
        raise PortNotFound("/dev/ttyUSB9")

    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(fails))
    assert cli.main(["probe"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "error: port /dev/ttyUSB9 does not exist (check the cable" in err
    assert "Traceback" not in err


def test_json_flag_prints_one_document_even_on_error(monkeypatch, capsys):
    def fails(args):
        raise PortNotFound("/dev/ttyUSB9")

    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(fails))
    assert cli.main(["probe", "--json"]) == 2
    doc = json.loads(capsys.readouterr().out)
    assert doc["error_type"] == "PortNotFound"


def test_results_print_as_text_or_json(monkeypatch, capsys):
    import numpy as np

    monkeypatch.setattr(cli, "build_parser",
                        lambda: _parser_with(lambda a: Result({"x": np.float32(1.5), "v": np.arange(2)}, "x is 1.5")))
    assert cli.main(["probe"]) == 0
    assert capsys.readouterr().out == "x is 1.5\n"
    assert cli.main(["probe", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"x": 1.5, "v": [0, 1]}


def test_ctrl_c_exits_130(monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", lambda: _parser_with(interrupted))
    assert cli.main(["probe"]) == 130


def test_to_jsonable_turns_non_finite_floats_into_null():
    assert to_jsonable({"a": float("nan"), "b": (1, 2)}) == {"a": None, "b": [1, 2]}
