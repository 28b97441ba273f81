"""Power flow of ANDES's own PSS/E RAW files, read by simcore's RAW reader and by ANDES.

Loads ``wscc9.raw`` and ``ieee14.raw`` from the installed ``andes`` package (``pip install
'.[dev]'``) through :func:`simcore.cases.psse_raw.read_raw` and through ANDES, solves both
power flows (tolerance 1e-12 pu in both) and prints the largest bus voltage magnitude
deviation (pu) and angle deviation (degrees), twice: for the case as read, and with ANDES's
one modelling difference removed. ANDES's line model adds 1e-8 pu to every branch ``r`` and
``x`` (``yhk = 1/((r + 1e-8) + j(x + 1e-8))`` in ``andes/models/line/line.py``), which moves
the solution by about 1e-7; with the same 1e-8 added on our side the two agree to round-off.
With ``--write PATH`` it stores ANDES's bus voltages and angles as JSON, the reference that
``tests/simcore/test_import_raw.py`` checks without running ANDES. Exits with 1 if the
deviation with the difference removed exceeds ``--tol`` (default 1e-10; angles in radians).

    python validation/andes_raw_check.py [--write tests/data/andes_raw_pf.json] [--all]

``--all`` also compares every other RAW file ANDES ships (not stored, not part of the pass/fail
result); a file our reader refuses is listed with the reason.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simcore.case import Case, CaseError
from simcore.cases.psse_raw import read_raw
from simcore.powerflow import PowerFlowError, solve_power_flow

CASES = {"wscc9": "wscc9/wscc9.raw", "ieee14": "ieee14/ieee14.raw"}
ANDES_BRANCH_EPS = 1e-8  # pu added by ANDES to every branch r and x


def with_andes_regularisation(case: Case) -> Case:
    """``case`` with ANDES's 1e-8 pu added to every branch resistance and reactance."""
    return replace(case, branches=tuple(
        replace(br, r=br.r + ANDES_BRANCH_EPS, x=br.x + ANDES_BRANCH_EPS)
        for br in case.branches))


def andes_case_path(name: str) -> Path:
    import andes

    return Path(andes.__file__).parent / "cases" / CASES[name]


def andes_power_flow(path: Path) -> dict[str, list]:
    """Bus numbers, voltage magnitudes (pu) and angles (degrees) from ANDES's power flow."""
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(path), no_output=True, default_config=True)
    ss.PFlow.config.tol = 1e-12
    ss.PFlow.run()
    if not ss.PFlow.converged:
        raise RuntimeError(f"ANDES power flow of {path} did not converge")
    return {
        "bus": [int(b) for b in ss.Bus.idx.v],
        "v": [float(x) for x in ss.Bus.v.v],
        "theta_deg": [float(x) for x in np.rad2deg(ss.Bus.a.v)],
    }


def simcore_power_flow(path: Path, andes_eps: bool = False) -> dict[str, list]:
    """Our power flow of the RAW file at ``path`` (with ANDES's branch regularisation if
    ``andes_eps``)."""
    case = read_raw(path)
    pf = solve_power_flow(with_andes_regularisation(case) if andes_eps else case)
    return {"bus": pf.case.bus_numbers, "v": pf.v.tolist(),
            "theta_deg": np.rad2deg(pf.theta).tolist()}


def deviations(ours: dict[str, list], ref: dict[str, list]) -> tuple[float, float]:
    """Max |dV| (pu) and max |d theta| (degrees) over the buses of ``ref``, matched by number."""
    pos = {b: k for k, b in enumerate(ours["bus"])}
    if set(pos) != set(ref["bus"]):
        raise ValueError(f"bus sets differ: {sorted(pos)} vs {sorted(ref['bus'])}")
    idx = [pos[b] for b in ref["bus"]]
    dv = np.abs(np.asarray(ours["v"])[idx] - np.asarray(ref["v"]))
    da = np.abs(np.asarray(ours["theta_deg"])[idx] - np.asarray(ref["theta_deg"]))
    return float(dv.max()), float(da.max())


def compare_others() -> None:
    """Deviations for every other RAW file of the andes package (informative)."""
    import andes

    root = Path(andes.__file__).parent / "cases"
    known = {root / rel for rel in CASES.values()}
    for path in sorted(set(root.rglob("*.raw")) - known):
        label = path.relative_to(root)
        try:
            ours = simcore_power_flow(path, andes_eps=True)
        except (CaseError, PowerFlowError) as exc:
            print(f"{label}: not read by simcore: {exc}")
            continue
        try:
            ref = andes_power_flow(path)
        except RuntimeError as exc:
            print(f"{label}: {exc}")
            continue
        dv, da = deviations(ours, ref)
        dv0, da0 = deviations(simcore_power_flow(path), ref)
        print(f"{label}: {len(ref['bus'])} buses, as read {dv0:.1e} pu / {da0:.1e} deg, "
              f"with ANDES's 1e-8: {dv:.1e} pu / {da:.1e} deg")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", type=Path, help="store ANDES's results as JSON here")
    parser.add_argument("--tol", type=float, default=1e-10, help="pass/fail threshold")
    parser.add_argument("--all", action="store_true",
                        help="also compare every other RAW file that ANDES ships")
    args = parser.parse_args(argv)
    import andes

    reference: dict[str, object] = {"andes_version": andes.__version__, "pf_tol": 1e-12}
    worst = 0.0
    for name in CASES:
        path = andes_case_path(name)
        ref = andes_power_flow(path)
        dv, da = deviations(simcore_power_flow(path), ref)
        print(f"{name}: {len(ref['bus'])} buses, as read: max |dV| = {dv:.3e} pu, "
              f"max |d theta| = {da:.3e} deg")
        dv, da = deviations(simcore_power_flow(path, andes_eps=True), ref)
        worst = max(worst, dv, np.deg2rad(da))
        print(f"{name}: with ANDES's 1e-8 on branch r, x: max |dV| = {dv:.3e} pu, "
              f"max |d theta| = {da:.3e} deg")
        reference[name] = ref
    if args.all:
        compare_others()
    if args.write:
        args.write.write_text(json.dumps(reference, indent=1) + "\n")
        print(f"reference written to {args.write}")
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    raise SystemExit(main())
