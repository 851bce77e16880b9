"""The one exception family of hrca: every error hrca raises on purpose derives from `HrcaError`."""


class HrcaError(Exception):
    """Base of all errors raised by hrca."""


class InvalidInputError(HrcaError, ValueError):
    """An argument or a value read from outside has the wrong shape, type or content."""


class FileFormatError(HrcaError, ValueError):
    """A file that hrca reads is not in the documented format (or not the supported version)."""


class DeviceError(HrcaError):
    """A robot, sensor, camera or pedal failed, timed out or reported a fault."""


class UnreachablePoseError(HrcaError):
    """A commanded tool pose cannot be reached; the robot holds instead of moving.

    It is outside the workspace, beyond a joint limit or too far from where the robot is for
    one control cycle.
    """


class FileWriteError(HrcaError, OSError):
    """A file could not be written (no space, no permission, ...).

    The message names the file asked for, never a temporary one beside it.
    """


class UntrustedHoleError(HrcaError):
    """The hole asked for cannot be located with confidence: it is not seen and cannot be
    predicted from the bar, or the holes seen disagree with the bar's geometry."""
