"""Small-signal analysis on public grids (``python bench/bench_eigs.py``), three ways, same run.

Per case: 32 random VSM draws (``M22, D22, D11, K11`` log-uniform over [0.01, 100], seed 11) and
time per realisation of

- ``dense``: the dense batched path (``analyse(method="dense")``, every mode);
- ``reduced``: the sparse method's default below ``DENSE_BELOW`` reduced coordinates: the sparse
  pencil, ``A`` formed from the sparse LU and its dense eig (every mode);
- ``search``: the sparse search forced (``DENSE_BELOW = 0``: covering discs, no dense eig), with
  its fallbacks (and why), discs and sparse solves per realisation;

and the largest relative difference of ``max Re``, ``max(-Re)``, ``max |Im|`` against the dense
path with the verdicts of criteria 2 and 3 compared. ``--activsg2000`` adds ACTIVSg2000 with
classical machines (the ANDES side-by-side case of ``validation/activsg2000_classical.py``) and
with every machine a GSC VSM (the ``vsm`` preset), ``--andes`` ANDES 2.0's EIG on the classical
one, ``--large-search`` / ``--large-dense`` the forced search and the dense path there.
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
         "case300": DATA / "case300.m"}


def _timed(system, method: str, search: bool, **kw):
    """``analyse`` and its wall time; ``search`` forces the sparse search."""
    import simcore.eigs_sparse as es

    saved = es.DENSE_BELOW
    es.DENSE_BELOW = 0 if search else saved
    try:
        t0 = time.perf_counter()
        res = analyse(system, method=method, **kw)
        return res, time.perf_counter() - t0
    finally:
        es.DENSE_BELOW = saved


def _diff(ref, res) -> float:
    """Largest relative difference of the criteria quantities over the realisations."""
    return max(float(np.max(np.abs(criteria_quantities(res.valid(b)) -
                                   criteria_quantities(ref.valid(b))) /
                            np.maximum(np.abs(criteria_quantities(ref.valid(b))), 1e-300)))
               for b in range(ref.eigenvalues.shape[0]))


def _same(ref, res) -> bool:
    return all(np.array_equal(a, b) for a, b in zip(eigen_criteria(ref.eigenvalues, 0.01),
                                                    eigen_criteria(res.eigenvalues, 0.01),
                                                    strict=True))


def compare(name: str, system, dense: bool, search: bool) -> dict:
    """One row: the three ways on ``system`` (``B`` realisations), per realisation."""
    B = system.B
    row = {"case": name, "N": system.layout.n, "B": B}
    red, t = _timed(system, "sparse", False, vectors=False)
    row["reduced_s"] = t / B
    ref = red
    if dense:
        ref, t = _timed(system, "dense", False)
        row["dense_s"] = t / B
        row["reduced_diff"] = _diff(ref, red)
    if search:
        sea, t = _timed(system, "sparse", True, vectors=False)
        logs = [lg for lg in sea.search if lg is not None]
        row.update(search_s=t / B, fallbacks=int(sea.fallback.sum()),
                   discs=float(np.mean([lg.shifts for lg in logs])) if logs else 0.0,
                   solves=float(np.mean([lg.solves for lg in logs])) if logs else 0.0,
                   search_diff=_diff(ref, sea), same_verdicts=_same(ref, sea))
        for b in np.nonzero(sea.fallback)[0]:
            print(f"  {name} draw {b}: fallback: {sea.fallback_reason[b]}", flush=True)
    return row


def run_case(name: str, draws: int, search: bool) -> dict:
    case = load_case(CASES[name])
    pf = solve_power_flow(case)
    system = build_system(case, vsm_draws(case, draws, seed=11), B=draws, pf=pf)
    return compare(name, system, dense=True, search=search)


def activsg2000(kind: str, andes: bool, dense: bool, search: bool) -> dict:
    """ACTIVSg2000 with classical machines (as the ANDES side by side) or all GSC VSM."""
    import tempfile

    from simcore.build import GSCSpec
    from simcore.build_machines import MachineSpec
    from simcore.cases import builtin_case_files
    from simcore.powerflow import PowerFlowOptions

    if kind == "gsc":
        from campaigns.presets import get_preset

        case = load_case("activsg2000")
        system = build_system(case, GSCSpec(**get_preset("vsm").matrices()),
                              pf=solve_power_flow(case))
        return compare("activsg2000-gsc", system, dense, search)
    from validation.activsg2000_classical import solved_voltages, write_classical_case
    from validation.andes_raw_check import with_andes_regularisation

    raw, dyr = builtin_case_files("activsg2000")
    raw_c, dyr_c = write_classical_case(raw, dyr, Path(tempfile.mkdtemp()), solved_voltages(raw))
    case = with_andes_regularisation(load_case(raw_c, dyr=dyr_c))
    pf = solve_power_flow(case, PowerFlowOptions(q_limits=False))
    system = build_system(case, None, pf=pf, machines=MachineSpec("classical"))
    row = compare("activsg2000-classical", system, dense, search)
    if andes:
        import andes as an

        an.config_logger(stream_level=40)
        ss = an.load(str(raw_c), addfile=str(dyr_c), no_output=True, default_config=True)
        ss.PFlow.run()
        ss.TDS.init()
        t0 = time.perf_counter()
        ss.EIG.run()
        row["andes_eig_s"] = time.perf_counter() - t0
        row["andes_over_reduced"] = row["andes_eig_s"] / row["reduced_s"]
        ours = analyse(system, method="sparse", vectors=False).valid(0)
        theirs = np.asarray(ss.EIG.mu)
        row["max_re_ours"], row["max_re_andes"] = float(ours.real.max()), float(theirs.real.max())
    return row


def _print(row: dict) -> None:
    print(", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                    for k, v in row.items()), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", nargs="*", default=["ieee39", "wecc179", "case300"])
    ap.add_argument("--draws", type=int, default=32)
    ap.add_argument("--no-search", action="store_true", help="skip the forced sparse search")
    ap.add_argument("--activsg2000", action="store_true", help="ACTIVSg2000 classical and GSC")
    ap.add_argument("--andes", action="store_true", help="ANDES's EIG on classical ACTIVSg2000")
    ap.add_argument("--large-dense", action="store_true", help="dense path on ACTIVSg2000")
    ap.add_argument("--large-search", action="store_true", help="forced search on ACTIVSg2000")
    args = ap.parse_args()
    for name in args.cases:
        _print(run_case(name, args.draws, search=not args.no_search))
    if args.activsg2000:
        for kind in ("classical", "gsc"):
            _print(activsg2000(kind, args.andes and kind == "classical", args.large_dense,
                               args.large_search))


if __name__ == "__main__":
    main()
