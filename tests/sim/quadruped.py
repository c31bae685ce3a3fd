"""Robots the project does not ship, written to a folder for the tests: a small URDF quadruped (no floor, a
fixed base, no actuators: everything the import adds) and descriptions of it and of gymnasium's ant."""

from __future__ import annotations

from pathlib import Path

LEG_MOUNTS = ((0.1, 0.08), (0.1, -0.08), (-0.1, 0.08), (-0.1, -0.08))
INERTIA = '<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/>'


def _leg(i: int, x: float, y: float) -> str:
    return f"""
  <link name="hip{i}">
    <inertial><mass value="0.05"/>{INERTIA}</inertial>
    <collision><origin xyz="0 0 -0.04"/><geometry><cylinder radius="0.01" length="0.08"/></geometry></collision>
  </link>
  <joint name="hip{i}_joint" type="revolute">
    <parent link="base"/><child link="hip{i}"/><origin xyz="{x} {y} 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0.6" effort="5" velocity="5"/>
  </joint>
  <link name="shin{i}">
    <inertial><origin xyz="0 0 -0.04"/><mass value="0.05"/>{INERTIA}</inertial>
    <collision><origin xyz="0 0 -0.04"/><geometry><cylinder radius="0.01" length="0.08"/></geometry></collision>
    <collision><origin xyz="0 0 -0.08"/><geometry><sphere radius="0.015"/></geometry></collision>
  </link>
  <joint name="knee{i}_joint" type="revolute">
    <parent link="hip{i}"/><child link="shin{i}"/><origin xyz="0 0 -0.08"/><axis xyz="0 1 0"/>
    <limit lower="-0.8" upper="0.8" effort="5" velocity="5"/>
  </joint>"""


URDF = f"""<?xml version="1.0"?>
<robot name="quad">
  <link name="base">
    <inertial><mass value="1.0"/><inertia ixx="0.002" iyy="0.004" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.26 0.2 0.04"/></geometry></collision>
  </link>{"".join(_leg(i, x, y) for i, (x, y) in enumerate(LEG_MOUNTS))}
</robot>
"""


def description(model: str | None = "quad.urdf", servo: bool = True, joints: list[str] | None = None,
                foot: str = "shin{i}", kind: str = "quad") -> str:
    """The quadruped's description: hips +-0.3 rad and knees +-0.4 rad, feet its shins."""
    names = joints or [f"{j}{i}_joint" for i in range(4) for j in ("hip", "knee")]
    head = f'[robot]\nname = "quad"\nkind = "{kind}"\n\n[bus]\ntype = "mujoco"\n'
    if model is not None:
        head += f'\n[model]\nfile = "{model}"\n'
    if servo:
        head += "\n[servo]\nkp = 8.0\ntorque = 3.0\nspeed = 8.0\narmature = 0.002\n"
    tables = [f'[[joints]]\nname = "{name}"\nid = {k + 1}\nmodel = "position"\nlimits = '
              f'{[-0.3, 0.3] if "hip" in name else [-0.4, 0.4]}\n' for k, name in enumerate(names)]
    tables += [f'[[legs]]\nname = "leg{i}"\njoints = ["{names[2 * i]}", "{names[2 * i + 1]}"]\n'
               f'foot = "{foot.format(i=i)}"\n' for i in range(4)]
    return head + "\n" + "\n".join(tables)


def write(folder: Path, **kwargs: object) -> Path:
    """The URDF and its description in ``folder``; returns the description's path."""
    (folder / "quad.urdf").write_text(URDF)
    path = folder / "quad.toml"
    path.write_text(description(**kwargs))  # type: ignore[arg-type]
    return path
