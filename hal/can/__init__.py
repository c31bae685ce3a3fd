"""CAN servo backends (MIT-protocol actuators over python-can)."""

from hal.can.bus import CanServoBus, open_can
from hal.can.emulator import MitEmulator
from hal.can.models import MODELS

__all__ = ["MODELS", "CanServoBus", "MitEmulator", "open_can"]
