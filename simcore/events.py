"""Contingencies: changes applied to a dynamic system at a given time.

Each event mutates the system's parameters at ``time`` (s); the integrator then re-solves the
algebraic variables (and the state components that a singular ``M`` makes algebraic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from simcore.buslist import bus_choices
from simcore.case import Case, Generator

if TYPE_CHECKING:  # annotations only: the event types stay light (no numba for spec readers)
    from simcore.system import DynamicSystem


class EventError(ValueError):
    """Invalid event; the message names the field."""


@dataclass(frozen=True)
class LoadStep:
    """Sustained constant-power step ``sign * (p + jq)`` (pu system base) at bus ``bus``.

    ``p``, ``q`` and ``sign`` are scalars or one value per realisation ``(B,)`` (the paper draws
    the sign at random and keeps the size)."""

    time: float
    bus: int
    p: float | np.ndarray
    q: float | np.ndarray
    sign: float | np.ndarray = 1.0

    def apply(self, system: DynamicSystem) -> None:
        k = system.case.bus_index(self.bus)
        parts = {}
        for name in ("p", "q", "sign"):
            value = np.asarray(getattr(self, name), dtype=float)
            try:
                parts[name] = np.broadcast_to(value, (system.B,))
            except ValueError:
                raise EventError(f"{name}: shape {value.shape} is neither scalar nor "
                                 f"(B,) = ({system.B},)") from None
            if not np.all(np.isfinite(parts[name])):
                raise EventError(f"{name}: must be finite")
        step = parts["sign"] * (parts["p"] + 1j * parts["q"])
        system.model("zip_load").add_extra(k, step)


@dataclass(frozen=True)
class BranchOutage:
    """Line or transformer ``branch`` (0-based position in ``case.branches``) opens."""

    time: float
    branch: int

    def apply(self, system: DynamicSystem) -> None:
        n = len(system.case.branches)
        if not 0 <= self.branch < n:
            raise EventError(f"branch: {self.branch} is not a branch position (0..{n - 1})")
        status = system.branch_status.copy()
        status[self.branch] = False
        system.set_branch_status(status)


@dataclass(frozen=True)
class DeviceTrip:
    """Converter number ``device`` (0-based, in model order) disconnects: its injection and
    its power mismatch drop to zero; it leaves the criteria and the metrics."""

    time: float
    device: int
    model: str = "gsc"

    def apply(self, system: DynamicSystem) -> None:
        model = system.model(self.model)
        if not 0 <= self.device < model.n:
            raise EventError(f"device: {self.device} is not a {self.model} position "
                             f"(0..{model.n - 1})")
        model.status[:, self.device] = 0.0


@dataclass(frozen=True)
class GeneratorTrip:
    """The generator at bus ``bus`` with PSS/E machine ID ``id`` (``None``: the only one at
    that bus) disconnects, whatever its model: a GSC converter, a synchronous machine or a
    static injection. It injects nothing afterwards and leaves the criteria, the metrics and
    the centre-of-inertia weights (its model's ``status`` drops to 0; a machine's stator
    current and electrical power go to zero, its rotor and controls stay decoupled)."""

    time: float
    bus: int
    id: str | None = None

    def position(self, case: Case) -> int:
        """0-based position of the generator in ``case.generators``."""
        return find_generator(case, self.bus, self.id)

    def apply(self, system: DynamicSystem) -> None:
        k = self.position(system.case)
        for model in system.models:
            index = getattr(model, "gen_positions", None)
            if index is None or k not in index:
                continue
            if not hasattr(model, "status"):
                raise EventError(f"bus: the generator at bus {self.bus} is modelled as "
                                 f"{model.name!r}, which cannot trip")
            model.status[:, int(np.nonzero(index == k)[0][0])] = 0.0
            return
        raise EventError(f"bus: the generator at bus {self.bus} is not part of the system")

    def label(self) -> str:
        return f"{self.bus}" if self.id is None else f"{self.bus}:{self.id}"


IMPORT_ID = "IMP"  # machine ID of an import's injection (IMP2, IMP3, ... when taken)


@dataclass(frozen=True)
class ImportTrip(GeneratorTrip):
    """Loss of an import: the constant ``P`` injection of ``mw`` MW that :func:`add_import`
    put at ``bus`` (machine ID ``id``) disconnects. The import is part of the operating point
    (the power flow sees it); once tripped the other units make up for it."""

    mw: float = 0.0


def add_import(case: Case, bus: int, mw: float) -> tuple[Case, int]:
    """``case`` with an import of ``mw`` MW at ``bus``: a generator with ``p = mw`` (no
    reactive power, no reactive range, so the power flow keeps it at ``mw + j0`` at any bus
    type) and machine ID :data:`IMPORT_ID`; returns the new case and its position in
    ``case.generators`` (the last). Raises :class:`EventError` naming ``bus`` or ``mw``."""
    numbers = case.bus_numbers
    if bus not in set(numbers):
        raise EventError(f"bus: {bus} is not a bus of case {case.name!r} "
                         f"({bus_choices(numbers, bus)})")
    if not (math.isfinite(mw) and mw > 0):
        raise EventError(f"mw: must be a finite number > 0 (MW), got {mw}")
    b = case.buses[case.bus_index(bus)]
    if b.kind == "slack":
        raise EventError(f"bus: {bus} is the slack bus of case {case.name!r}, which would "
                         "take up the import; choose another bus")
    at = [g for g in case.generators if g.bus == bus]
    ids = {g.machine_id.strip() for g in at}
    gen_id = next(f"{IMPORT_ID}{k if k > 1 else ''}" for k in range(1, len(ids) + 2)
                  if f"{IMPORT_ID}{k if k > 1 else ''}" not in ids)
    # at a PV bus it keeps the bus's set-point (the last unit of a regulated bus sets it)
    v_set, reg = (at[-1].v_set, at[-1].reg_bus) if at else (b.vm, 0)
    imp = Generator(bus=bus, p=mw / case.base_mva, v_set=v_set, mbase=mw, q_min=0.0,
                    q_max=0.0, name=f"import {mw:g} MW", machine_id=gen_id, reg_bus=reg)
    new = replace(case, generators=(*case.generators, imp))
    return new, len(new.generators) - 1


def largest_infeeds(case: Case, gen_p, n: int = 1, exclude=()) -> list[int]:
    """Positions in ``case.generators`` of the ``n`` units with the largest power-flow
    output ``gen_p`` (pu, case order), largest first; ``exclude``: positions left out (e.g.
    imports). Raises :class:`EventError` naming ``n``."""
    skip = set(exclude)
    cand = [k for k in range(len(case.generators)) if k not in skip]
    if not 1 <= n <= len(cand):
        raise EventError(f"n: {n} units asked for, case {case.name!r} has {len(cand)} "
                         "that can trip")
    p = np.asarray(gen_p, dtype=float)
    return sorted(cand, key=lambda k: (-p[k], k))[:n]


def trip_of(case: Case, k: int, time: float) -> GeneratorTrip:
    """The :class:`GeneratorTrip` of the generator at position ``k`` (its ID only where the
    bus has several)."""
    g = case.generators[k]
    several = sum(o.bus == g.bus for o in case.generators) > 1
    trip = GeneratorTrip(time=time, bus=g.bus, id=g.machine_id.strip() if several else None)
    if trip.position(case) != k:
        raise EventError(f"bus: the generators at bus {g.bus} share the ID "
                         f"{g.machine_id.strip()!r}; the unit cannot be named")
    return trip


def find_generator(case: Case, bus: int, machine_id: str | None = None) -> int:
    """Position in ``case.generators`` of the generator at ``bus`` with PSS/E ID
    ``machine_id`` (``Generator.machine_id``, compared without surrounding blanks); ``None``
    when the bus has one generator. Raises :class:`EventError` naming ``bus`` or ``id``."""
    numbers = case.bus_numbers
    if bus not in set(numbers):
        raise EventError(f"bus: {bus} is not a bus of case {case.name!r} "
                         f"({bus_choices(numbers, bus)})")
    at = [k for k, g in enumerate(case.generators) if g.bus == bus]
    if not at:
        gen_buses = [g.bus for g in case.generators]
        raise EventError(f"bus: bus {bus} has no generator in case {case.name!r} "
                         f"({bus_choices(gen_buses, bus, 'generator buses')})")
    ids = [case.generators[k].machine_id.strip() for k in at]
    shown = ", ".join(repr(i) for i in ids)
    if machine_id is None:
        if len(at) > 1:
            raise EventError(f"id: bus {bus} has {len(at)} generators (IDs {shown}); name one "
                             "as BUS:ID")
        return at[0]
    match = [k for k, i in zip(at, ids, strict=True) if i == str(machine_id).strip()]
    if len(match) != 1:
        why = "no generator" if not match else f"{len(match)} generators"
        there = (f"IDs there: {shown}" if any(ids) else
                 "the case gives its generators no IDs" + ("; omit the ID" if len(at) == 1
                                                           else ""))
        raise EventError(f"id: {why} with ID {str(machine_id).strip()!r} at bus {bus} "
                         f"({there})")
    return match[0]


def parse_generator(text: str) -> tuple[int, str | None]:
    """``"BUS[:ID]"`` -> ``(bus, id or None)``; raises :class:`ValueError` with the reason."""
    bus_text, sep, gen_id = str(text).strip().partition(":")
    try:
        bus = int(bus_text)
    except ValueError:
        raise ValueError(f"expected BUS[:ID] with an integer bus number, got {text!r}") from None
    gen_id = gen_id.strip()
    if sep and not gen_id:
        raise ValueError(f"expected BUS[:ID], got {text!r} (empty ID)")
    return bus, (gen_id if sep else None)


Event = LoadStep | BranchOutage | DeviceTrip | GeneratorTrip | ImportTrip


def validate_events(events: list[Event], t_end: float) -> list[Event]:
    for i, ev in enumerate(events):
        if not 0.0 < ev.time < t_end:
            raise EventError(f"events[{i}].time: {ev.time} s must lie in (0, t_end={t_end})")
    return sorted(events, key=lambda e: e.time)
