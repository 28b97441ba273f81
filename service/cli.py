"""The ``gsc`` command line: argument parsing and dispatch to the subcommands.

Every error is one line on stderr, ``gsc: error: ...``, naming the option at fault, and exit
code 2; never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

from service import simulate_cmd
from service.campaign_cmd import add_campaign_parser
from service.errors import CLIError
from service.filter_args import add_filter_arguments
from service.outputs import FORMATS
from service.serve_cmd import add_serve_parser
from service.study_cmd import add_study_parser
from service.tune_cmd import add_tune_parser
from service.version import version
from simcore.gsc_presets import GSC_PRESETS
from simcore.integrate import SPARSE_ABOVE
from simcore.models.loads import LOAD_MODELS

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block)."""

    def error(self, message: str) -> NoReturn:
        _report(message)
        raise SystemExit(EXIT_USAGE)


def _report(message: str) -> int:
    """Print ``gsc: error: <message>`` as one line; returns the exit code."""
    sys.stderr.write(f"gsc: error: {' '.join(str(message).split())}\n")
    return EXIT_USAGE


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gsc",
        description="Tune Generalized Swing Control (GSC) grid-forming "
        "converters: simulate a grid whose generators are GSC converters.",
    )
    parser.add_argument("--version", action="version", version=f"gsc {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    add_campaign_parser(sub)
    add_serve_parser(sub)
    add_tune_parser(sub)
    add_study_parser(sub)
    sim = sub.add_parser(
        "simulate",
        help="run one case and report verdict, criteria, eigenvalues and mu",
        description="Run one case: every generator becomes a GSC converter with the preset's "
        "M, D, K (pu on its own rating). Default: WSCC 9-bus, preset vsm, +0.5 pu P + 0.5 pu Q "
        "load step at bus 5 at t = 1 s, t_end = 20 s, dt = 0.01 s.",
    )
    add_simulate_arguments(sim)
    sim.set_defaults(handler=simulate_cmd.run)
    return parser


def add_simulate_arguments(p: argparse.ArgumentParser) -> None:
    sc = simulate_cmd
    step = sc.DEFAULT_STEP
    g = p.add_argument_group("grid and converters")
    g.add_argument(
        "--case",
        default=sc.DEFAULT_CASE,
        metavar="NAME_OR_PATH",
        help="built-in case name or path to a case file (.json); default %(default)s",
    )
    g.add_argument(
        "--preset",
        default=sc.DEFAULT_PRESET,
        choices=sorted(GSC_PRESETS),
        help="GSC parameter preset; default %(default)s",
    )
    g.add_argument(
        "--param",
        action="append",
        type=sc.parameter_assignment,
        metavar="NAME=VALUE",
        help="set matrix entry NAME (M11..K22, pu device base) "
        "for every converter; repeatable, e.g. --param M22=10 --param D12=0.5; a preset's "
        "tied entry follows its leader unless set too (vsm_coupled: D21 = D12)",
    )
    g.add_argument(
        "--dual",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="sigma ordering [p, q] (dual VSM); --no-dual forces [q, p]; default: the preset's",
    )
    g.add_argument(
        "--load-model",
        default="p",
        choices=sorted(LOAD_MODELS),
        help="loads as constant power (p), current (i) or impedance (z); default %(default)s",
    )
    add_filter_arguments(g, default="paper")
    g.add_argument(
        "--no-q-limits",
        dest="q_limits",
        action="store_false",
        help="power flow without generator reactive limits (by default a unit at its Q limit "
        "stops holding its voltage)",
    )
    m = p.add_argument_group("synchronous machines (instead of GSC converters)")
    m.add_argument(
        "--generators",
        default="gsc",
        choices=sc.GENERATOR_CHOICES,
        help="model of every generator: gsc (the paper's converters, default), classical, "
        "two-axis or sixth-order synchronous machines, or from-dyr (each machine as its DYR "
        "record says; needs --dyr)",
    )
    m.add_argument("--dyr", default=None, metavar="PATH",
                   help="PSS/E DYR file with the machines' dynamic data (GENCLS, GENROU, "
                   "GENSAL, ESDC1A/IEEEX1, TGOV1, IEEEST), for the case given by --case")
    m.add_argument("--exciter", default=None, choices=sc.EXCITER_CHOICES,
                   help="exciter of every machine: none (constant field voltage) or dc1 "
                   "(IEEE DC1); default none (from-dyr: where the DYR file has one)")
    m.add_argument("--governor", default=None, choices=sc.GOVERNOR_CHOICES,
                   help="turbine governor of every machine: none (constant mechanical "
                   "power) or tg1 (PSAT type 1); default none (from-dyr: as the DYR file)")
    m.add_argument("--pss", default=None, choices=sc.PSS_CHOICES,
                   help="power system stabiliser: none or pss2 (PSAT type 2, needs an "
                   "exciter); default none (from-dyr: as the DYR file)")
    sc.add_fleet_arguments(m)
    m.add_argument("--damping", type=sc.non_negative_number, default=None, metavar="D",
                   help="damping D of every machine, pu power per pu speed on the machine "
                   "base (default: the case's dynamic data, 0 for wscc9)")
    e = p.add_argument_group("contingency (a sustained load step and/or generator trips)")
    e.add_argument(
        "--step-bus",
        type=int,
        default=None,
        metavar="BUS",
        help=f"bus number of the load step (default {step['bus']})",
    )
    e.add_argument(
        "--step-p",
        type=sc.finite_number,
        default=None,
        metavar="P",
        help=f"active power step, pu system base (default {step['p']})",
    )
    e.add_argument(
        "--step-q",
        type=sc.finite_number,
        default=None,
        metavar="Q",
        help=f"reactive power step, pu system base (default {step['q']})",
    )
    e.add_argument(
        "--step-time",
        type=sc.finite_number,
        default=None,
        metavar="S",
        help=f"time of the step in s, in (0, t_end) (default {step['time']})",
    )
    e.add_argument(
        "--no-event",
        action="store_true",
        help="no contingency: the run stays at the operating point",
    )
    sc.add_trip_arguments(e)
    i = p.add_argument_group("integration")
    i.add_argument(
        "--t-end",
        type=sc.positive_seconds,
        default=20.0,
        metavar="S",
        help="end time in s; default %(default)s",
    )
    i.add_argument(
        "--dt",
        type=sc.positive_seconds,
        default=0.01,
        metavar="S",
        help="step size in s (the initial step with --adaptive); default %(default)s",
    )
    i.add_argument("--adaptive", action="store_true", help="adaptive step size")
    i.add_argument("--linear-solver", choices=("auto", "dense", "sparse"), default="auto",
                   help="Newton's linear algebra: dense batched, sparse LU per realisation, or "
                   f"auto (sparse above {SPARSE_ABOVE} variables); default %(default)s")
    i.add_argument("--modes", default="criteria", choices=sc.MODES_CHOICES,
                   help="small-signal modes: 'criteria' (the rightmost and fastest, sparse on "
                   "large grids) or 'all' (dense, every mode); default %(default)s")
    sc.add_grid_code_arguments(p.add_argument_group("grid-code checks and monitored outputs"))
    o = p.add_argument_group("output")
    o.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="write timeseries, summary.json and plot.png into DIR",
    )
    o.add_argument(
        "--format",
        default=None,
        choices=FORMATS,
        help="time-series file format with --out (default csv)",
    )
    o.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object on stdout instead of the text summary",
    )


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``gsc`` console script; returns the exit code."""
    try:
        args = build_parser().parse_args(argv)
        return args.handler(args)
    except SystemExit as exc:  # --help, --version and argument errors
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    except CLIError as exc:
        return _report(str(exc))
    except KeyboardInterrupt:
        sys.stderr.write("gsc: interrupted\n")
        return 130
    except Exception as exc:  # simulator errors (power flow, models): one line, no traceback
        return _report(f"{type(exc).__name__}: {exc}")


if __name__ == "__main__":
    sys.exit(main())
