"""The study's options, case and event: one power flow shared by the four scenarios.

The event is the loss of the largest infeed by default (``trip_largest = 1``); the options
``trip_largest``, ``trip_generators`` (``(bus, id)``) and ``trip_imports`` (``(bus, MW)``: a
constant-power injection added to the case before the power flow, that disconnects) may be
combined. MW lost is the tripped units' electrical output at the operating point; the share
is of the total load P there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from simcore.build import FilterSpec
from simcore.case import Case, CaseError
from simcore.cases import load_case
from simcore.events import (
    EventError,
    GeneratorTrip,
    ImportTrip,
    add_import,
    largest_infeeds,
    trip_of,
)
from simcore.gridcode import GridCode
from simcore.models.loads import LOAD_MODELS
from simcore.monitor import representative_buses
from simcore.powerflow import PowerFlowError, PowerFlowOptions, PowerFlowResult, solve_power_flow

MATCH_CHOICES = ("rocof", "steady-state")
RENEWABLES = ("constant-power", "gfl")
NAMED_UNITS = 2  # the report's two named units, by default the largest in service


class StudyError(ValueError):
    """Invalid study input; the message starts with the option at fault (``--case: ...``)."""


@dataclass(frozen=True)
class StudyOptions:
    """What ``gsc study run`` was asked for; times in s, MW, matrices pu on device bases."""

    case: str = "activsg2000"  # a built-in name or a RAW/MATPOWER path
    dyr: str | None = None
    t_end: float = 20.0
    dt: float = 0.01
    trip_time: float = 1.0
    trip_largest: int | None = None  # None: 1 unless other trips are given
    trip_generators: tuple[tuple[int, str | None], ...] = ()
    trip_imports: tuple[tuple[int, float], ...] = ()
    match: tuple[str, ...] = MATCH_CHOICES  # () for --match none
    match_t_end: float | None = None  # horizon of the steady-state probes; None: t_end
    dvsm_from: str | None = None  # campaign id in data_dir
    data_dir: Path | None = None  # the campaign store of --dvsm-from
    renewables: str = "gfl"  # constant-power leaves ACTIVSg2000's synchronous base unstable
    load_model: str = "z"  # "p" makes ACTIVSg2000's sm base collapse after the largest trip
    monitor_buses: tuple[int, ...] | None = None  # None: one per area
    named_units: tuple[int, ...] | None = None  # generator buses; None: the two largest
    grid_code: GridCode = field(default_factory=GridCode)
    scenarios: tuple[str, ...] = ("sm", "vsm", "vsm_coupled", "dvsm")
    # the converters' filter: per unit of each rating (the paper's 0.2 mH is 1e-4 pu or less at
    # ACTIVSg2000's 230 and 500 kV generator buses; docs/study.md)
    filter: FilterSpec = field(default_factory=lambda: FilterSpec(per_unit=True))

    def __post_init__(self) -> None:
        for name in ("t_end", "dt", "trip_time"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise StudyError(f"--{name.replace('_', '-')}: must be a finite number > 0 "
                                 f"(s), got {value!r}")
        if self.dt > self.t_end:
            raise StudyError(f"--dt: {self.dt} s is longer than --t-end {self.t_end} s")
        if not self.trip_time < self.t_end:
            raise StudyError(f"--trip-time: {self.trip_time} s must lie in (0, t_end = "
                             f"{self.t_end} s)")
        if self.trip_largest is not None and self.trip_largest < 1:
            raise StudyError(f"--trip-largest: expected a number of units >= 1, got "
                             f"{self.trip_largest}")
        for bus, mw in self.trip_imports:
            if not (math.isfinite(mw) and mw > 0):
                raise StudyError(f"--trip-import: {bus}:{mw}: MW must be > 0")
        bad = [m for m in self.match if m not in MATCH_CHOICES]
        if bad:
            raise StudyError(f"--match: {bad[0]!r} is not one of {', '.join(MATCH_CHOICES)} "
                             "or none")
        if self.match_t_end is not None and not self.trip_time < self.match_t_end <= self.t_end:
            raise StudyError(f"--match-t-end: {self.match_t_end} s must lie in (trip time "
                             f"{self.trip_time} s, t_end {self.t_end} s]")
        if self.load_model not in LOAD_MODELS:
            raise StudyError(f"--load-model: {self.load_model!r} is not one of "
                             f"{', '.join(sorted(LOAD_MODELS))}")
        if self.renewables not in RENEWABLES:
            raise StudyError(f"--renewables: {self.renewables!r} is not one of "
                             f"{', '.join(RENEWABLES)}")
        if self.dvsm_from is not None and self.data_dir is None:
            raise StudyError("--dvsm-from: needs the campaign data directory (--data-dir)")

    @property
    def n_largest(self) -> int:
        if self.trip_largest is not None:
            return self.trip_largest
        return 0 if (self.trip_generators or self.trip_imports) else 1


@dataclass(frozen=True)
class StudyCase:
    """The grid of the study (imports added), its power flow and the resolved trips."""

    case: Case
    power_flow: PowerFlowResult
    trips: tuple[GeneratorTrip, ...]  # generator and import trips, all at the trip time
    imports: tuple[int, ...]  # positions in case.generators of the imports (static units)
    monitor_buses: tuple[int, ...]
    named_units: tuple[int, ...]  # generator bus numbers

    @property
    def load_mw(self) -> float:
        """Total load P at the operating point (MW)."""
        case, v = self.case, self.power_flow.v
        return case.base_mva * sum(ld.demand(v[case.bus_index(ld.bus)]).real
                                   for ld in case.loads)

    def event(self) -> dict:
        """The event in numbers: every trip with its MW and share of load, and the totals."""
        case, pf = self.case, self.power_flow
        load = self.load_mw
        items = []
        for tr in self.trips:
            k = tr.position(case)
            mw = float(pf.gen_p[k]) * case.base_mva
            items.append({"kind": "import_trip" if isinstance(tr, ImportTrip)
                          else "generator_trip", "bus": tr.bus,
                          "id": case.generators[k].machine_id.strip() or None,
                          "time_s": tr.time, "mw_lost": mw,
                          "share_of_load_pct": 100.0 * mw / load if load else None})
        total = sum(it["mw_lost"] for it in items)
        return {"trips": items, "time_s": self.trips[0].time, "mw_lost": total,
                "load_mw": load, "share_of_load_pct": 100.0 * total / load if load else None}


def prepare_case(opt: StudyOptions) -> StudyCase:
    """Load the case, add the imports, solve the power flow, resolve the trips and the
    monitored buses/units; raises :class:`StudyError` naming the option at fault."""
    try:
        case = load_case(opt.case) if opt.dyr is None else load_case(opt.case, dyr=opt.dyr)
    except (CaseError, OSError) as exc:
        where = "--dyr" if opt.dyr is not None and Path(opt.dyr).name in str(exc) else "--case"
        raise StudyError(f"{where}: {exc}") from None
    if case.dynamics is None and not _has_builtin_machines(case):
        raise StudyError(f"--dyr: case {case.name!r} has no machine records; the sm scenario "
                         "needs them (give the DYR file)")
    imports = []
    for bus, mw in opt.trip_imports:
        try:
            case, k = add_import(case, bus, mw)
        except EventError as exc:
            raise StudyError(f"--trip-import: {bus}:{mw:g}: {exc}") from None
        imports.append(k)
    try:
        pf = solve_power_flow(case, PowerFlowOptions())
    except PowerFlowError as exc:
        raise StudyError(f"--case: {exc}") from None
    trips: list[GeneratorTrip] = []
    seen: set[int] = set(imports)
    for bus, gen_id in opt.trip_generators:
        trip = GeneratorTrip(time=opt.trip_time, bus=bus, id=gen_id)
        try:
            k = trip.position(case)
        except EventError as exc:
            raise StudyError(f"--trip-generator: {trip.label()}: {exc}") from None
        if k in seen:
            raise StudyError(f"--trip-generator: {trip.label()} is named twice")
        seen.add(k)
        trips.append(trip)
    if opt.n_largest:
        try:
            ks = largest_infeeds(case, pf.gen_p, opt.n_largest, seen)
        except EventError as exc:
            raise StudyError(f"--trip-largest: {exc}") from None
        trips += [trip_of(case, k, opt.trip_time) for k in ks]
    for k in imports:
        g = case.generators[k]
        trips.append(ImportTrip(time=opt.trip_time, bus=g.bus, id=g.machine_id, mw=g.mbase))
    buses = _checked_buses(case, opt.monitor_buses, "--monitor-buses")
    monitor = buses if buses is not None else tuple(representative_buses(case, pf.gen_p))
    tripped = {t.position(case) for t in trips}
    units = _checked_buses(case, opt.named_units, "--units")
    if units is None:
        units = _largest_units(case, pf.gen_p, tripped | set(imports))
    else:
        gen_buses = {g.bus for g in case.generators}
        missing = [b for b in units if b not in gen_buses]
        if missing:
            raise StudyError(f"--units: bus {missing[0]} has no generator in case "
                             f"{case.name!r}")
    return StudyCase(case, pf, tuple(trips), tuple(imports), tuple(monitor), tuple(units))


def _has_builtin_machines(case: Case) -> bool:
    from simcore.build import PAPER_FLEET_MACHINES
    from simcore.build_machines import machine_positions
    from simcore.machines_data import DynamicDataError

    try:
        return bool(machine_positions(case, PAPER_FLEET_MACHINES))
    except DynamicDataError:
        return False


def _checked_buses(case: Case, buses, option: str) -> tuple[int, ...] | None:
    if buses is None:
        return None
    numbers = set(case.bus_numbers)
    for b in buses:
        if b not in numbers:
            raise StudyError(f"{option}: bus {b} is not in case {case.name!r}")
    return tuple(buses)


def _largest_units(case: Case, gen_p: np.ndarray, leave_out: set[int]) -> tuple[int, ...]:
    """The buses of the :data:`NAMED_UNITS` largest generators by power-flow output that
    stay in service (trips and imports left out), one per bus."""
    order = np.argsort(-np.asarray(gen_p, float), kind="stable")
    out: list[int] = []
    for k in order:
        bus = case.generators[int(k)].bus
        if int(k) in leave_out or bus in out:
            continue
        out.append(bus)
        if len(out) == NAMED_UNITS:
            break
    return tuple(out)
