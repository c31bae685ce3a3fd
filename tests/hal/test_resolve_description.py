"""A shipped robot's name is accepted wherever a description file is: one rule, in hal.description."""

import pytest

from hal import PortNotFound, shipped
from hal.connect import open_robot
from hal.description import SHIPPED_DIR, resolve_description
from tools.cli import main


def test_names_and_files_resolve_alike(tmp_path):
    assert resolve_description("hexapod") == shipped("hexapod")
    assert resolve_description(SHIPPED_DIR / "arm.toml").joints == shipped("arm").joints
    (tmp_path / "hexapod").write_text((SHIPPED_DIR / "arm.toml").read_text())
    assert resolve_description(tmp_path / "hexapod").name == "arm"  # an existing file wins over a name


def test_open_robot_takes_a_shipped_name():
    with pytest.raises(PortNotFound, match="/dev/ttyNOPE"):
        open_robot("hexapod", port="/dev/ttyNOPE")


def test_recover_on_hardware_takes_a_shipped_name(capsys):
    code = main(["recover", "--map", "sim/maps/hexapod-duty.npz", "--backend", "hardware", "--config", "hexapod",
                 "--port", "/dev/ttyNOPE", "--max-trials", "1"])
    assert code == 2 and "port /dev/ttyNOPE does not exist" in capsys.readouterr().err
