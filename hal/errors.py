"""Errors users can catch, each naming its cause and, where one exists, the fix.

Every error carries a ``hint`` (the fix) so the command-line tools can print one line
``error: <cause> (<hint>)`` without a traceback.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence


class AdaptError(Exception):
    """Base of every error the project raises on purpose."""

    hint: str = ""

    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        if hint is not None:
            self.hint = hint

    def one_line(self) -> str:
        """The message and the fix on one line, for command-line output."""
        text = str(self)
        return f"{text} ({self.hint})" if self.hint else text


# --- hardware -------------------------------------------------------------------------------------


class HardwareError(AdaptError):
    """Something between the computer and the actuators went wrong."""


class CommunicationError(HardwareError):
    """A transaction on a bus failed."""


class TorqueOffNotConfirmed(CommunicationError):
    """Closing a bus could not confirm that these actuators went limp (each was tried): check them by hand."""

    def __init__(self, where: str, failures: Sequence[tuple[int, HardwareError]], unit: str = "servo"):
        self.ids = [i for i, _ in failures]
        first = failures[0][1]
        super().__init__(f"{where}: torque off not confirmed on {unit}(s) {', '.join(map(str, self.ids))}: {first}",
                         first.hint or f"check those {unit}s' power and cabling")


class CommunicationTimeout(CommunicationError):
    """No (complete) reply arrived in time."""

    hint = "check power, cabling, baud rate and servo id; lower the return delay if replies are slow"


class CorruptPacket(CommunicationError):
    """A reply arrived but failed its checksum or framing."""

    hint = "check cabling and termination, lower the baud rate, or shorten the chain"


class ServoError(HardwareError):
    """A servo answered with error bits set.

    ``errors`` holds the decoded names (e.g. ``["overload"]``) so callers can react to
    specific faults without knowing the protocol's bit layout.
    """

    def __init__(self, servo_id: int, errors: Iterable[str], message: str | None = None, hint: str | None = None):
        self.servo_id = servo_id
        self.errors = list(errors)
        text = message or f"servo {servo_id} reported: {', '.join(self.errors) or 'unknown error'}"
        super().__init__(text, hint)


class MissingServo(HardwareError):
    """An expected servo id does not answer."""

    hint = ("check that it is powered and daisy-chained, and that its id and baud rate match the description; "
            "a scan over all baud rates finds it")

    def __init__(self, servo_id: int, port: str | None = None, hint: str | None = None):
        self.servo_id = servo_id
        self.port = port
        where = f" on {port}" if port else ""
        super().__init__(f"servo id {servo_id} does not answer{where}", hint or MissingServo.hint)


class PortError(HardwareError):
    """The serial or CAN port cannot be opened."""


class PortNotFound(PortError):
    def __init__(self, port: str):
        self.port = port
        super().__init__(
            f"port {port} does not exist",
            "check the cable and the device name (`ls /dev/ttyUSB* /dev/ttyACM*`)",
        )


class PortPermissionDenied(PortError):
    def __init__(self, port: str):
        self.port = port
        super().__init__(
            f"no permission to open {port}",
            "add yourself to the dialout group (`sudo usermod -aG dialout $USER`, then log in again)",
        )


# --- configuration ---------------------------------------------------------------------------------


MISSING = object()  # "found" value of a key that is absent


class ConfigurationError(AdaptError):
    """A description or data file is wrong; names the file, the key, what was found and what was expected."""

    def __init__(self, source: str, key: str, found: object, expected: str, hint: str | None = None):
        self.source = source
        self.key = key
        self.found = found
        self.expected = expected
        shown = "nothing" if found is MISSING else repr(found)
        super().__init__(f"{source}: {key}: expected {expected}, found {shown}", hint)


# --- safety ---------------------------------------------------------------------------------------


class SafetyError(AdaptError):
    """A command was refused to protect the robot."""


class JointLimitError(SafetyError):
    def __init__(self, joint: str, value: float, lower: float, upper: float):
        self.joint = joint
        self.value = value
        super().__init__(
            f"joint {joint}: target {value:.4f} rad outside its limits [{lower:.4f}, {upper:.4f}]",
            "fix the command, or set safety.on_limit = \"clip\" in the robot description",
        )


class RobotStopped(SafetyError):
    def __init__(self) -> None:
        super().__init__("the robot is stopped", "call robot.enable() to resume")
