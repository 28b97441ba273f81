"""Benchmark: batched GSC realisations per second on one process (issue: simcore).

WSCC 9-bus, every generator a GSC converter, VSM preset with the paper's four parameters
(M22, D22, D11, K11) drawn log-uniform in [0.01, 100], the paper's +-0.5 pu P+Q step at bus 5
at t = 1 s, t_f = 20 s, h = 0.01 s, eigen check + simulation for every realisation.

Prints realisations/s for each batch size (B = 1: the first ``--single`` draws run one at a
time) with the default Newton back-end (the compiled kernel, simcore.compiled), the ratios to
B = 1 (measured in the same run, as the machines are noisy), a time profile by category for the
largest batch, the same batch with the numpy back-end (rate, ratio, profile, verdicts equal),
the rate with eigen screening (realisations failing criterion 2 or 3 skip the time domain;
verdicts identical), and whether the batched verdicts equal the single-realisation verdicts.

The compiled kernel's profile splits its time by its counts (iterations, matrices) times the
unit costs of its residual, solve, Jacobian and factorisation measured in the same run.

    python bench/bench_simulate.py [--sizes 1 256 1024] [--t-end 20] [--single 16] [--no-numpy]
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict
from typing import ClassVar

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: the figure is per process
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from simcore import compiled
from simcore.build import GSCSpec, build_system
from simcore.cases import load_case
from simcore.events import LoadStep
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions, TrapezoidIntegrator
from simcore.linsolve import DenseBatchedSolver
from simcore.run import Scenario, simulate
from simcore.system import DynamicSystem


def draw(B: int, seed: int = 7):
    """The paper's VSM sampling: M22, D22, D11, K11 log-uniform on [0.01, 100], random sign."""
    rng = np.random.default_rng(seed)
    base = get_gsc_preset("vsm").matrices()
    mats = {k: np.tile(v, (B, 3, 1, 1)) for k, v in base.items()}
    values = np.exp(rng.uniform(np.log(0.01), np.log(100.0), (B, 4)))
    for col, (m, i, j) in enumerate((("M", 1, 1), ("D", 1, 1), ("D", 0, 0), ("K", 0, 0))):
        mats[m][..., i, j] = values[:, col, None]
    sign = np.where(rng.random(B) < 0.5, 1.0, -1.0)
    return mats, sign


def scenario(mats, sign, t_end: float, dt: float, screen: bool = False,
             backend: str = "auto") -> Scenario:
    return Scenario(
        load_case("wscc9"), GSCSpec(mats["M"], mats["D"], mats["K"]), B=sign.size,
        events=(LoadStep(1.0, 5, 0.5, 0.5, sign=sign),),
        integrator=IntegratorOptions(t_end=t_end, dt=dt, backend=backend), screen_eigen=screen,
    )


class Profiler:
    """Wall time of the numerical kernels, by category (wraps the methods for this run)."""

    TARGETS: ClassVar[dict[str, tuple[type, str]]] = {
        "residuals": (DynamicSystem, "residual"),
        "jacobian": (DynamicSystem, "jacobian_dense"),
        "factorisation": (DenseBatchedSolver, "factorize"),
        "solves": (DenseBatchedSolver, "solve"),
    }

    def __init__(self):
        self.times: dict[str, float] = defaultdict(float)
        self._saved = {}

    def __enter__(self):
        for name, (cls, attr) in self.TARGETS.items():
            orig = getattr(cls, attr)
            self._saved[name] = (cls, attr, orig)
            setattr(cls, attr, self._wrap(name, orig))
        return self

    def _wrap(self, name, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.times[name] += time.perf_counter() - t0
        return timed

    def __exit__(self, *exc):
        for cls, attr, orig in self._saved.values():
            setattr(cls, attr, orig)


class KernelProfiler(Profiler):
    """The compiled kernel's wall time (one call per step), split afterwards by unit costs."""

    TARGETS: ClassVar[dict[str, tuple[type, str]]] = {
        "kernel": (TrapezoidIntegrator, "_newton_compiled"),
    }

    def split(self, stats, units: dict[str, float]) -> None:
        """Replace ``kernel`` by residuals/solves (per iteration) and Jacobian/factorisation
        (per matrix), scaled so that they add up to the measured kernel time."""
        total = self.times.pop("kernel")
        est = {"residuals": stats.newton_iterations * units["residual"],
               "solves": stats.newton_iterations * units["solve"],
               "jacobian": stats.jacobian_updates * units["jacobian"],
               "factorisation": stats.jacobian_updates * units["factorisation"]}
        scale = total / max(sum(est.values()), 1e-300)
        for name, sec in est.items():
            self.times[name] = sec * scale


def kernel_unit_costs(reps: int = 20000) -> dict[str, float]:
    """Seconds per call of the kernel's residual, solve, Jacobian and factorisation (with the
    inverse), on the bench's system at its initial point."""
    import numba

    mats, _ = draw(64)
    system = build_system(load_case("wscc9"), GSCSpec(mats["M"], mats["D"], mats["K"]), B=64)
    integ = TrapezoidIntegrator(system, IntegratorOptions())
    args, t_diag, alg = integ.kernel.args(), integ.mass.Tt, integ.mass.alg
    z = np.concatenate([system.x0, system.y0], axis=1)
    z += np.random.default_rng(0).normal(0.0, 1e-3, z.shape)  # off equilibrium: r != 0
    x0, fterm = z[:, : integ.nx].copy(), np.zeros((64, integ.nx))
    N = z.shape[1]

    @numba.njit
    def loop(kind, n, z, x0, fterm, args, td, alg):
        nx = args[0]
        r, fr, out = np.zeros(N), np.zeros(nx), np.zeros(N)
        J, X, piv = np.zeros((N, N)), np.zeros((N, N)), np.zeros(N, dtype=np.int64)
        scratch = compiled._scratch(args)
        work = scratch[0]
        compiled._refresh(0, z[0], 0.01, args, td, alg, J, piv, X, scratch)
        check = 0.0  # every result is used: nothing is optimised away
        for it in range(n):
            b = it % z.shape[0]
            if kind == 0:
                compiled._residual(b, z[b], x0[b], fterm[b], 0.01, args, td, alg, r, fr, work)
                check += r[it % N]
            elif kind == 1:
                compiled._matvec(X, r, out)
                check += out[it % N]
                r[it % N] += 1e-9 * out[(it + 1) % N]
            elif kind == 2:
                compiled._jacobian(b, z[b], args, J, *scratch)
                check += J[it % N, (it * 7) % N]
            else:
                compiled._refresh(b, z[b], 0.01, args, td, alg, J, piv, X, scratch)
                check += X[it % N, (it * 7) % N]
        return check

    costs = {}
    for kind, name in enumerate(("residual", "solve", "jacobian", "refresh")):
        loop(kind, 10, z, x0, fterm, args, t_diag, alg)
        t0 = time.perf_counter()
        loop(kind, reps, z, x0, fterm, args, t_diag, alg)
        costs[name] = (time.perf_counter() - t0) / reps
    costs["factorisation"] = max(costs.pop("refresh") - costs["jacobian"], 0.0)
    return costs


def run(B: int, t_end: float, dt: float, profile: bool = False, screen: bool = False,
        backend: str = "auto"):
    mats, sign = draw(B)
    sc = scenario(mats, sign, t_end, dt, screen, backend)
    kernel = backend != "numpy" and compiled.available()
    t0 = time.perf_counter()
    if profile:
        with (KernelProfiler() if kernel else Profiler()) as prof:
            res = simulate(sc, record=False)
    else:
        prof = None
        res = simulate(sc, record=False)
    wall = time.perf_counter() - t0
    if profile and kernel:  # after the clock: the unit-cost loops compile first
        prof.split(res.integration.stats, kernel_unit_costs())
    return res, wall, prof


def print_profile(prof, res, wall: float, label: str) -> None:
    prof.times["eigenvalues"] = res.wall_s["eigen"]
    rest = wall - sum(prof.times.values())
    print(f"  profile of {label} ({wall:.2f} s):")
    for name, sec in sorted(prof.times.items(), key=lambda kv: -kv[1]):
        print(f"    {name:14s} {sec:8.2f} s  {sec / wall:6.1%}")
    print(f"    {'bookkeeping':14s} {rest:8.2f} s  {rest / wall:6.1%}")


def run_singly(n: int, B_draw: int, t_end: float, dt: float):
    """The first ``n`` draws of the largest batch, one ``B = 1`` run each."""
    mats, sign = draw(B_draw)
    stable, wall = [], 0.0
    for b in range(n):
        one = {k: v[b : b + 1] for k, v in mats.items()}
        t0 = time.perf_counter()
        res = simulate(scenario(one, sign[b : b + 1], t_end, dt), record=False)
        wall += time.perf_counter() - t0
        stable.append(bool(res.verdict.stable[0]))
    return np.array(stable), wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 1024],
                    help="batch sizes (B = 1 is always measured, see --single)")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--single", type=int, default=16, help="draws run one at a time (B = 1)")
    ap.add_argument("--no-numpy", action="store_true",
                    help="skip the numpy back-end's run of the largest batch")
    args = ap.parse_args()
    sizes = sorted(b for b in args.sizes if b > 1)
    biggest = max(sizes)
    t0 = time.perf_counter()
    simulate(scenario(*draw(2), 1.05, args.dt), record=False)  # compiles or loads the kernel
    print(f"kernel {'compiled' if compiled.available() else 'unavailable (numpy back-end)'}: "
          f"first call {time.perf_counter() - t0:.2f} s (compilation or cache load)")
    single_stable, single_wall = run_singly(args.single, biggest, args.t_end, args.dt)
    rates = {1: args.single / single_wall}
    print(f"B =     1: {single_wall:8.2f} s for {args.single} draws  "
          f"{rates[1]:8.2f} realisations/s")
    for size in sizes:
        res, wall, prof = run(size, args.t_end, args.dt, profile=(size == biggest))
        rates[size] = size / wall
        tab = res.table()
        st = res.integration.stats
        print(f"B = {size:5d}: {wall:8.2f} s  {rates[size]:8.2f} realisations/s  "
              f"stable {tab.stable.mean():6.1%}  Newton it/step/real "
              f"{st.newton_iterations / max(st.steps, 1) / size:.2f}  "
              f"matrices {st.jacobian_updates}")
        if prof is not None:
            print_profile(prof, res, wall, f"B = {size}")
            big = tab
    for size in sizes:
        print(f"ratio B={size} / B=1: {rates[size] / rates[1]:.1f}x")
    if not args.no_numpy and compiled.available():
        res_n, wall_n, prof_n = run(biggest, args.t_end, args.dt, profile=True, backend="numpy")
        tab_n = res_n.table()
        same_n = int(np.sum(tab_n.stable.to_numpy() == big.stable.to_numpy()))
        print(f"B = {biggest:5d}, numpy back-end: {wall_n:8.2f} s  "
              f"{biggest / wall_n:8.2f} realisations/s  (compiled / numpy: "
              f"{rates[biggest] * wall_n / biggest:.2f}x; verdicts equal: {same_n}/{biggest})")
        print_profile(prof_n, res_n, wall_n, f"B = {biggest}, numpy back-end")
    res_s, wall_s, _ = run(biggest, args.t_end, args.dt, screen=True)
    same_screen = int(np.sum(res_s.verdict.stable == big.stable.to_numpy()))
    print(f"B = {biggest:5d} with eigen screening: {wall_s:8.2f} s  "
          f"{biggest / wall_s:8.2f} realisations/s  ({res_s.simulated.mean():.1%} simulated; "
          f"verdicts equal to the full run: {same_screen}/{biggest})")
    same = int(np.sum(single_stable == big.stable.to_numpy()[: args.single]))
    print(f"verdicts: {same}/{args.single} of the batched run equal the B = 1 runs")


if __name__ == "__main__":
    main()
