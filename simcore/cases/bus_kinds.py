"""The bus-kind checks that every case-file importer makes once generators are known.

A generator at a PQ bus becomes a fixed injection (a note); a slack bus needs an in-service
generator (an error); a PV bus without one becomes PQ (a note); some bus must be the slack (an
error). Each format words the notes and errors in its own terms (:class:`BusKindWording`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from simcore.case import Bus, Generator
from simcore.cases.errors import CaseFileError


@dataclass(frozen=True)
class BusKindWording:
    """A format's messages: notes are strings, errors are :class:`CaseFileError`."""

    generator_at_pq: Callable[[Generator], str]
    slack_without_generator: Callable[[Bus], CaseFileError]
    pv_without_generator: Callable[[Bus], str]
    no_slack: Callable[[], CaseFileError]


def reconcile_bus_kinds(buses: list[Bus], generators: list[Generator],
                        wording: BusKindWording, notes: list[str]) -> None:
    """Apply the checks to ``buses`` in place (PV buses without a generator become PQ)."""
    gen_buses = {g.bus for g in generators}
    kind_of = {b.number: b.kind for b in buses}
    for gen in generators:
        if kind_of[gen.bus] == "pq":
            notes.append(wording.generator_at_pq(gen))
    for k, bus in enumerate(buses):
        if bus.kind == "slack" and bus.number not in gen_buses:
            raise wording.slack_without_generator(bus)
        if bus.kind == "pv" and bus.number not in gen_buses:
            notes.append(wording.pv_without_generator(bus))
            buses[k] = replace(bus, kind="pq")
    if not any(b.kind == "slack" for b in buses):
        raise wording.no_slack()
