"""Sparse vs dense small-signal analysis on public grids (``python bench/bench_eigs.py``).

Per case: 32 random VSM draws (``M22, D22, D11, K11`` log-uniform over [0.01, 100], seed 11),
the dense method (all modes) and the sparse one (``simcore.eigs_sparse``), time per realisation,
their ratio, how many sparse realisations fell back to the dense eig of ``A``, and the largest
relative difference of ``max Re``, ``max(-Re)``, ``max |Im|`` with the verdicts of criteria 2
and 3 compared. ``--cases`` picks cases, ``--draws`` the number of draws; ``--andes`` adds
ANDES 2.0's EIG time on classical WECC 179 (ANDES's own GENCLS file), next to ours.
Run single-threaded BLAS (``OPENBLAS_NUM_THREADS=1``): on a shared 2-core machine the default
threading makes the dense timings meaningless.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from simcore.build import build_system
from simcore.cases import load_case
from simcore.criteria import eigen_criteria
from simcore.powerflow import solve_power_flow
from simcore.smallsignal import analyse
from tests.simcore.test_smallsignal_sparse import criteria_quantities, vsm_draws

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
CASES = {"ieee39": DATA / "ieee39.raw", "wecc179": DATA / "wecc179.raw",
         "case300": DATA / "case300.m",
         "activsg2000": Path("/work/shared/cases/activsg2000/ACTIVSg2000.raw")}


def run_case(name: str, draws: int, dense: bool) -> dict:
    case = load_case(CASES[name])
    pf = solve_power_flow(case)
    system = build_system(case, vsm_draws(case, draws, seed=11), B=draws, pf=pf)
    t0 = time.perf_counter()
    sp = analyse(system, method="sparse", vectors=False)
    t_sparse = (time.perf_counter() - t0) / draws
    row = {"case": name, "N": system.layout.n, "sparse_s": t_sparse,
           "fallback": int(sp.fallback.sum()), "modes": float(np.mean(sp.n_modes)),
           "modes_total": float(np.mean(sp.n_modes_total))}
    if dense:
        t0 = time.perf_counter()
        de = analyse(system, method="dense")
        row["dense_s"] = (time.perf_counter() - t0) / draws
        row["ratio"] = row["dense_s"] / t_sparse
        err = max(np.max(np.abs(criteria_quantities(sp.valid(b)) - criteria_quantities(de.valid(b)))
                         / np.maximum(np.abs(criteria_quantities(de.valid(b))), 1e-300))
                  for b in range(draws))
        same = all(np.array_equal(a, b) for a, b in zip(eigen_criteria(de.eigenvalues, 0.01),
                                                        eigen_criteria(sp.eigenvalues, 0.01),
                                                        strict=True))
        row.update(max_rel_diff=err, same_verdicts=same)
    return row


def classical_wecc(andes: bool) -> dict:
    """WECC 179 with ANDES's GENCLS data: our dense and sparse times and ANDES 2.0's EIG."""
    from simcore.build_machines import MachineSpec

    case = load_case(DATA / "wecc179.raw", dyr=DATA / "wecc179_gencls.dyr")
    system = build_system(case, None, pf=solve_power_flow(case),
                          machines=MachineSpec("from-data"))
    row = {"case": "wecc179-classical", "N": system.layout.n}
    for method in ("dense", "sparse"):
        t0 = time.perf_counter()
        res = analyse(system, method=method, vectors=False)
        row[f"{method}_s"] = time.perf_counter() - t0
        row[f"{method}_max_re"] = float(res.max_real[0])
    if andes:
        import andes as an

        an.config_logger(stream_level=40)
        ss = an.load(str(DATA / "wecc179.raw"), addfile=str(DATA / "wecc179_gencls.dyr"),
                     setup=True, no_output=True, default_config=True)
        ss.PFlow.run()
        t0 = time.perf_counter()
        ss.EIG.run()
        row["andes_eig_s"] = time.perf_counter() - t0
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", nargs="*", default=["ieee39", "wecc179", "case300"])
    ap.add_argument("--draws", type=int, default=32)
    ap.add_argument("--no-dense", action="store_true", help="sparse only (large grids)")
    ap.add_argument("--andes", action="store_true", help="ANDES's EIG on classical WECC 179")
    args = ap.parse_args()
    print(", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                    for k, v in classical_wecc(args.andes).items()), flush=True)
    for name in args.cases:
        row = run_case(name, args.draws, dense=not args.no_dense and name != "activsg2000")
        print(", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in row.items()), flush=True)


if __name__ == "__main__":
    main()
