"""ArUco-style fiducial textures, so that camera-based odometry can track the simulated robots."""

from __future__ import annotations

import mujoco
import numpy as np

from hal import markers

HEXAPOD_MARKER_ID = 0
ARM_MARKER_ID = 1
_MARKER_PIXELS = 120
_QUIET_ZONE_CELLS = 0.75  # white margin around the black border, as on a printed marker


def marker_image(marker_id: int) -> np.ndarray:
    """RGB image (H x W x 3, uint8) of the HAL's ArUco marker ``marker_id`` with a white margin."""
    gray = markers.marker_image(marker_id, _MARKER_PIXELS, _QUIET_ZONE_CELLS)
    return np.repeat(gray[:, :, None], 3, axis=2)


def add_marker_material(spec: mujoco.MjSpec, name: str, marker_id: int) -> str:
    """Add a texture and a material showing the marker; returns the material's name."""
    # Stored as generated: seen from above (camera x along the face's x), it reads as a true marker.
    image = np.ascontiguousarray(marker_image(marker_id))
    spec.add_texture(
        name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=image.shape[1],
        height=image.shape[0], nchannel=3, data=image.reshape(-1),
    )
    material = spec.add_material(name=f"{name}_mat")
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{name}_tex"
    return f"{name}_mat"
