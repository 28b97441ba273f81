"""Which model every generator of a case gets: the fleet of a mixed study.

``FleetSpec.replace`` says which units become GSC converters (each rated as the unit it
replaces, ``Generator.mbase``):

- ``"all"``: every generator (today's default; infinite-bus and static units aside);
- ``"synchronous"``: the units that have a machine record (DYR or built-in data); the others
  stay as they are modelled;
- ``"none"``: none; every unit stays as it is modelled;
- a tuple of ``(bus, id or None)``: those units.

A unit that is not replaced is a synchronous machine where it has a machine record, else a
renewable plant modelled per ``FleetSpec.renewables``: ``"constant-power"`` (a static
``P + jQ`` injection, :mod:`simcore.models.static_generator`) or ``"gfl"`` (a grid-following
converter, ``simcore.models.gfl``, when available).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

from simcore.buslist import bus_choices
from simcore.case import Case
from simcore.events import EventError, find_generator, parse_generator

GSC, MACHINE, STATIC, GFL, INFINITE = "gsc", "machine", "static", "gfl", "infinite"
UNIT_KINDS = (GSC, MACHINE, STATIC, GFL, INFINITE)
REPLACE_CHOICES = ("all", "synchronous", "none")
RENEWABLE_CHOICES = ("constant-power", "gfl")

UnitRef = tuple[int, "str | None"]


class FleetError(ValueError):
    """Invalid fleet choice; the message names the option (``replace``, ``renewables``)."""


@dataclass(frozen=True)
class FleetSpec:
    """Which units become GSC converters and how the renewables are modelled."""

    replace: str | tuple[UnitRef, ...] = "all"
    renewables: str = "constant-power"

    def __post_init__(self) -> None:
        if isinstance(self.replace, str):
            if self.replace not in REPLACE_CHOICES:
                raise FleetError(f"replace: {self.replace!r} is not one of "
                                 f"{list(REPLACE_CHOICES)} or a list BUS[:ID],...")
        elif not self.replace:
            raise FleetError("replace: the list of units is empty")
        if self.renewables not in RENEWABLE_CHOICES:
            raise FleetError(f"renewables: {self.renewables!r} is not one of "
                             f"{list(RENEWABLE_CHOICES)}")

    @property
    def needs_machines(self) -> bool:
        """Whether some units may stay synchronous machines (all but ``replace = "all"``)."""
        return self.replace != "all"


def parse_replace(text: str) -> str | tuple[UnitRef, ...]:
    """``"all"``, ``"synchronous"``, ``"none"`` or ``"BUS[:ID],..."`` -> the ``replace``
    value; raises :class:`FleetError` naming the bad item."""
    text = str(text).strip()
    if text in REPLACE_CHOICES:
        return text
    items = [t.strip() for t in text.split(",")]
    if not text or any(not t for t in items):
        raise FleetError(f"replace: expected all, synchronous, none or BUS[:ID],..., got "
                         f"{text!r}")
    refs = []
    for item in items:
        try:
            refs.append(parse_generator(item))
        except ValueError as exc:
            raise FleetError(f"replace: {item!r}: {exc}") from None
    return tuple(refs)


def unit_positions(case: Case, refs: Sequence[UnitRef], option: str = "replace") -> list[int]:
    """Positions in ``case.generators`` of ``refs``; :class:`FleetError` names the first bad
    unit (bus lists sized for large grids) or a repeated one."""
    out: dict[int, str] = {}
    for bus, gen_id in refs:
        label = f"{bus}" if gen_id is None else f"{bus}:{gen_id}"
        try:
            k = find_generator(case, bus, gen_id)
        except EventError as exc:
            raise FleetError(f"{option}: {label}: {exc}") from None
        if k in out:
            raise FleetError(f"{option}: {label} names the same generator as {out[k]}")
        out[k] = label
    return list(out)


def assign_units(case: Case, fleet: FleetSpec, has_machine: Collection[int],
                 static: Collection[int] = (), infinite_buses: Collection[int] = ()
                 ) -> tuple[str, ...]:
    """The model of every generator (case order), one of :data:`UNIT_KINDS`.

    ``has_machine``: positions with a machine record; ``static``: positions that are constant
    injections whatever ``fleet`` says (e.g. an import, :func:`simcore.events.add_import`);
    units at ``infinite_buses`` are infinite buses."""
    n = len(case.generators)
    has_machine, static = set(has_machine), set(static)
    if fleet.replace == "all":
        replaced = set(range(n))
    elif fleet.replace == "synchronous":
        replaced = has_machine
    elif fleet.replace == "none":
        replaced = set()
    else:
        replaced = set(unit_positions(case, fleet.replace))
    other = GFL if fleet.renewables == "gfl" else STATIC
    out = []
    for k, g in enumerate(case.generators):
        if g.bus in infinite_buses:
            out.append(INFINITE)
        elif k in static:
            out.append(STATIC)
        elif k in replaced:
            out.append(GSC)
        else:
            out.append(MACHINE if k in has_machine else other)
    return tuple(out)


def describe(case: Case, assignment: Sequence[str]) -> dict[str, dict]:
    """``{kind: {"count", "mva", "buses"}}`` of an assignment (MVA: the units' ratings
    ``mbase``; buses: a short description, sized for large grids)."""
    out: dict[str, dict] = {}
    for kind in UNIT_KINDS:
        ks = [k for k, a in enumerate(assignment) if a == kind]
        if ks:
            buses = [case.generators[k].bus for k in ks]
            out[kind] = {"count": len(ks),
                         "mva": float(sum(case.generators[k].mbase for k in ks)),
                         "buses": bus_choices(buses)}
    return out


__all__ = [
    "GFL",
    "GSC",
    "INFINITE",
    "MACHINE",
    "RENEWABLE_CHOICES",
    "REPLACE_CHOICES",
    "STATIC",
    "UNIT_KINDS",
    "FleetError",
    "FleetSpec",
    "assign_units",
    "describe",
    "parse_replace",
    "unit_positions",
]
