"""Reading one table of a TOML configuration file (the cell file): every field taken is
checked and named in the error (the file, the table's dotted path and the field, what was
expected and what was given); `finish` rejects fields nobody took, so a typo never falls back
to a default silently."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.geometry import Pose
from hrca.validation import unit_quaternions


class ConfigTable:
    """A TOML table being read.

    Parameters
    ----------
    data : dict
        The table as `tomllib` gives it.
    where : str
        Its dotted path in the file (``""`` for the root).
    file : str
        The file, for messages.

    Every accessor takes a field (and removes it); `default` (where given) is returned when
    the field is absent, else the field is required.
    """

    def __init__(self, data: Any, where: str, file: str) -> None:
        self.where, self.file = where, file
        if not isinstance(data, dict):
            raise self.error("", "a table", data)
        self.data = dict(data)

    def field(self, name: str) -> str:
        """The dotted name of field `name` of this table."""
        return f"{self.where}.{name}".strip(".") if name else self.where

    def error(self, name: str, expected: str, given: Any) -> FileFormatError:
        """The error for field `name`: what was expected and what was given."""
        return FileFormatError(
            f"{self.file}: {self.field(name)}: expected {expected}, got {given!r}"
        )

    def has(self, name: str) -> bool:
        """Whether the field is (still) there."""
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        """The field's value unchecked (or `default`)."""
        if name not in self.data:
            if default is ...:
                raise self.error(name, "a value (the field is required)", "nothing")
            return default
        return self.data.pop(name)

    def text(self, name: str, default: Any = ...) -> Any:
        """A non-empty string."""
        value = self.raw(name, default)
        if value is not default and (not isinstance(value, str) or not value):
            raise self.error(name, "a non-empty string", value)
        return value

    def number(
        self,
        name: str,
        default: Any = ...,
        minimum: float = 0.0,
        open_: bool = True,
        maximum: float = math.inf,
        why: str = "",
    ):
        """A number > `minimum` (≥ where not `open_`) and ≤ `maximum`; `why` explains the
        bound in the message (e.g. its units)."""
        value = self.raw(name, default)
        if value is default:
            return value
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        ok = ok and math.isfinite(value) and (value > minimum if open_ else value >= minimum)
        if not ok or value > maximum:
            expected = f"a finite number {'>' if open_ else '≥'} {minimum:g}"
            if math.isfinite(maximum):
                expected += f" and ≤ {maximum:g}"
            raise self.error(name, expected + (f" {why}" if why else ""), value)
        return float(value)

    def integer(self, name: str, default: Any = ..., low: int = 1, high: int = 65535):
        """An integer in [low, high]."""
        value = self.raw(name, default)
        if value is default:
            return value
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.error(name, f"an integer in {low}…{high}", value)
        return value

    def flag(self, name: str, default: Any = ...):
        """A boolean."""
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, "true or false", value)
        return value

    def choice(self, name: str, options: tuple[str, ...], default: Any = ...):
        """One of `options`."""
        value = self.raw(name, default)
        if value not in options:
            raise self.error(name, "one of " + ", ".join(repr(o) for o in options), value)
        return value

    def vector(self, name: str, shape: tuple[int, ...], default: Any = ...):
        """An array of `shape` finite numbers (float64)."""
        value = self.raw(name, default)
        if value is default:
            return value
        wanted = " × ".join(str(n) for n in shape)
        try:
            array = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise self.error(name, f"an array of {wanted} numbers", value) from None
        flat = np.array(value, dtype=object).ravel()
        if (
            array.shape != shape
            or not np.all(np.isfinite(array))
            or any(isinstance(v, bool) for v in flat)
        ):
            raise self.error(name, f"an array of {wanted} finite numbers", value)
        return array

    def table(self, name: str, required: bool = True) -> ConfigTable | None:
        """The sub-table `name` (None if absent and not `required`)."""
        if not required and name not in self.data:
            return None
        return ConfigTable(self.raw(name), f"{self.where}.{name}".strip("."), self.file)

    def pose(self, name: str) -> Pose:
        """A sub-table ``position_m`` (3,) [m], ``quaternion_wxyz`` (4,) (unit norm) as a Pose."""
        table = self.table(name)
        assert table is not None
        position = table.vector("position_m", (3,))
        quaternion = table.vector("quaternion_wxyz", (4,), np.array([1.0, 0.0, 0.0, 0.0]))
        try:
            quaternion = unit_quaternions(table.field("quaternion_wxyz"), quaternion)
        except InvalidInputError as error:
            raise FileFormatError(f"{self.file}: {error}") from error
        table.finish()
        return Pose(position, quaternion)

    def finish(self) -> None:
        """Refuse the fields nobody took (misspelt or unknown)."""
        if self.data:
            name = sorted(self.data)[0]
            raise self.error(name, "no such field (misspelt?)", self.data[name])

    def built(self, make: Any, **values: Any) -> Any:
        """`make(**values)`, an error of which (an `HrcaError` from its own checks) is
        reported as this table's `FileFormatError`."""
        try:
            return make(**values)
        except HrcaError as error:
            raise FileFormatError(f"{self.file}: {self.where}: {error}") from error
