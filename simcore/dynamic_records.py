"""Dynamic data attached to a case (``Case.dynamics``), in no file format's terms.

A reader of a dynamic-data file (today :func:`simcore.cases.psse_dyr.read_dyr`) produces a
:class:`DynamicRecords`; :func:`simcore.cases.attach_dynamics` matches its records to the
case's generators and stores it in ``Case.dynamics``. The core types know only this module,
never a file format: a record is anything with the fields of :class:`DynamicRecord` (the
reader's own record class adds the format's parameter names and views).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar


class DynamicRecord(Protocol):
    """What the core reads from a record of a known model (a frozen dataclass)."""

    @property
    def model(self) -> str:
        """The model's name as the file writes it (e.g. ``"GENROU"``)."""

    @property
    def bus(self) -> int:
        """The number of the bus of the machine the record belongs to."""

    @property
    def machine_id(self) -> str:
        """The machine's ID at its bus (``""`` where the case has no machine IDs)."""

    @property
    def line(self) -> int:
        """The line (1-based) of the file where the record starts."""

    @property
    def family(self) -> str:
        """``machine``, ``exciter``, ``governor`` or ``stabilizer``."""


R = TypeVar("R", bound=DynamicRecord)


@dataclass(frozen=True)
class UnknownRecord:
    """A record simcore does not read: its model name, bus field (as written) and line."""

    model: str
    bus: str
    line: int


@dataclass(frozen=True)
class DynamicRecords(Generic[R]):
    """The records of one dynamic-data file, the unknown ones, and the warnings about both."""

    file: str
    records: tuple[R, ...]
    unknown: tuple[UnknownRecord, ...] = ()
    warnings: tuple[str, ...] = ()

    def for_machine(self, bus: int, machine_id: str) -> dict[str, R]:
        """``{family: record}`` of machine ``machine_id`` at ``bus``."""
        return {r.family: r for r in self.records
                if r.bus == bus and r.machine_id == machine_id}

    def by_model(self, model: str) -> tuple[R, ...]:
        """The records of model ``model``, in file order."""
        return tuple(r for r in self.records if r.model == model)
