"""The error of the case-file importers, and the number parsing they share."""

from __future__ import annotations

import math
from pathlib import Path

from simcore.case import CaseError


class CaseFileError(CaseError):
    """A case file that cannot be read: names the file, the line (1-based) and the field.

    ``line`` is None where the problem belongs to the whole file (a missing section or
    slack bus); ``field`` is None where no single field is at fault.
    """

    def __init__(self, file: str | Path, line: int | None, field: str | None, reason: str):
        self.file = str(file)
        self.line = line
        self.field = field
        self.reason = reason
        where = self.file
        if line is not None:
            where += f": line {line}"
        if field is not None:
            where += f": {field}"
        super().__init__(f"{where}: {reason}")

    def __reduce__(self):
        return type(self), (self.file, self.line, self.field, self.reason)


def parse_float(token: str | None, file: str | Path, line: int, field: str,
                default: float | None = None) -> float:
    """``token`` as a finite float; ``None`` (an empty field) gives ``default`` if there is one."""
    if token is None or token == "":
        if default is None:
            raise CaseFileError(file, line, field, "missing (no default)")
        return default
    try:
        value = float(token.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise CaseFileError(file, line, field, f"{token!r} is not a number") from None
    if not math.isfinite(value):
        raise CaseFileError(file, line, field, f"{token!r} is not a finite number")
    return value


def parse_int(token: str | None, file: str | Path, line: int, field: str,
              default: int | None = None) -> int:
    """``token`` as an integer (``"3"`` or ``"3.0"``); ``None`` gives ``default``."""
    if token is None or token == "":
        if default is None:
            raise CaseFileError(file, line, field, "missing (no default)")
        return default
    try:
        return int(token)
    except ValueError:
        pass
    try:
        value = float(token)
    except ValueError:
        raise CaseFileError(file, line, field, f"{token!r} is not an integer") from None
    if not value.is_integer():
        raise CaseFileError(file, line, field, f"{token!r} is not an integer")
    return int(value)
