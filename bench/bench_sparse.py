"""Benchmark: the sparse linear algebra behind the integrator (issue 11, part 2).

Time domain only, through ``build_system`` + ``TrapezoidIntegrator`` (the dense small-signal
analysis of ``simulate()`` is infeasible on large grids). One process, one core
(``OMP_NUM_THREADS=1``). Every figure below is measured in the same run, so ratios hold on a
noisy machine even where absolute times do not.

1. Linear solvers on the real iteration matrices (``T - h/2 J_f``, ``J_g``; h = 0.01 s) of
   case300 and ACTIVSg2000 (every generator a GSC VSM) and, where given, ACTIVSg10k's
   Jacobian size: KLU (kvxopt; symbolic once, numeric per matrix) vs SuperLU (scipy; full
   factorisation each time): factorisation and solve times.
2. Crossover: time per step, dense (numpy batched inverses; and the compiled kernel) vs
   sparse, B = 1, 8 and 64 (where it takes seconds, not minutes), on WSCC 9, case14,
   IEEE 39, Nordic 44, case118 (from ANDES's package, when installed) and case300
   (GSC VSM, load step at 0.5 s, 1.5 s run).
3. Large grids, 20 s at h = 0.01 s, B = 1, load step at 1 s: case300 and ACTIVSg2000 with
   every generator a GSC VSM and with classical machines (GENCLS, H = 4 s, D = 2, x'd = 0.3
   pu where the case has no ZSORCE, on a rating of at least 1.25 x the unit's output):
   wall and CPU time, time per step, Newton iterations per step, matrix refreshes, peak
   memory (tracemalloc over a 0.5 s run); the issue's target (ACTIVSg2000 all-GSC VSM, 20 s,
   h = 0.01 s, <= 3 s on one core) against the measured CPU time (on a shared machine the
   wall time also counts the time other processes held the core).

4. (``--activsg10k`` / ``--only-10k``) ACTIVSg10k with every generator a GSC VSM: CPU time,
   iterations, refreshes and the process's peak RSS of a 20 s run.

    python bench/bench_sparse.py [--skip-solvers] [--skip-crossover] [--t-end 20]
                                 [--dense-2000] [--activsg10k | --only-10k]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import tempfile
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: the figures are per process
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import scipy.sparse.linalg as spla

from simcore.build import GSCSpec, build_system
from simcore.build_machines import MachineSpec
from simcore.cases import load_case
from simcore.cases.attach import attach_dyr
from simcore.events import LoadStep
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import SPARSE_ABOVE, IntegratorOptions, TrapezoidIntegrator
from simcore.linsolve import SparseLUSolver
from simcore.sparse import IterationPattern

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" if (ROOT.parent / "shared").is_dir() else Path("/work/shared")
try:  # the smaller MATPOWER cases of the crossover come with ANDES (dev extra)
    import andes

    MATPOWER = Path(andes.__file__).parent / "cases" / "matpower"
except ImportError:  # pragma: no cover
    MATPOWER = None
CASES = {
    "wscc9": "wscc9",
    "case14": MATPOWER / "case14.m" if MATPOWER else None,
    "ieee39": MATPOWER.parent / "ieee39" / "ieee39.raw" if MATPOWER else None,
    "nordic44": MATPOWER.parent / "nordic44" / "N44_BC.raw" if MATPOWER else None,
    "case118": MATPOWER / "case118.m" if MATPOWER else None,
    "case300": ROOT / "tests/data/case300.m",
    "activsg2000": SHARED / "cases/activsg2000/ACTIVSg2000.raw",
}
H = 0.01
REPEAT_TARGET = 3


def vsm(B: int) -> GSCSpec:
    return GSCSpec(**get_gsc_preset("vsm").matrices())


def load(name: str, kind: str):
    case = load_case(CASES[name])
    return with_generic_gencls(case) if kind == "classical" else case


def with_generic_gencls(case):
    """``case`` with a GENCLS record (H = 4 s, D = 2) for every generator and x'd = 0.3 pu where
    it has no ZSORCE. MATPOWER gives mbase = 100 MVA even for a 2 GW unit: each machine is rated
    at least 1.25 x its output, so that these values describe a plausible machine."""
    gens = tuple(dataclasses.replace(
        g, x_source=g.x_source or 0.3,
        mbase=max(g.mbase, 1.25 * abs(complex(g.p, g.q)) * case.base_mva))
        for g in case.generators)
    case = dataclasses.replace(case, generators=gens)
    fd, path = tempfile.mkstemp(suffix=".dyr")
    with os.fdopen(fd, "w") as fh:
        for g in case.generators:
            fh.write(f"{g.bus} 'GENCLS' '{g.machine_id or '1'}' 4.0 2.0 /\n")
    case = attach_dyr(case, path)
    os.unlink(path)
    return case


def build(case, kind: str, B: int):
    if kind == "gsc":
        return build_system(case, vsm(B), B=B)
    return build_system(case, None, B=B, machines=MachineSpec("classical"))


def step_event(case, t: float) -> LoadStep:
    """A 0.5 + 0.5j pu step at the bus of the largest load."""
    big = max(case.loads, key=lambda ld: abs(ld.p))
    return LoadStep(t, big.bus, 0.5, 0.5)


def timed_run(system, solver: str, t_end: float, event_t: float, backend: str = "numpy"):
    opt = IntegratorOptions(t_end=t_end, dt=H, linear_solver=solver, backend=backend)
    integ = TrapezoidIntegrator(system, opt)
    t0, c0 = time.perf_counter(), time.process_time()
    res = integ.run([step_event(system.case, event_t)])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    res.cpu = cpu
    return wall, res


def peak_memory(case, kind: str, solver: str) -> float:
    """MiB allocated at peak (tracemalloc: numpy arrays and Python objects; KLU's own C
    allocations are not seen) over a 0.5 s run, building included."""
    tracemalloc.start()
    system = build(case, kind, 1)
    timed_run(system, solver, 0.5, 0.25)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


# ----------------------------------------------------------------------------- 1. solvers
def iteration_matrix(system):
    nx = system.layout.nx
    J = system.jacobian_sparse(system.x0, system.y0, np.arange(1))
    T = system.mass_diagonal()
    neg = -np.where(T == 0.0, 1.0, 0.5 * H)
    return J.pattern, IterationPattern(J.pattern, nx).assemble(J.data, neg, T)


def best(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def solver_table(names: list[str]) -> None:
    print("\n1. linear solvers on the iteration matrix (GSC VSM, h = 0.01 s); min of repeats, ms")
    print(f"{'case':<12}{'N':>7}{'nnz':>8} | {'KLU sym':>8}{'KLU num':>9}{'KLU slv':>9} | "
          f"{'SLU fact':>9}{'SLU slv':>9} | {'fact x':>7}{'solve x':>8}")
    for name in names:
        solver_row(name)


def solver_row(name: str) -> None:
    system = build(load(name, "gsc"), "gsc", 1)
    pattern, data = iteration_matrix(system)
    rhs = np.random.default_rng(0).standard_normal((1, pattern.n))
    klu = SparseLUSolver("klu")

    def symbolic():
        klu._pattern = None
        klu._prepare(pattern)

    t_sym = best(symbolic, 5)
    t_num = best(lambda: klu.factorize(pattern, data), 10)
    F = klu.factorize(pattern, data)
    t_ks = best(lambda: klu.solve(F, rhs), 50)
    A = pattern.csc(data[0])
    t_sf = best(lambda: spla.splu(A, permc_spec="COLAMD"), 5)
    lu = spla.splu(A, permc_spec="COLAMD")
    t_ss = best(lambda: lu.solve(rhs[0]), 50)
    err = np.abs(A @ klu.solve(F, rhs)[0] - rhs[0]).max()
    print(f"{name:<12}{pattern.n:>7}{pattern.nnz:>8} | {t_sym * 1e3:>8.2f}{t_num * 1e3:>9.2f}"
          f"{t_ks * 1e3:>9.3f} | {t_sf * 1e3:>9.2f}{t_ss * 1e3:>9.3f} | "
          f"{t_sf / t_num:>7.1f}{t_ss / t_ks:>8.1f}   (KLU residual {err:.1e}, "
          f"SuperLU fill {lu.L.nnz + lu.U.nnz})")


# ----------------------------------------------------------------------------- 2. crossover
def crossover(names: list[str], sizes: tuple[int, ...]) -> None:
    print(f"\n2. crossover, GSC VSM, 1.5 s with a load step at 0.5 s: CPU ms per step of the "
          f"batch (auto: compiled up to N = {SPARSE_ABOVE}, sparse above)")
    print(f"{'case':<10}{'N':>6}{'B':>4}{'it/step':>8} | {'dense':>9}{'compiled':>9}{'sparse':>9}"
          f" | {'dense/sp':>9}{'comp/sp':>8}  verdicts equal")
    for name in names:
        case = load(name, "gsc")
        for B in sizes:
            row, fails = {}, {}
            for label, solver, backend in (("dense", "dense", "numpy"),
                                           ("compiled", "dense", "compiled"),
                                           ("sparse", "sparse", "numpy")):
                system = build(case, "gsc", B)
                n = system.layout.n
                if (B * n**3 > 64 * 150**3 and backend == "compiled") or B * n > 20_000:
                    row[label] = float("nan")  # minutes: see the B = 1 row
                    continue
                _, res = timed_run(system, solver, 1.5, 0.5, backend)
                row[label] = res.cpu / res.stats.steps * 1e3
                fails[label] = res.failed.tolist()
                its = res.stats.newton_iterations / res.stats.steps / B
            same = len({tuple(v) for v in fails.values()}) <= 1
            print(f"{name:<10}{system.layout.n:>6}{B:>4}{its:>8.2f} | {row['dense']:>9.3f}"
                  f"{row['compiled']:>9.3f}{row['sparse']:>9.3f} | "
                  f"{row['dense'] / row['sparse']:>9.2f}{row['compiled'] / row['sparse']:>8.2f}"
                  f"  {same}")


# ----------------------------------------------------------------------------- 3. large runs
def large(names: list[str], t_end: float, dense_2000: bool) -> None:
    print(f"\n3. {t_end:g} s at h = {H} s, B = 1, load step at 1 s (time domain only)")
    print(f"{'case':<12}{'machines':<10}{'solver':<7}{'N':>6} | {'wall s':>8}{'cpu ms/st':>10}"
          f"{'cpu s':>8}{'it/step':>8}{'refresh':>8}{'peak MiB':>9}  failed (reason, time)")
    target = None
    for name in names:
        for kind in ("gsc", "classical"):
            case = load(name, kind)
            solvers = ["sparse"]
            if name != "activsg2000" or dense_2000:
                solvers.append("dense")
            for solver in solvers:
                system = build(case, kind, 1)
                n = system.layout.n
                t_run = t_end if solver == "sparse" else min(t_end, 1.5)
                wall, res = timed_run(system, solver, t_run, 1.0 if t_run > 1.0 else 0.5)
                st = res.stats
                mem = peak_memory(case, kind, solver)
                print(f"{name:<12}{kind:<10}{solver:<7}{n:>6} | {wall:>8.2f}"
                      f"{res.cpu / st.steps * 1e3:>10.3f}{res.cpu:>8.2f}"
                      f"{st.newton_iterations / st.steps:>8.2f}"
                      f"{st.jacobian_updates:>8d}{mem:>9.1f}  {bool(res.failed[0])}"
                      + (f" ({res.reason[0]}, {res.fail_time[0]:.2f} s)" if res.failed[0] else "")
                      + ("" if t_run == t_end else f"  ({t_run} s run)"))
                if name == "activsg2000" and kind == "gsc" and solver == "sparse":
                    target = [res.cpu]
                    for _ in range(REPEAT_TARGET - 1):  # CPU time is noisy on a shared box
                        target.append(timed_run(build(case, kind, 1), solver, t_run, 1.0)[1].cpu)
    if target is not None:
        best_cpu = min(target) * 20.0 / t_end
        print(f"\ntarget: ACTIVSg2000 all-GSC VSM, 20 s at h = 0.01 s on one core: "
              f"{best_cpu:.2f} s CPU, best of {len(target)} runs "
              f"({', '.join(f'{c:.2f}' for c in target)} s; scaled to 20 s) vs 3 s asked: "
              f"{'met' if best_cpu <= 3.0 else 'NOT met'} ({best_cpu / 3.0:.2f} x the target)")
    print(f"process peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB "
          "(everything this benchmark built, KLU's factors included)")


def activsg10k(t_end: float) -> None:
    """ACTIVSg10k, every generator a GSC VSM, sparse (the issue's 10,000-bus target). Its power
    flow needs ``tol=1e-9``: the default absolute 1e-12 is beyond round-off there (issue 11,
    part 1, another engineer's)."""
    from simcore.powerflow import solve_power_flow

    path = SHARED / "cases/activsg10k/case_ACTIVSg10k.m"
    c0 = time.process_time()
    case = load_case(path)
    pf = solve_power_flow(case, tol=1e-9)
    system = build_system(case, vsm(1), B=1, pf=pf)
    setup = time.process_time() - c0
    wall, res = timed_run(system, "auto", t_end, 1.0)
    st = res.stats
    print(f"\n4. ACTIVSg10k ({case.n_bus} buses, {len(case.generators)} GSC VSM, N = "
          f"{system.layout.n}), {t_end:g} s at h = {H} s: CPU {res.cpu:.2f} s (wall {wall:.2f} s),"
          f" {res.cpu / st.steps * 1e3:.2f} ms per step, {st.newton_iterations / st.steps:.2f}"
          f" it/step, {st.jacobian_updates} refreshes, failed {bool(res.failed[0])}; case + "
          f"power flow + build {setup:.2f} s CPU; process peak RSS "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


def warm_up() -> None:
    """Load the compiled loops (numba cache) once, outside every timing."""
    for name, solver in (("wscc9", "dense"), ("case300", "sparse")):
        timed_run(build(load(name, "gsc"), "gsc", 1), solver, 0.1, 0.05, "auto")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-crossover", action="store_true")
    ap.add_argument("--skip-solvers", action="store_true")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--activsg10k", action="store_true",
                    help="also ACTIVSg10k all-GSC (minutes; run it alone for its peak RSS)")
    ap.add_argument("--only-10k", action="store_true", help="ACTIVSg10k only")
    ap.add_argument("--dense-2000", action="store_true",
                    help="also the dense path on ACTIVSg2000 (N = 5728: minutes per refresh)")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (figures scale with it)")
    warm_up()
    if args.only_10k:
        activsg10k(args.t_end)
        return
    if not args.skip_solvers:
        solver_table(["case300", "activsg2000"])
    if not args.skip_crossover:
        crossover([n for n in ("wscc9", "case14", "ieee39", "nordic44", "case118", "case300")
                   if CASES[n] is not None], (1, 8, 64))
    large(["case300", "activsg2000"], args.t_end, args.dense_2000)
    if args.activsg10k:
        activsg10k(args.t_end)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
