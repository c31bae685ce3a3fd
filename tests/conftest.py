"""Shared test settings: headless rendering, and the `slow` marker (deselected by default)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
