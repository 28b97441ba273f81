"""``gsc study run``: the paper's four-scenario study (sm, vsm, vsm_coupled, dvsm) on one
grid after one event, with parameter matching; writes ``DIR/study.json`` and
``DIR/report.html`` (campaigns.study does the work)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from campaigns.study import StudyError, StudyOptions, run_study, write_study
from campaigns.study.setup import LOAD_MODELS, MATCH_CHOICES, RENEWABLES
from service.campaign_cmd import DEFAULT_DIR
from service.errors import CLIError
from service.filter_args import add_filter_arguments, filter_spec
from service.simulate_cmd import (
    bus_numbers,
    generator_ref,
    import_ref,
    positive_count,
    positive_number,
    positive_seconds,
)

DEFAULT_CASE = "activsg2000"


def match_choice(text: str) -> tuple[str, ...]:
    """argparse type of ``--match``: ``rocof``, ``steady-state``, both comma-separated, or
    ``none``."""
    parts = tuple(p.strip() for p in str(text).split(",") if p.strip())
    if parts == ("none",):
        return ()
    bad = [p for p in parts if p not in MATCH_CHOICES]
    if bad or not parts:
        raise argparse.ArgumentTypeError(f"expected {','.join(MATCH_CHOICES)} (either or "
                                         f"both) or none, got {text!r}")
    return tuple(dict.fromkeys(parts))


def add_study_parser(sub) -> None:
    study = sub.add_parser("study", help="the paper's four-scenario study on one grid",
                           description=__doc__.splitlines()[0])
    ssub = study.add_subparsers(dest="study_command", metavar="ACTION", required=True)
    run = ssub.add_parser(
        "run", help="run sm, vsm, vsm_coupled and dvsm after one event; write study.json and "
        "report.html", description="Run the four scenarios (synchronous base, VSM, coupled "
        "VSM, dual VSM) after the loss of the largest infeed (default) and write "
        "DIR/study.json and DIR/report.html.")
    g = run.add_argument_group("grid")
    g.add_argument("--case", default=DEFAULT_CASE,
                   help=f"built-in case name or a PSS/E RAW / MATPOWER file (default "
                   f"{DEFAULT_CASE})")
    g.add_argument("--dyr", default=None, metavar="PATH",
                   help="PSS/E DYR file with the machine records of --case PATH.raw")
    g.add_argument("--renewables", choices=RENEWABLES, default="gfl",
                   help="units without a machine record: gfl (default; grid-following "
                   "converters in voltage control) or constant-power (a static P + jQ; "
                   "ACTIVSg2000's synchronous base is then unstable, +10.08 1/s: the "
                   "renewables hold their voltage in the power flow but not in the dynamics)")
    g.add_argument("--load-model", choices=sorted(LOAD_MODELS), default="z",
                   help="loads in the dynamics: z (default; constant impedance, the usual "
                   "conversion for transient studies, ANDES's too), i (constant current) or p "
                   "(constant power, the paper's: ACTIVSg2000's sm base then loses voltage "
                   "stability after the largest unit trips, docs/study.md)")
    add_filter_arguments(g, default="per-unit")
    e = run.add_argument_group("event (default: the loss of the largest infeed)")
    e.add_argument("--trip-largest", nargs="?", const=1, default=None, type=positive_count,
                   metavar="N", help="trip the N largest infeeds (default 1 unless "
                   "--trip-generator or --trip-import is given)")
    e.add_argument("--trip-generator", action="append", type=generator_ref, default=None,
                   metavar="BUS[:ID]", help="trip this generator; repeatable")
    e.add_argument("--trip-import", action="append", type=import_ref, default=None,
                   metavar="BUS:MW", help="an import of MW at BUS (constant-power injection "
                   "in the operating point) that trips; repeatable")
    e.add_argument("--trip-time", type=positive_seconds, default=1.0, metavar="S",
                   help="time of the trips in s (default 1)")
    m = run.add_argument_group("matching and the dVSM base")
    m.add_argument("--match", type=match_choice, default=MATCH_CHOICES,
                   metavar="rocof,steady-state|none",
                   help="scale the converters' M, D, K so that the initial RoCoF and/or the "
                   "steady-state frequency and voltage match the sm base (default both)")
    m.add_argument("--match-t-end", type=positive_seconds, default=None, metavar="S",
                   help="end time of the steady-state probes (default --t-end)")
    m.add_argument("--dvsm-from", default=None, metavar="CAMPAIGN_ID",
                   help="dVSM base: the top configuration of this stored dvsm campaign "
                   "(default: the shipped result of the dvsm preset)")
    m.add_argument("--data-dir", default=DEFAULT_DIR, metavar="DIR",
                   help=f"campaign data directory of --dvsm-from (default {DEFAULT_DIR})")
    i = run.add_argument_group("integration and outputs")
    i.add_argument("--t-end", type=positive_seconds, default=20.0, metavar="S",
                   help="end time in s (default 20)")
    i.add_argument("--dt", type=positive_seconds, default=0.01, metavar="S",
                   help="time step in s (default 0.01)")
    i.add_argument("--monitor-buses", type=bus_numbers, default=None, metavar="BUS,...",
                   help="representative buses (default one per area)")
    i.add_argument("--units", type=bus_numbers, default=None, metavar="BUS,BUS",
                   help="generator buses whose P and Q the report shows (default the two "
                   "largest units left in service)")
    i.add_argument("--gc-rocof-window-s", type=positive_number, default=0.5, metavar="S",
                   help="RoCoF window of the grid code and of the matched initial RoCoF "
                   "(default 0.5)")
    i.add_argument("--out", required=True, metavar="DIR", help="output directory")
    i.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    run.set_defaults(handler=cmd_run)


def options(args: argparse.Namespace) -> StudyOptions:
    """The validated :class:`StudyOptions` of parsed arguments; raises :class:`CLIError`."""
    from simcore.gridcode import GridCode

    try:
        return StudyOptions(
            case=args.case, dyr=args.dyr, t_end=args.t_end, dt=args.dt,
            trip_time=args.trip_time, trip_largest=args.trip_largest,
            trip_generators=tuple(args.trip_generator or ()),
            trip_imports=tuple(args.trip_import or ()), match=tuple(args.match),
            match_t_end=args.match_t_end, dvsm_from=args.dvsm_from,
            data_dir=Path(args.data_dir), renewables=args.renewables,
            load_model=args.load_model, filter=filter_spec(args, default="per-unit"),
            monitor_buses=args.monitor_buses, named_units=args.units,
            grid_code=GridCode(rocof_window_s=args.gc_rocof_window_s))
    except StudyError as exc:
        raise _cli_error(exc) from None


def _cli_error(exc: StudyError) -> CLIError:
    option, sep, message = str(exc).partition(": ")
    return CLIError(option, message) if sep and option.startswith("--") else CLIError(None,
                                                                                    str(exc))


def cmd_run(args: argparse.Namespace) -> int:
    opt = options(args)
    log = None if args.quiet else (lambda msg: sys.stderr.write(f"gsc: {msg}\n"))
    t0 = time.perf_counter()
    try:
        result = run_study(opt, log=log)
    except StudyError as exc:
        raise _cli_error(exc) from None
    try:
        files = write_study(result, Path(args.out))
    except OSError as exc:
        raise CLIError("--out", f"cannot write {args.out}: {exc.strerror or exc}") from None
    s = result.summary
    print(f"{s['case']}: {s['words']['event']}")
    print(f"{'scenario':<12} {'verdict':<24} {'mu_ts':>11} {'CoI nadir Hz':>13} "
          f"{'RoCoF Hz/s':>11}")
    for name, sc in s["scenarios"].items():
        verdict = "stable" if sc["stable"] else f"unstable ({sc['failure_reason']})"
        print(f"{name:<12} {verdict:<24} {_num(sc['mu']['mu_ts']):>11} "
              f"{_num(sc['coi']['nadir_hz']):>13} {_num(sc['coi']['rocof_hz_s']):>11}")
    print(f"study wall time {time.perf_counter() - t0:.1f} s")
    for path in files:
        print(f"wrote {path}")
    return 0


def _num(v) -> str:
    return "n/a" if v is None or v != v else f"{v:.5g}"

