"""The one exception family of hrca: every error hrca raises on purpose derives from `HrcaError`."""


class HrcaError(Exception):
    """Base of all errors raised by hrca."""


class InvalidInputError(HrcaError, ValueError):
    """An argument or a value read from outside has the wrong shape, type or content."""


class FileFormatError(HrcaError, ValueError):
    """A file that hrca reads is not in the documented format (or not the supported version)."""
