"""Benchmark: one ACTIVSg2000 realisation with every generator a GSC VSM (issue 11, part 6).

The ``vsm`` preset's ``M, D, K`` on every generator bus, a load step of 1 % of the total load
at the bus of the largest load at t = 1 s, a 20 s run at h = 0.01 s (sparse linear solver,
chosen by size), the eigen check without participation factors: the work of one campaign
realisation. Prints the wall and CPU seconds of the eigen check and of the time domain (the
least of ``--repeat`` runs, each in its own process after a warm-up run), Newton iterations
and Jacobian refreshes.
Target (issue 11): eigen + time domain at most 3 s on one core.

``--baseline PATH`` runs the same with ``PYTHONPATH=PATH`` (another worktree, e.g. the
previous main) in the same run, alternating with this tree, prints the ratios and checks
that both trees give the same results: final variables, ``mu``, metrics, eigenvalues (paired
by assignment), the verdict and the Newton counts.

    python bench/bench_realisation.py [--t-end 20] [--repeat 3] [--baseline /work/main]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _scenario(t_end: float):
    from simcore.build import GSCSpec
    from simcore.cases import load_case
    from simcore.events import LoadStep
    from simcore.gsc_presets import get_gsc_preset
    from simcore.integrate import IntegratorOptions
    from simcore.powerflow import PowerFlowOptions, solve_power_flow
    from simcore.run import Scenario

    case = load_case("activsg2000")
    pf = solve_power_flow(case, PowerFlowOptions())
    big = max(case.loads, key=lambda ld: abs(ld.p))
    total = sum(ld.p for ld in case.loads)
    step = LoadStep(1.0, big.bus, 0.01 * total, 0.01 * total * big.q / big.p)
    gsc = GSCSpec(**get_gsc_preset("vsm").matrices())

    def make(t: float, events=(step,)):
        return Scenario(case=case, gsc=gsc, events=events, participation=False,
                        integrator=IntegratorOptions(t_end=t, dt=0.01))

    return make(t_end), make(0.05, ()), pf


def measure(t_end: float, repeat: int, out: str | None) -> dict:
    """Run in this process (the tree on ``sys.path``); ``out``: an .npz of the results."""
    import simcore.run as run
    from simcore.run import simulate

    cpu: dict[str, float] = {}

    def timed(name, fn):  # the CPU seconds of each phase (wall times are noisy when shared)
        def wrapper(*a, **k):
            c0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                cpu[name] = time.process_time() - c0
        return wrapper

    run.analyse = timed("eigen", run.analyse)
    integrator = run.TrapezoidIntegrator
    integrator.run = timed("time_domain", integrator.run)
    sc, warm, pf = _scenario(t_end)
    simulate(warm, record=False, pf=pf)  # JIT caches, imports
    best = None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        res = simulate(sc, record=False, pf=pf)
        cpu_s, wall = time.process_time() - c0, time.perf_counter() - w0
        row = {"wall": wall, "cpu": cpu_s, "eigen": res.wall_s["eigen"],
               "time_domain": res.wall_s["simulation"], "eigen_cpu": cpu["eigen"],
               "time_domain_cpu": cpu["time_domain"]}
        best = row if best is None else {k: min(v, row[k]) for k, v in best.items()}
    st = res.integration.stats
    best.update(steps=st.steps, newton=st.newton_iterations, refreshes=st.jacobian_updates,
                n=int(res.system.layout.n), stable=bool(res.verdict.stable[0]))
    if out:
        v = res.verdict
        np.savez(out, z=res.integration.z, mu=np.array([res.mu["total"][k][0] for k in
                                                          sorted(res.mu["total"])]),
                 metrics=np.array([res.metrics[k][0] for k in sorted(res.metrics)]),
                 verdict=np.array([getattr(v, c)[0] for c in
                                   ("cf_settled", "eig_stable", "eig_fast_ok", "sim_ok",
                                    "limits_ok", "stable")]),
                 eig=np.sort_complex(res.small_signal.eigenvalues[0]),
                 counts=np.array([st.steps, st.newton_iterations, st.jacobian_updates,
                                  st.residual_calls]))
    return best


def _run_tree(path: str, args, out: str) -> dict:
    """One measurement (a warm-up run, then one timed run) in a subprocess with the tree
    ``path`` on PYTHONPATH."""
    env = dict(os.environ, PYTHONPATH=path)
    cmd = [sys.executable, __file__, "--one", "--t-end", str(args.t_end), "--repeat", "1",
           "--save", out]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"{path}: the measurement failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _best(rows: list[dict]) -> dict:
    return {k: (min(r[k] for r in rows) if isinstance(v, float) else v)
            for k, v in rows[0].items()}


def _compare(a: str, b: str) -> list[str]:
    x, y = np.load(a), np.load(b)
    notes = []
    dz = float(np.max(np.abs(x["z"] - y["z"])))
    notes.append(f"max |z - z_base| = {dz:.3g} (final variables)")
    for key in ("mu", "metrics"):
        rel = np.max(np.abs(x[key] - y[key]) / np.maximum(np.abs(y[key]), 1e-300))
        notes.append(f"max relative difference of {key}: {rel:.3g}")
    from scipy.optimize import linear_sum_assignment

    cost = np.abs(x["eig"][:, None] - y["eig"][None, :])  # pair each mode with its nearest
    i, j = linear_sum_assignment(cost)
    deig = float(np.max(cost[i, j] / np.maximum(np.abs(y["eig"][j]), 1.0)))
    notes.append(f"max |lambda - lambda_base| / max(1, |lambda|) = {deig:.3g}")
    notes.append(f"verdicts equal: {bool(np.array_equal(x['verdict'], y['verdict']))}; "
                 f"counts (steps, Newton, refreshes, residuals) {x['counts'].tolist()} vs "
                 f"{y['counts'].tolist()}")
    return notes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", help="another tree, run in a subprocess for the ratios")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--save", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:  # a subprocess: the tree is on PYTHONPATH
        print(json.dumps(measure(args.t_end, args.repeat, args.save)))
        return
    sys.path.insert(0, str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        mine_npz, base_npz = str(Path(tmp, "mine.npz")), str(Path(tmp, "base.npz"))
        # the trees alternate, one process per measurement: a shared machine's load shifts
        # both alike
        mine_rows, base_rows = [], []
        for _ in range(args.repeat):
            if args.baseline:
                base_rows.append(_run_tree(args.baseline, args, base_npz))
            mine_rows.append(_run_tree(str(ROOT), args, mine_npz))
        mine = _best(mine_rows)
        base = _best(base_rows) if base_rows else None
        rows = [("this tree", mine)] + ([("baseline", base)] if base else [])
        print(f"ACTIVSg2000, every generator a GSC VSM, N = {mine['n']} variables, "
              f"{args.t_end:g} s at h = 0.01 s, {args.repeat} runs each (one core)")
        print("wall s (CPU s), each the least over the repeats; 'simulate': the whole call "
              "(setup and results too)")
        print(f"{'tree':<10} {'eigen':>14} {'time domain':>14} {'total':>14} "
              f"{'simulate':>14} {'ms/step':>8} {'Newton':>7} {'refresh':>8} stable")
        for name, r in rows:
            tot, tot_c = r["eigen"] + r["time_domain"], r["eigen_cpu"] + r["time_domain_cpu"]
            print(f"{name:<10} {r['eigen']:6.3f} ({r['eigen_cpu']:5.3f}) "
                  f"{r['time_domain']:6.3f} ({r['time_domain_cpu']:5.3f}) "
                  f"{tot:6.3f} ({tot_c:5.3f}) {r['wall']:6.3f} ({r['cpu']:5.3f}) "
                  f"{1e3 * r['time_domain'] / r['steps']:8.3f} "
                  f"{r['newton']:7d} {r['refreshes']:8d} {r['stable']}")
        if base:
            for key in ("eigen", "time_domain"):
                print(f"ratio {key}: wall {mine[key] / base[key]:.3f}, CPU "
                      f"{mine[key + '_cpu'] / base[key + '_cpu']:.3f} (this tree / baseline)")
            tot = [r["eigen"] + r["time_domain"] for r in (mine, base)]
            tot_c = [r["eigen_cpu"] + r["time_domain_cpu"] for r in (mine, base)]
            print(f"ratio total: wall {tot[0] / tot[1]:.3f}, CPU {tot_c[0] / tot_c[1]:.3f}")
            for line in _compare(mine_npz, base_npz):
                print(line)


if __name__ == "__main__":
    main()
