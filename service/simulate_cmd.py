"""``gsc simulate``: parsed options -> validated request -> ``Scenario`` -> run -> outputs.

Every generator of the case becomes a GSC converter with the same ``M, D, K`` (pu on its own
rating), or with ``--generators`` a synchronous machine (classical, two-axis, sixth order) with
the exciter, governor and PSS chosen. The contingency is a sustained load step
(``--step-*``), the trip of one or more generators (``--trip-generator BUS[:ID]``, at
``--trip-time``), both, or none (``--no-event``). With the built-in ``wscc9`` and no event option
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

from campaigns.presets import PresetError, get_preset, parse_parameter, set_parameter
from service.errors import CLIError
from service.summary import render_text, summarise, to_json
from simcore.build import GSCSpec
from simcore.build_machines import EXCITERS, GOVERNORS, STABILISERS, MachineSpec
from simcore.buslist import bus_choices
from simcore.case import Case, CaseError
from simcore.cases import load_case
from simcore.events import EventError, GeneratorTrip, LoadStep, parse_generator
from simcore.gridcode import PAPER_NOMINAL_KV, PAPER_V_KV, GridCode, GridCodeError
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
    trips: tuple[GeneratorTrip, ...] = ()  # --trip-generator, at --trip-time
    grid_code: GridCode = field(default_factory=GridCode)  # --gc-*
    monitor_buses: tuple[int, ...] | None = None  # --monitor-buses
    monitor_units: tuple[int, ...] | None = None  # --monitor-units

    def scenario(self) -> Scenario:
        gsc = GSCSpec(M=self.M, D=self.D, K=self.K, dual=self.dual)
        events = ((self.event,) if self.event else ()) + self.trips
        return Scenario(
            case=self.case,
            gsc=None if self.machines is not None else gsc,
            events=events,
            integrator=self.integrator,
            load_model=self.load_model,
            machines=self.machines,
            modes=self.modes,
            grid_code=self.grid_code,
            monitor_buses=self.monitor_buses,
            monitor_units=self.monitor_units,
        )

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
            "trips": [{"bus": t.bus, "id": t.id, "time": t.time} for t in self.trips],
            "t_end": self.integrator.t_end,
            "dt": self.integrator.dt,
            "adaptive": self.integrator.adaptive,
            "linear_solver": self.integrator.linear_solver,
            "load_model": self.load_model,
            "generators": self.generators,
            "dyr": self.case.dynamics.file if self.case.dynamics is not None else None,
            "exciter": self.machines.exciter if self.machines else None,
            "governor": self.machines.governor if self.machines else None,
            "pss": self.machines.pss if self.machines else None,
            "damping": self.machines.damping if self.machines else None,
            "q_limits": self.q_limits,
            "modes": self.modes,
            "grid_code": {
                "frequency_hz": self.grid_code.frequency_band(self.case.f_hz),
                "voltage_kv": self.grid_code.voltage_kv,
                "voltage_nominal_kv": self.grid_code.voltage_nominal_kv,
                "rocof_hz_s": self.grid_code.rocof_hz_s,
                "rocof_window_s": self.grid_code.rocof_window_s,
            },
            "monitor_buses": self.monitor_buses,
            "monitor_units": self.monitor_units,
        }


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
    preset = get_preset(args.preset)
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
    machines = _machines(args, case)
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
        _trips(args, case),
        _grid_code(args),
        _bus_list(args, case, "monitor_buses"),
        _bus_list(args, case, "monitor_units"),
    )


def _machines(args: argparse.Namespace, case: Case) -> MachineSpec | None:
    """The synchronous-machine choice of ``--generators`` and its companions, validated."""
    generators = getattr(args, "generators", "gsc")
    chosen = {key: getattr(args, key, None) for key in MACHINE_OPTIONS}
    damping = getattr(args, "damping", None)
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
    try:
        return MachineSpec(model=model, exciter=exciter, governor=governor, pss=pss,
                           damping=damping)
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
        "--trip-time", type=finite_number, default=None, metavar="S",
        help=f"time of the trips in s, in (0, t_end) (default {DEFAULT_TRIP_TIME})")


def _trips(args: argparse.Namespace, case: Case) -> tuple[GeneratorTrip, ...]:
    refs = getattr(args, "trip_generator", None) or []
    t = getattr(args, "trip_time", None)
    if not refs:
        if t is not None:
            raise CLIError("--trip-time", "needs --trip-generator BUS[:ID]")
        return ()
    if args.no_event:
        raise CLIError("--no-event", "not allowed with --trip-generator")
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
    return tuple(trips)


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
        if getattr(args, "trip_generator", None):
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
    for note in _dynamics_notes(request):
        sys.stderr.write(f"gsc: warning: {note}\n")
    t0 = time.perf_counter()
    try:
        pf = solve_power_flow(request.case, PowerFlowOptions(q_limits=request.q_limits))
        result: RunResult = simulate(request.scenario(), pf=pf)
    except (CaseError, PowerFlowError) as exc:  # the case cannot be modelled or solved
        raise CLIError("--case", str(exc)) from None
    except DynamicDataError as exc:  # the machine data do not fit the case or the options
        raise CLIError("--generators", str(exc)) from None
    total = time.perf_counter() - t0
    summary = summarise(result, request.settings(), total)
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
