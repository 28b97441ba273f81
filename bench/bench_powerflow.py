"""Benchmark: simcore's power flow against ANDES 2.0's on the same files, in the same run.

Two cases, each read by both programs before any timing; every round runs every variant once
in turn (so that the load of a shared machine hits them alike), ``--repeat`` rounds, the
median kept:

1. ACTIVSg2000 (the built-in case's PSS/E RAW file, 2000 buses):

   - ANDES ``PFlow.run()`` with its defaults (no reactive limits, tolerance 1e-6 pu), with
     ``ss.reset()`` before each run so that every run starts from the file's voltages;
   - simcore :func:`simcore.powerflow.solve_power_flow` with its defaults (reactive limits on,
     starting from the file's voltages and the stored machine outputs);
   - simcore with ``q_limits=False`` (what ANDES solves);
   - simcore with reactive limits from a flat start (every bus at 1 pu, 0 deg, every stored
     machine Q at 0: nothing known of the solution), for information.

2. ACTIVSg2000 with classical machines, the case of ``bench/bench_scale.py --andes``
   (:mod:`validation.activsg2000_classical`, with ANDES's branch regularisation): ANDES
   ``PFlow.run()`` on the RAW + DYR files it writes, simcore ``q_limits=False`` on a case
   object that has not been solved before (what ``bench_scale`` times: one solve of a freshly
   loaded case; the copy is made outside the timing) and again on the same object.

3. For information, the time to build that case object (``dataclasses.replace``: the
   validation of every element, which also makes the columns that ``Case.arrays`` reads).

Prints the times, the iteration counts and the ratios simcore / ANDES (below 1: simcore is
faster). With ``--baseline DIR`` (a checkout of another simcore, e.g. a git worktree of main)
the measurement runs in two child processes, one per code tree, alternately ``--rounds``
times each, each timing ANDES beside it; the report then gives both trees' times, the ratio
of this tree's to the baseline's, and whether their solutions are equal bit for bit (else the
largest difference). Needs ANDES (``pip install '.[dev]'``).

    python bench/bench_powerflow.py [--repeat 9] [--case PATH.raw] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def flat_start(case):
    """``case`` with nothing of its stored solution: buses at 1 pu, 0 deg; machine Q at 0."""
    return replace(case, buses=tuple(replace(b, vm=1.0, va_deg=0.0) for b in case.buses),
                   generators=tuple(replace(g, q=0.0) for g in case.generators))


def _andes_runner(raw: Path, dyr: Path | None) -> Callable[[bool], int]:
    """ANDES's ``PFlow.run`` on ``raw`` (+ ``dyr``); ``reset`` first restores the file's state
    (outside the timing: the caller times the returned function after calling it with
    ``reset`` only)."""
    import andes

    andes.config_logger(stream_level=40)
    kw = {"addfile": str(dyr)} if dyr else {}
    ss = andes.load(str(raw), no_output=True, default_config=True, **kw)
    state = {"ran": False}

    def run(reset: bool) -> int:
        if reset:
            if state["ran"]:
                ss.reset()
            return 0
        ss.PFlow.run()
        state["ran"] = True
        if not ss.PFlow.converged:
            raise RuntimeError(f"ANDES power flow of {raw} did not converge")
        return int(ss.PFlow.niter)

    return run


def measure(repeat: int, raw_path: Path | None) -> dict:
    """Times (s, median of ``repeat`` rounds), iterations and solutions of every variant, in
    the simcore that this process imports."""
    from simcore.cases import builtin_case_files, builtin_case_path, load_case
    from simcore.powerflow import PowerFlowOptions, solve_power_flow
    from validation.activsg2000_classical import solved_voltages, write_classical_case
    from validation.andes_raw_check import with_andes_regularisation

    path = raw_path or builtin_case_path("activsg2000")
    case = load_case(path)
    flat = flat_start(case)
    raw, dyr = builtin_case_files("activsg2000")
    raw_c, dyr_c = write_classical_case(raw, dyr, Path(tempfile.mkdtemp()),
                                        solved_voltages(raw))
    classical = with_andes_regularisation(load_case(raw_c, dyr=dyr_c))
    fresh = [replace(classical) for _ in range(repeat)]  # never solved: no cached arrays
    no_limits = PowerFlowOptions(q_limits=False)
    andes_raw, andes_classical = _andes_runner(path, None), _andes_runner(raw_c, dyr_c)
    solutions: dict[str, np.ndarray] = {}

    def ours(name: str, get_case: Callable, options=None) -> Callable[[bool], int]:
        def run(reset: bool) -> int:
            if reset:
                return 0
            pf = solve_power_flow(get_case(), options)
            solutions[name] = np.concatenate([pf.v, pf.theta, pf.gen_p, pf.gen_q])
            return pf.iterations
        return run

    variants = {
        "1. ANDES PFlow.run (no Q limits, tol 1e-6)": andes_raw,
        "1. simcore (Q limits on, default)": ours("default", lambda: case),
        "1. simcore (q_limits=False)": ours("no_limits", lambda: case, no_limits),
        "1. simcore (Q limits on, flat start)": ours("flat", lambda: flat),
        "2. ANDES PFlow.run, classical RAW + DYR": andes_classical,
        "2. simcore (q_limits=False), new case": ours("classical_new", fresh.pop, no_limits),
        "2. simcore (q_limits=False), again": ours("classical", lambda: classical, no_limits),
        "3. simcore Case construction (replace)": lambda reset: 0 if reset else
        len(replace(classical).buses) * 0,
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    iterations: dict[str, int] = {}
    for _ in range(repeat):
        for name, fn in variants.items():
            fn(True)
            t0 = time.perf_counter()
            iterations[name] = fn(False)
            times[name].append(time.perf_counter() - t0)
    return {"case": f"{path.name}, {case.n_bus} buses",
            "time": {name: statistics.median(t) for name, t in times.items()},
            "iterations": iterations,
            "solutions": {k: v.tolist() for k, v in solutions.items()}}


def report(result: dict, label: str = "simcore") -> None:
    """Times and ratios to the ANDES run of the same section."""
    print(f"case: {result['case']} ({label})")
    andes_t: dict[str, float] = {}
    for name, t in result["time"].items():
        section = name.split(".")[0]
        if "ANDES" in name:
            andes_t[section] = t
            ratio = ""
        elif section in andes_t:
            ratio = f", simcore / ANDES = {t / andes_t[section]:.2f}"
        else:
            ratio = ""
        print(f"  {name:44s} {t * 1e3:8.1f} ms, {result['iterations'][name]:2d} iterations{ratio}")


def _child(tree: Path, repeat: int, raw_path: Path | None) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--repeat", str(repeat),
               "--child-out", out.name]
        if raw_path:
            cmd += ["--case", str(raw_path)]
        subprocess.run(cmd, env=env, cwd=tree, check=True)
        return json.loads(Path(out.name).read_text())


def compare(ours: dict, base: dict, base_dir: Path, rounds: int) -> None:
    """Both trees' times (median over rounds), the ratio, and the solutions' agreement."""
    print(f"\nthis tree ({ROOT}) against the baseline ({base_dir}), {rounds} round(s) each, "
          f"alternating:")
    print(f"  {'variant':44s} {'this ms':>8s} {'base ms':>8s} {'this/base':>9s}")
    for name in ours[0]["time"]:
        mine = statistics.median(r["time"][name] for r in ours)
        theirs = statistics.median(r["time"][name] for r in base)
        print(f"  {name:44s} {mine * 1e3:8.1f} {theirs * 1e3:8.1f} {mine / theirs:9.2f}")
    for key, mine in ours[0]["solutions"].items():
        a, b = np.asarray(mine), np.asarray(base[0]["solutions"][key])
        same = a.shape == b.shape and np.array_equal(a, b)
        diff = "bit for bit equal" if same else f"max |diff| {np.max(np.abs(a - b)):.2e}"
        print(f"  solution {key:14s}: {diff}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--case", type=Path, default=None,
                        help="PSS/E RAW file (default: the built-in activsg2000)")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="another simcore checkout to run beside this one")
    parser.add_argument("--rounds", type=int, default=1, help="child runs per tree")
    parser.add_argument("--child-out", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if args.child_out:
        sys.path.insert(0, os.getcwd())
        args.child_out.write_text(json.dumps(measure(args.repeat, args.case)))
        return
    if args.baseline is None:
        sys.path.insert(0, str(ROOT))
        report(measure(args.repeat, args.case))
        return
    ours, base = [], []
    for _ in range(args.rounds):
        base.append(_child(args.baseline.resolve(), args.repeat, args.case))
        ours.append(_child(ROOT, args.repeat, args.case))
    report(ours[-1], "this tree")
    report(base[-1], "baseline")
    compare(ours, base, args.baseline, args.rounds)


if __name__ == "__main__":
    main()
