"""Benchmark: simcore's power flow against ANDES 2.0's on the same file, in the same run.

Loads ACTIVSg2000 (the built-in case's PSS/E RAW file, 2000 buses) in both programs and times
the power flow alone (the file already read, ``--repeat`` runs each, the median kept):
simcore's :func:`simcore.powerflow.solve_power_flow` with its defaults (reactive limits on)
and with ``q_limits=False``, and ANDES's ``PFlow.run()`` with its defaults (no reactive
limits, tolerance 1e-6; ``ss.reset()`` between runs so that every run starts from the same
point). Prints the times, the iteration counts and the ratios simcore / ANDES (below 1: simcore
is faster). Needs ANDES (``pip install '.[dev]'``).

    python bench/bench_powerflow.py [--repeat 7] [--case PATH.raw]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simcore.cases import builtin_case_path, load_case
from simcore.powerflow import PowerFlowOptions, solve_power_flow


def time_simcore(path: Path, repeat: int, q_limits: bool) -> tuple[float, int]:
    case = load_case(path)
    options = PowerFlowOptions(q_limits=q_limits)
    times, iterations = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        pf = solve_power_flow(case, options)
        times.append(time.perf_counter() - t0)
        iterations = pf.iterations
    return statistics.median(times), iterations


def time_andes(path: Path, repeat: int) -> tuple[float, int]:
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(path), no_output=True, default_config=True)
    times, iterations = [], 0
    for k in range(repeat):
        if k:
            ss.reset()
        t0 = time.perf_counter()
        ss.PFlow.run()
        times.append(time.perf_counter() - t0)
        if not ss.PFlow.converged:
            raise RuntimeError(f"ANDES power flow of {path} did not converge")
        iterations = ss.PFlow.niter
    return statistics.median(times), iterations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--case", type=Path, default=None,
                        help="PSS/E RAW file (default: the built-in activsg2000)")
    args = parser.parse_args()
    path = args.case or builtin_case_path("activsg2000")
    andes_t, andes_it = time_andes(path, args.repeat)
    ours_t, ours_it = time_simcore(path, args.repeat, q_limits=True)
    free_t, free_it = time_simcore(path, args.repeat, q_limits=False)
    print(f"case: {path.name} (median of {args.repeat} runs each)")
    print(f"ANDES PFlow.run (no Q limits, tol 1e-6):  {andes_t * 1e3:8.1f} ms, "
          f"{andes_it} iterations")
    print(f"simcore (Q limits on, default):          {ours_t * 1e3:8.1f} ms, "
          f"{ours_it} iterations, ratio simcore / ANDES = {ours_t / andes_t:.2f}")
    print(f"simcore (q_limits=False):                {free_t * 1e3:8.1f} ms, "
          f"{free_it} iterations, ratio simcore / ANDES = {free_t / andes_t:.2f}")


if __name__ == "__main__":
    main()
