"""Benchmark: simcore's power flow against ANDES 2.0's on the same file, in the same run.

Loads ACTIVSg2000 (the built-in case's PSS/E RAW file, 2000 buses) in both programs and times
the power flow alone (the file already read), ``--repeat`` rounds, each round running every
variant once in turn (so that the load of a shared machine hits them alike), the median kept:

- ANDES ``PFlow.run()`` with its defaults (no reactive limits, tolerance 1e-6 pu), with
  ``ss.reset()`` before each run so that every run starts from the file's voltages;
- simcore :func:`simcore.powerflow.solve_power_flow` with its defaults (reactive limits on,
  starting from the file's voltages and the stored machine outputs);
- simcore with ``q_limits=False`` (what ANDES solves);
- simcore with reactive limits from a flat start (every bus at 1 pu, 0 deg, every stored
  machine Q at 0: nothing known of the solution), for information.

Prints the times, the iteration counts and the ratios simcore / ANDES (below 1: simcore is
faster). Needs ANDES (``pip install '.[dev]'``).

    python bench/bench_powerflow.py [--repeat 9] [--case PATH.raw]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simcore.case import Case
from simcore.cases import builtin_case_path, load_case
from simcore.powerflow import PowerFlowOptions, solve_power_flow


def flat_start(case: Case) -> Case:
    """``case`` with nothing of its stored solution: buses at 1 pu, 0 deg; machine Q at 0."""
    return replace(case, buses=tuple(replace(b, vm=1.0, va_deg=0.0) for b in case.buses),
                   generators=tuple(replace(g, q=0.0) for g in case.generators))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--case", type=Path, default=None,
                        help="PSS/E RAW file (default: the built-in activsg2000)")
    args = parser.parse_args()
    path = args.case or builtin_case_path("activsg2000")

    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(path), no_output=True, default_config=True)
    case = load_case(path)
    flat = flat_start(case)

    def run_andes() -> int:
        ss.PFlow.run()
        if not ss.PFlow.converged:
            raise RuntimeError(f"ANDES power flow of {path} did not converge")
        return ss.PFlow.niter

    variants = {
        "ANDES PFlow.run (no Q limits, tol 1e-6)": run_andes,
        "simcore (Q limits on, default)": lambda: solve_power_flow(case).iterations,
        "simcore (q_limits=False)": lambda: solve_power_flow(
            case, PowerFlowOptions(q_limits=False)).iterations,
        "simcore (Q limits on, flat start)": lambda: solve_power_flow(flat).iterations,
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    iterations: dict[str, int] = {}
    for k in range(args.repeat):
        for name, fn in variants.items():
            if fn is run_andes and k:
                ss.reset()  # back to the file's state, outside the timing
            t0 = time.perf_counter()
            iterations[name] = fn()
            times[name].append(time.perf_counter() - t0)
    median = {name: statistics.median(t) for name, t in times.items()}
    andes_t = next(iter(median.values()))
    print(f"case: {path.name}, {case.n_bus} buses (median of {args.repeat} rounds)")
    for name, t in median.items():
        ratio = "" if name.startswith("ANDES") else f", simcore / ANDES = {t / andes_t:.2f}"
        print(f"{name:42s} {t * 1e3:8.1f} ms, {iterations[name]:2d} iterations{ratio}")


if __name__ == "__main__":
    main()
