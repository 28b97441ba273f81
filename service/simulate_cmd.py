"""``gsc simulate``: parsed options -> validated request -> ``Scenario`` -> run -> outputs.

Every generator of the case becomes a GSC converter with the same ``M, D, K`` (pu on its own
rating), or with ``--generators`` a synchronous machine (classical, two-axis, sixth order) with
the exciter, governor and PSS chosen. ``--replace`` makes a mixed fleet (simcore.fleet): the
units it names become GSC converters, the others stay machines (with ``--controls``) or
renewables (``--renewables``). The contingency is a sustained load step (``--step-*``), the
trip of one or more generators (``--trip-generator BUS[:ID]``, ``--trip-largest [N]``) or of
an import (``--trip-import BUS:MW``, part of the operating point), at ``--trip-time``, a step
and trips together, or none (``--no-event``). With the built-in ``wscc9`` and no event option
it is the paper's load step of +0.5 pu P + 0.5 pu Q (system base) at bus 5, t = 1 s; any other
case must name its event (that step is the 9-bus study's, not a default for other grids).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from service.errors import CLIError
from service.filter_args import filter_spec
from service.summary import render_text, summarise, to_json
from simcore.build import PAPER_FLEET_MACHINES, FilterSpec, GSCSpec, unit_assignment
from simcore.build_machines import (
    EXCITERS,
    GOVERNORS,
    STABILISERS,
    MachineSpec,
    control_notes,
)
from simcore.buslist import bus_choices
from simcore.case import Case, CaseError
from simcore.cases import load_case
from simcore.events import (
    EventError,
    GeneratorTrip,
    ImportTrip,
    LoadStep,
    add_import,
    largest_infeeds,
    parse_generator,
    trip_of,
)
from simcore.fleet import (
    MACHINE,
    RENEWABLE_CHOICES,
    FleetError,
    FleetSpec,
    describe,
    parse_replace,
    unit_positions,
)
from simcore.gridcode import PAPER_NOMINAL_KV, PAPER_V_KV, GridCode, GridCodeError
from simcore.gsc_presets import PresetError, get_gsc_preset, parse_parameter, set_parameter
from simcore.integrate import IntegratorOptions
from simcore.machines_data import MACHINE_KINDS, DynamicDataError
from simcore.models.gsc import GSCParams, ModelError
from simcore.powerflow import PowerFlowError, PowerFlowOptions, solve_power_flow
from simcore.run import RunResult, Scenario, simulate

DEFAULT_CASE = "wscc9"
DEFAULT_PRESET = "vsm"
DEFAULT_STEP = {"bus": 5, "p": 0.5, "q": 0.5, "time": 1.0}  # bus number, pu system base, s
STEP_OPTIONS = {"bus": "--step-bus", "p": "--step-p", "q": "--step-q", "time": "--step-time"}
DEFAULT_TRIP_TIME = 1.0  # s
EVENT_CHOICE = "--step-bus BUS [--step-p P --step-q Q --step-time S], --trip-generator BUS[:ID] "
EVENT_CHOICE += "[--trip-time S] or --no-event"
FROM_DYR = "from-dyr"
GENERATOR_CHOICES = ("gsc", *MACHINE_KINDS, FROM_DYR)
EXCITER_CHOICES, GOVERNOR_CHOICES, PSS_CHOICES = EXCITERS, GOVERNORS, STABILISERS
MACHINE_OPTIONS = {"exciter": "--exciter", "governor": "--governor", "pss": "--pss"}
MODES_CHOICES = ("criteria", "all")  # --modes: what criteria 2 and 3 need (sized), or every mode
CONTROLS_CHOICES = ("paper", FROM_DYR)  # --controls
TRIP_OPTIONS = ("--trip-generator", "--trip-largest", "--trip-import")


@dataclass(frozen=True)
class SimulateRequest:
    """A validated ``gsc simulate`` invocation; matrices ``(2, 2)``, pu on the device base."""

    case: Case
    case_arg: str
    preset: str
    params: dict[str, float]  # the --param overrides as given, plus tied entries
    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    dual: bool
    event: LoadStep | None
    integrator: IntegratorOptions
    load_model: str
    machines: MachineSpec | None = None  # None: GSC converters
    generators: str = "gsc"  # the --generators choice
    q_limits: bool = True  # --no-q-limits: False
    modes: str = "criteria"  # --modes
    trips: tuple[GeneratorTrip, ...] = ()  # --trip-generator and --trip-import, at --trip-time
    fleet: FleetSpec | None = None  # --replace / --renewables; None: not given (as before)
    controls: str | None = None  # --controls, as given
    imports: tuple[int, ...] = ()  # positions in case.generators of the --trip-import units
    trip_largest: int = 0  # --trip-largest N: the N largest infeeds, chosen at the power flow
    trip_time: float = DEFAULT_TRIP_TIME  # --trip-time, s
    grid_code: GridCode = field(default_factory=GridCode)  # --gc-*
    monitor_buses: tuple[int, ...] | None = None  # --monitor-buses
    monitor_units: tuple[int, ...] | None = None  # --monitor-units
    filter: FilterSpec = field(default_factory=FilterSpec)  # --filter*

    def scenario(self, extra_trips: tuple[GeneratorTrip, ...] = ()) -> Scenario:
        gsc = GSCSpec(M=self.M, D=self.D, K=self.K, dual=self.dual, filter=self.filter)
        events = ((self.event,) if self.event else ()) + self.trips + extra_trips
        return Scenario(
            case=self.case,
            gsc=None if self.machines is not None and self.fleet is None else gsc,
            events=events,
            integrator=self.integrator,
            load_model=self.load_model,
            machines=self.machines,
            modes=self.modes,
            static_generators=self.imports,
            fleet=self.fleet,
            grid_code=self.grid_code,
            monitor_buses=self.monitor_buses,
            monitor_units=self.monitor_units,
        )

    def assignment(self) -> tuple[str, ...]:
        """The model of every generator (case order), as the run builds it."""
        machines = self.machines
        if self.fleet is not None and machines is None:
            machines = PAPER_FLEET_MACHINES
        return unit_assignment(self.case, self.fleet, machines, self.imports)

    def largest(self, gen_p: np.ndarray) -> tuple[GeneratorTrip, ...]:
        """The trips of ``--trip-largest``: the largest infeeds of the power flow ``gen_p``
        (pu), the imports and the units of ``--trip-generator`` left out."""
        if not self.trip_largest:
            return ()
        named = {t.position(self.case) for t in self.trips} | set(self.imports)
        try:
            ks = largest_infeeds(self.case, gen_p, self.trip_largest, named)
            return tuple(trip_of(self.case, k, self.trip_time) for k in ks)
        except EventError as exc:
            raise CLIError("--trip-largest", str(exc)) from None

    def settings(self) -> dict:
        """The effective settings, as reported under ``settings`` in the JSON summary."""
        ev = self.event
        event = (
            None
            if ev is None
            else {"type": "load_step", "time": ev.time, "bus": ev.bus, "p": ev.p, "q": ev.q}
        )  # s; pu system base
        return {
            "case": self.case.name,
            "case_arg": self.case_arg,
            "preset": self.preset,
            "params": dict(self.params),
            "M": self.M.tolist(),
            "D": self.D.tolist(),
            "K": self.K.tolist(),
            "dual": self.dual,
            "event": event,
            "trips": [{"bus": t.bus, "id": t.id, "time": t.time} for t in self.trips
                      if not isinstance(t, ImportTrip)],
            "imports": [{"bus": t.bus, "id": t.id, "mw": t.mw, "time": t.time}
                        for t in self.trips if isinstance(t, ImportTrip)],
            "trip_largest": self.trip_largest,
            "t_end": self.integrator.t_end,
            "dt": self.integrator.dt,
            "adaptive": self.integrator.adaptive,
            "linear_solver": self.integrator.linear_solver,
            "load_model": self.load_model,
            "generators": self.generators,
            "dyr": self.case.dynamics.file if self.case.dynamics is not None else None,
            "exciter": self.machines.exciter if self.machines and not self.controls else None,
            "governor": self.machines.governor if self.machines and not self.controls else None,
            "pss": self.machines.pss if self.machines and not self.controls else None,
            "damping": self.machines.damping if self.machines else None,
            "q_limits": self.q_limits,
            "modes": self.modes,
            "replace": _replace_text(self.fleet),
            "renewables": self.fleet.renewables if self.fleet else None,
            "controls": self.controls,
            "fleet": describe(self.case, self.assignment()),
            "grid_code": {
                "frequency_hz": self.grid_code.frequency_band(self.case.f_hz),
                "voltage_kv": self.grid_code.voltage_kv,
                "voltage_nominal_kv": self.grid_code.voltage_nominal_kv,
                "rocof_hz_s": self.grid_code.rocof_hz_s,
                "rocof_window_s": self.grid_code.rocof_window_s,
            },
            "monitor_buses": self.monitor_buses,
            "monitor_units": self.monitor_units,
            "filter": self.filter.to_dict(),
        }


def _replace_text(fleet: FleetSpec | None) -> str:
    if fleet is None or isinstance(fleet.replace, str):
        return "all" if fleet is None else fleet.replace
    return ",".join(f"{b}" if i is None else f"{b}:{i}" for b, i in fleet.replace)


def parameter_assignment(text: str) -> tuple[str, float]:
    """argparse type of ``--param``: ``"M22=10"`` -> ``("M22", 10.0)``."""
    name, sep, value = text.partition("=")
    name = name.strip()
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (e.g. M22=10), got {text!r}")
    try:
        parse_parameter(name)
    except PresetError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("parameter: ")) from None
    try:
        return name, finite_number(value)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"{name}: value {value!r} is not a finite number"
        ) from None


def positive_seconds(text: str) -> float:
    """argparse type of ``--t-end`` and ``--dt``: a finite number > 0."""
    value = finite_number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (s), got {text!r}")
    return value


def non_negative_number(text: str) -> float:
    """argparse type of ``--damping``: a finite number >= 0."""
    value = finite_number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def finite_number(text: str) -> float:
    """argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def build_request(args: argparse.Namespace) -> SimulateRequest:
    """Validate the parsed options against each other and the case; raises :class:`CLIError`."""
    dyr = getattr(args, "dyr", None)
    try:
        case = load_case(args.case) if dyr is None else load_case(args.case, dyr=dyr)
    except (CaseError, OSError) as exc:
        raise CLIError("--dyr" if dyr is not None and Path(dyr).name in str(exc)
                       else "--case", str(exc)) from None
    preset = get_gsc_preset(args.preset)
    mats = preset.matrices()
    params = dict(args.param or [])
    for follower, leader in preset.ties:  # e.g. vsm_coupled keeps D21 = D12
        if leader in params and follower not in params:
            params[follower] = params[leader]
    for name, value in params.items():
        set_parameter(mats, name, value)
    dual = preset.dual if args.dual is None else bool(args.dual)
    try:
        GSCParams.broadcast(mats["M"], mats["D"], mats["K"], dual, 1, 1)
    except ModelError as exc:
        raise CLIError("--param", str(exc)) from None
    if args.dt > args.t_end:
        raise CLIError("--dt", f"{args.dt} s is longer than --t-end {args.t_end} s")
    integrator = IntegratorOptions(t_end=args.t_end, dt=args.dt, adaptive=args.adaptive,
                                   linear_solver=getattr(args, "linear_solver", "auto"))
    case, imports = _imports(args, case)
    fleet = _fleet(args, case, imports)
    machines = _machines(args, case, fleet)
    controls = None
    if machines is not None and machines.controls is not None:
        controls = FROM_DYR if machines.controls == "from-data" else machines.controls
    trip_t = DEFAULT_TRIP_TIME if getattr(args, "trip_time", None) is None else args.trip_time
    return SimulateRequest(
        case,
        args.case,
        preset.name,
        params,
        mats["M"],
        mats["D"],
        mats["K"],
        dual,
        _event(args, case),
        integrator,
        args.load_model,
        machines,
        args.generators,
        getattr(args, "q_limits", True),
        getattr(args, "modes", "criteria"),
        _trips(args, case, imports),
        fleet,
        controls,
        tuple(imports),
        getattr(args, "trip_largest", None) or 0,
        float(trip_t),
        _grid_code(args),
        _bus_list(args, case, "monitor_buses"),
        _bus_list(args, case, "monitor_units"),
        filter_spec(args, default="paper"),
    )


def _imports(args: argparse.Namespace, case: Case) -> tuple[Case, list[int]]:
    """``case`` with the injections of ``--trip-import BUS:MW`` added (before the power flow,
    so the operating point includes them), and their positions in ``case.generators``."""
    positions = []
    for bus, mw in getattr(args, "trip_import", None) or []:
        try:
            case, k = add_import(case, bus, mw)
        except EventError as exc:
            raise CLIError("--trip-import", f"{bus}:{mw:g}: {exc}") from None
        positions.append(k)
    return case, positions


def _fleet(args: argparse.Namespace, case: Case, imports: list[int]) -> FleetSpec | None:
    """``--replace`` and ``--renewables``, validated against the case; None where neither is
    given (every generator as ``--generators`` says, as before)."""
    replace = getattr(args, "replace", None)
    renewables = getattr(args, "renewables", None)
    if renewables == "gfl":
        try:
            import simcore.build_gfl  # noqa: F401
        except ImportError:
            raise CLIError("--renewables", "gfl: the grid-following converter model is not "
                           "available yet; use constant-power") from None
    if replace is None and renewables is None:
        return None
    generators = getattr(args, "generators", "gsc")
    if replace is None:
        replace = "all" if generators == "gsc" else "none"
    if replace == "all" and generators != "gsc":
        raise CLIError("--replace", f"all makes every generator a GSC converter; --generators "
                       f"{generators} would model none")
    if not isinstance(replace, str):
        try:
            positions = unit_positions(case, replace)
        except FleetError as exc:
            raise CLIError("--replace", str(exc).removeprefix("replace: ")) from None
        clash = sorted(set(positions) & set(imports))
        if clash:
            raise CLIError("--replace", f"{case.generators[clash[0]].bus}: names an import "
                           "of --trip-import, which stays a constant injection")
    fleet = FleetSpec(replace, renewables or "constant-power")
    if fleet.needs_machines:
        from simcore.build_machines import machine_positions

        try:
            machine_positions(case, PAPER_FLEET_MACHINES)
        except DynamicDataError as exc:
            raise CLIError("--replace", f"{_replace_text(fleet)} keeps synchronous machines, "
                           f"which need machine records: {exc}") from None
    return fleet


def _machines(args: argparse.Namespace, case: Case,
              fleet: FleetSpec | None = None) -> MachineSpec | None:
    """The synchronous-machine choice of ``--generators`` and its companions, validated."""
    generators = getattr(args, "generators", "gsc")
    chosen = {key: getattr(args, key, None) for key in MACHINE_OPTIONS}
    damping = getattr(args, "damping", None)
    controls = getattr(args, "controls", None)
    if fleet is not None and fleet.needs_machines:
        return _fleet_machines(generators, chosen, damping, controls)
    if controls is not None and generators == "gsc":
        raise CLIError("--controls", "applies to synchronous machines only (--replace "
                       "synchronous|none|BUS[:ID],... or --generators two-axis|sixth|from-dyr)")
    if generators == "gsc":
        clash = [MACHINE_OPTIONS[k] for k, value in chosen.items() if value is not None]
        clash += ["--damping"] if damping is not None else []
        clash += ["--dyr"] if getattr(args, "dyr", None) is not None else []
        if clash:
            raise CLIError(clash[0], "applies to synchronous machines only "
                           "(--generators classical|two-axis|sixth|from-dyr)")
        return None
    if args.param:
        raise CLIError("--param", f"sets GSC matrices, which --generators {generators} "
                       "does not use")
    if args.dual is not None:
        raise CLIError("--dual", f"is a GSC setting, which --generators {generators} does not "
                       "use")
    model = generators
    default = "none"
    if generators == FROM_DYR:
        if getattr(args, "dyr", None) is None:
            raise CLIError("--generators", "from-dyr needs --dyr PATH (a PSS/E DYR file with "
                           "the machine records)")
        model, default = "from-data", "from-data"
    exciter, governor, pss = (default if chosen[k] is None else chosen[k]
                              for k in ("exciter", "governor", "pss"))
    if pss == "pss2" and exciter == "none":
        raise CLIError("--pss", "acts through the exciter: add --exciter dc1")
    if generators == "classical" and exciter == "dc1":
        raise CLIError("--exciter", "the classical machine has no field dynamics; use "
                       "--generators two-axis or sixth")
    if controls is not None:
        return _fleet_machines(generators, chosen, damping, controls)
    try:
        return MachineSpec(model=model, exciter=exciter, governor=governor, pss=pss,
                           damping=damping)
    except DynamicDataError as exc:
        raise CLIError("--generators", str(exc)) from None


def _fleet_machines(generators: str, chosen: dict, damping: float | None,
                    controls: str | None) -> MachineSpec:
    """The machines of a mixed fleet: the data's models (or ``--generators``'s) with the
    control set of ``--controls`` (default the paper's), or ``--exciter/--governor/--pss``."""
    model = generators if generators in MACHINE_KINDS else "from-data"
    given = [MACHINE_OPTIONS[k] for k, v in chosen.items() if v is not None]
    if given and controls is not None:
        raise CLIError("--controls", f"not with {given[0]} (the control set names every "
                       "control)")
    if model == "classical" and (controls is not None or not given):
        raise CLIError("--controls", "the paper's set has an exciter; the classical machine "
                       "has no field dynamics (use --generators sixth or from-dyr)")
    try:
        if given:
            exciter, governor, pss = ("none" if chosen[k] is None else chosen[k]
                                      for k in ("exciter", "governor", "pss"))
            return MachineSpec(model=model, exciter=exciter, governor=governor, pss=pss,
                               damping=damping)
        ctl = "from-data" if controls == FROM_DYR else "paper"
        return MachineSpec(model=model, damping=damping, controls=ctl)
    except DynamicDataError as exc:
        raise CLIError("--generators", str(exc)) from None


def _dynamics_notes(request: SimulateRequest) -> list[str]:
    """How the DYR records were mapped onto simcore's models, and the records left unused."""
    spec, case = request.machines, request.case
    if spec is None or case.dynamics is None:
        return []
    from simcore.build_machines import resolve_data

    try:
        data = resolve_data(case, spec)
    except DynamicDataError as exc:
        raise CLIError("--dyr", str(exc)) from None
    notes = list(case.dynamics.warnings) + list(data.notes)  # unknown records first
    if spec.model == "from-data":
        for m in data.machines:
            if m.kind == "classical" and data.find("exciters", m.bus, m.gen_index):
                notes.append(f"the exciter of the classical machine at bus {m.bus} is not "
                             "used (a classical machine has no field dynamics)")
        for p in data.pss:
            exc = data.find("exciters", p.bus, p.gen_index)
            mac = data.find("machines", p.bus, p.gen_index)
            if exc is None or (mac is not None and mac.kind == "classical"):
                notes.append(f"the stabiliser at bus {p.bus} is not used (its machine has no "
                             "exciter to act on)")
    return notes


def fleet_notes(request: SimulateRequest) -> list[str]:
    """One sentence per model of the fleet (count, MVA) and what the control set did
    (``--controls``); empty without ``--replace``/``--renewables``/``--controls``."""
    if request.fleet is None and request.controls is None:
        return []
    assignment = request.assignment()
    out = [f"fleet: {kind} {d['count']} units, {d['mva']:.0f} MVA ({d['buses']})"
           for kind, d in describe(request.case, assignment).items()]
    if request.machines is not None and MACHINE in assignment:
        try:
            out += [note.replace("controls from-data", f"controls {FROM_DYR}") for note in
                    control_notes(request.case, request.machines,
                                  [k for k, a in enumerate(assignment) if a == MACHINE])]
        except DynamicDataError as exc:
            raise CLIError("--replace", str(exc)) from None
    return out


def generator_ref(text: str) -> tuple[int, str | None]:
    """argparse type of ``--trip-generator``: ``"3"`` -> ``(3, None)``, ``"3:1"`` ->
    ``(3, "1")``."""
    try:
        return parse_generator(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_trip_arguments(group) -> None:
    """``--trip-generator`` and ``--trip-time`` (in the parser's contingency group)."""
    group.add_argument(
        "--trip-generator", action="append", type=generator_ref, default=None,
        metavar="BUS[:ID]",
        help="trip the generator at bus BUS (PSS/E machine ID after a colon; the ID may be "
        "omitted where the bus has one generator), whatever its model; repeatable; may be "
        "combined with a load step")
    group.add_argument(
        "--trip-largest", nargs="?", const=1, default=None, type=positive_count, metavar="N",
        help="trip the largest infeed (the N largest units by power-flow output, imports and "
        "--trip-generator units left out); may be combined with the other trips")
    group.add_argument(
        "--trip-import", action="append", type=import_ref, default=None, metavar="BUS:MW",
        help="an import of MW at bus BUS, a constant-power injection added to the case before "
        "the power flow (the operating point includes it), that disconnects at --trip-time; "
        "repeatable")
    group.add_argument(
        "--trip-time", type=finite_number, default=None, metavar="S",
        help=f"time of the trips in s, in (0, t_end) (default {DEFAULT_TRIP_TIME})")


def _trips(args: argparse.Namespace, case: Case, imports: list[int] = ()
           ) -> tuple[GeneratorTrip, ...]:
    """``--trip-generator`` and ``--trip-import`` trips at ``--trip-time``, validated
    (``--trip-largest`` is resolved at the power flow, :meth:`SimulateRequest.largest`)."""
    refs = getattr(args, "trip_generator", None) or []
    largest = getattr(args, "trip_largest", None)
    t = getattr(args, "trip_time", None)
    if not (refs or imports or largest):
        if t is not None:
            raise CLIError("--trip-time", f"needs {' or '.join(TRIP_OPTIONS)}")
        return ()
    if args.no_event:
        given = [o for o, v in zip(TRIP_OPTIONS, (refs, largest, imports), strict=True) if v]
        raise CLIError("--no-event", f"not allowed with {given[0]}")
    t = DEFAULT_TRIP_TIME if t is None else t
    if not 0.0 < t < args.t_end:
        raise CLIError("--trip-time", f"{t} s must lie in (0, t_end = {args.t_end} s)")
    trips, seen = [], {}
    for bus, gen_id in refs:
        trip = GeneratorTrip(time=float(t), bus=bus, id=gen_id)
        try:
            k = trip.position(case)
        except EventError as exc:
            raise CLIError("--trip-generator", f"{trip.label()}: {exc}") from None
        if k in seen:
            raise CLIError("--trip-generator", f"{trip.label()} names the same generator as "
                           f"{seen[k]}")
        seen[k] = trip.label()
        trips.append(trip)
    for k in imports:
        g = case.generators[k]
        trips.append(ImportTrip(time=float(t), bus=g.bus, id=g.machine_id, mw=g.mbase))
    return tuple(trips)


def import_ref(text: str) -> tuple[int, float]:
    """argparse type of ``--trip-import``: ``"5:500"`` -> ``(5, 500.0)`` (bus, MW)."""
    bus_text, sep, mw_text = str(text).strip().partition(":")
    try:
        bus = int(bus_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected BUS:MW with an integer bus number, got "
                                          f"{text!r}") from None
    if not sep:
        raise argparse.ArgumentTypeError(f"expected BUS:MW (e.g. 5:500), got {text!r}")
    mw = finite_number(mw_text)
    if not mw > 0:
        raise argparse.ArgumentTypeError(f"MW must be > 0, got {text!r}")
    return bus, mw


def positive_count(text: str) -> int:
    """argparse type of ``--trip-largest``: an integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a number of units >= 1, got {text!r}")
    return n


def replace_choice(text: str):
    """argparse type of ``--replace``: all, synchronous, none or ``BUS[:ID],...``."""
    try:
        return parse_replace(text)
    except FleetError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("replace: ")) from None


def add_fleet_arguments(group) -> None:
    """``--replace``, ``--renewables`` and ``--controls`` (in the machines group)."""
    group.add_argument(
        "--replace", type=replace_choice, default=None, metavar="all|synchronous|none|BUS[:ID],...",
        help="which generators become GSC converters, each rated as the unit it replaces: "
        "all (default), synchronous (the units with a machine record; the others stay as they "
        "are modelled), none, or a comma-separated list of units; the units not replaced are "
        "synchronous machines where they have a machine record (DYR), else renewables "
        "(--renewables)")
    group.add_argument(
        "--renewables", default=None, choices=RENEWABLE_CHOICES,
        help="units without a machine record that are not replaced: constant-power (a static "
        "P + jQ injection, default) or gfl (grid-following converter)")
    group.add_argument(
        "--controls", default=None, choices=CONTROLS_CHOICES,
        help="controls of the synchronous machines: paper (DC1 exciter, PSS2, TG1 governor on "
        "every unit, typical values scaled by rating; the default with --replace) or from-dyr "
        "(the DYR's own ESDC1A/IEEEX1, TGOV1, IEEEST records where they exist, the paper's set "
        "elsewhere)")
def number_pair(text: str) -> tuple[float, float]:
    """argparse type of the ``--gc-*`` bands: ``"48,52"`` -> ``(48.0, 52.0)``, finite,
    positive, increasing."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH (e.g. 48,52), got {text!r}")
    lo, hi = (finite_number(p) for p in parts)
    if not 0 < lo < hi:
        raise argparse.ArgumentTypeError(f"expected 0 < LOW < HIGH, got {text!r}")
    return lo, hi


def bus_numbers(text: str) -> tuple[int, ...]:
    """argparse type of ``--monitor-buses`` / ``--monitor-units``: ``"1,5,9"``."""
    try:
        out = tuple(int(p) for p in str(text).split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected bus numbers separated by commas, got "
                                         f"{text!r}") from None
    if len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"a bus is named twice in {text!r}")
    return out


def positive_number(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = finite_number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def add_grid_code_arguments(group) -> None:
    """The grid-code bands (reported, not part of the verdict) and the monitored outputs."""
    group.add_argument("--gc-frequency-hz", type=number_pair, default=None, metavar="LO,HI",
                       help="frequency band of the centre-of-inertia frequency in Hz (default "
                       "the paper's 48,52 on 50 Hz scaled to the case's nominal frequency)")
    group.add_argument("--gc-voltage-kv", type=number_pair, default=PAPER_V_KV,
                       metavar="LO,HI", help="bus-voltage band in kV on --gc-voltage-nominal-kv"
                       ", applied to every bus in proportion to its nominal (default "
                       f"{PAPER_V_KV[0]:g},{PAPER_V_KV[1]:g})")
    group.add_argument("--gc-voltage-nominal-kv", type=positive_number,
                       default=PAPER_NOMINAL_KV, metavar="KV",
                       help=f"nominal of the --gc-voltage-kv band (default {PAPER_NOMINAL_KV:g})")
    group.add_argument("--gc-rocof-hz-s", type=positive_number, default=1.0, metavar="HZ_S",
                       help="RoCoF limit of the CoI frequency in Hz/s (default 1)")
    group.add_argument("--gc-rocof-window-s", type=positive_number, default=0.5, metavar="S",
                       help="RoCoF measurement window in s (default 0.5)")
    group.add_argument("--monitor-buses", type=bus_numbers, default=None, metavar="BUS,...",
                       help="buses whose voltage (kV) goes into the time series as v_kv_<bus> "
                       "(default one per area: its highest-kV bus, ties by generation)")
    group.add_argument("--monitor-units", type=bus_numbers, default=None, metavar="BUS,...",
                       help="generator buses whose P and Q go into the time series as "
                       "p_gen_<bus>, q_gen_<bus> (default every one up to "
                       "10 generator buses, else none)")


def _grid_code(args: argparse.Namespace) -> GridCode:
    try:
        return GridCode(
            frequency_hz=getattr(args, "gc_frequency_hz", None),
            voltage_kv=getattr(args, "gc_voltage_kv", PAPER_V_KV),
            voltage_nominal_kv=getattr(args, "gc_voltage_nominal_kv", PAPER_NOMINAL_KV),
            rocof_hz_s=getattr(args, "gc_rocof_hz_s", 1.0),
            rocof_window_s=getattr(args, "gc_rocof_window_s", 0.5),
        )
    except GridCodeError as exc:
        raise CLIError("--gc-" + str(exc).split(":")[0].replace("_", "-"), str(exc)) from None


def _bus_list(args: argparse.Namespace, case: Case, name: str) -> tuple[int, ...] | None:
    """``--monitor-buses`` / ``--monitor-units`` checked against the case."""
    buses = getattr(args, name, None)
    if buses is None:
        return None
    option = "--" + name.replace("_", "-")
    for bus in buses:
        if bus not in case.bus_numbers:
            raise CLIError(option, f"bus {bus} is not in case {case.name!r} "
                           f"({bus_choices(case.bus_numbers, bus)})")
    if name == "monitor_units":
        gen_buses = [g.bus for g in case.generators]
        for bus in buses:
            if bus not in gen_buses:
                raise CLIError(option, f"bus {bus} has no generator in case {case.name!r} "
                               f"({bus_choices(gen_buses, bus, 'generator buses')})")
    return buses


def _event(args: argparse.Namespace, case: Case) -> LoadStep | None:
    given = {key: getattr(args, f"step_{key}") for key in STEP_OPTIONS}
    if args.no_event:
        clash = [STEP_OPTIONS[k] for k, v in given.items() if v is not None]
        if clash:
            raise CLIError("--no-event", f"not allowed with {', '.join(clash)}")
        return None
    if all(v is None for v in given.values()):
        if (getattr(args, "trip_generator", None) or getattr(args, "trip_import", None)
                or getattr(args, "trip_largest", None)):
            return None  # the trip is the event
        if args.case != DEFAULT_CASE:
            raise CLIError("--case", f"case {case.name!r} needs an event: the default load "
                           f"step (bus {DEFAULT_STEP['bus']}, +{DEFAULT_STEP['p']} pu) belongs "
                           f"to the built-in {DEFAULT_CASE} study; give {EVENT_CHOICE}")
    elif given["bus"] is None and args.case != DEFAULT_CASE:
        raise CLIError("--step-bus", f"required with case {case.name!r} (the default bus "
                       f"{DEFAULT_STEP['bus']} belongs to the built-in {DEFAULT_CASE} study)")
    step = {k: DEFAULT_STEP[k] if v is None else v for k, v in given.items()}
    if step["bus"] not in case.bus_numbers:
        raise CLIError(
            "--step-bus",
            f"bus {step['bus']} is not in case {case.name!r} "
            f"({bus_choices(case.bus_numbers, step['bus'])})",
        )
    if not 0.0 < step["time"] < args.t_end:
        raise CLIError("--step-time", f"{step['time']} s must lie in (0, t_end = {args.t_end} s)")
    return LoadStep(
        time=float(step["time"]), bus=int(step["bus"]), p=float(step["p"]), q=float(step["q"])
    )


def run(args: argparse.Namespace, stdout: TextIO | None = None) -> int:
    """Execute ``gsc simulate``; returns the exit code (0 on success, also for an unstable
    verdict). Option errors raise :class:`CLIError`."""
    stdout = stdout or sys.stdout
    if args.format is not None and args.out is None:
        raise CLIError("--format", "only applies with --out DIR")
    request = build_request(args)
    notes = fleet_notes(request)
    if request.fleet is None:
        for note in _dynamics_notes(request):
            sys.stderr.write(f"gsc: warning: {note}\n")
    else:  # a mixed fleet on a large grid: the summary of the mapping, not a line per record
        mapped = len(_dynamics_notes(request))
        for note in notes:
            sys.stderr.write(f"gsc: note: {note}\n")
        if mapped:
            sys.stderr.write(f"gsc: note: {mapped} DYR mapping notes and warnings (see "
                             "--generators from-dyr without --replace for the list)\n")
    t0 = time.perf_counter()
    try:
        pf = solve_power_flow(request.case, PowerFlowOptions(q_limits=request.q_limits))
        largest = request.largest(pf.gen_p)
        result: RunResult = simulate(request.scenario(largest), pf=pf)
    except (CaseError, PowerFlowError) as exc:  # the case cannot be modelled or solved
        raise CLIError("--case", str(exc)) from None
    except FleetError as exc:  # e.g. --renewables gfl without the model
        option = str(exc).split(":", 1)[0]
        raise CLIError(f"--{option}", str(exc).split(":", 1)[1].strip()) from None
    except DynamicDataError as exc:  # the machine data do not fit the case or the options
        raise CLIError("--generators", str(exc)) from None
    total = time.perf_counter() - t0
    settings = request.settings()
    settings["trips"] += [{"bus": t.bus, "id": t.id, "time": t.time, "largest": True}
                          for t in largest]
    settings["notes"] = notes
    summary = summarise(result, settings, total)
    files: list[Path] = []
    if args.out is not None:
        from service.outputs import write_outputs  # matplotlib only when files are wanted

        files = write_outputs(result, summary, Path(args.out), args.format or "csv")
    if args.json:
        stdout.write(to_json(summary) + "\n")
    else:
        stdout.write(render_text(summary))
        for path in files:
            stdout.write(f"wrote {path}\n")
    return 0
