"""Power flow of MATPOWER cases that ANDES ships (``case300.m``, ``GBnetwork.m``): simcore
against ANDES 2.0 on the same files, reactive limits off on both sides (ANDES's default).

Reads each file with :func:`simcore.cases.matpower.read_matpower` and with ANDES, solves both
power flows (ANDES at tolerance 1e-10 pu, simcore with ``PowerFlowOptions(q_limits=False)``),
aligns nothing (both keep the file's reference bus at its angle) and prints the largest bus
voltage magnitude (pu) and angle (degrees) deviation. With ``--write PATH`` it stores ANDES's
bus voltages and angles as JSON: the reference that ``tests/simcore/test_powerflow_cases.py``
checks without running ANDES. Exits with 1 if a deviation exceeds ``--tol`` (default 1e-6 pu;
angles in radians).

    python validation/andes_matpower_pf.py [--write tests/data/andes_matpower_pf.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simcore.cases.matpower import read_matpower
from simcore.powerflow import PowerFlowOptions, solve_power_flow

CASES = {"case300": "matpower/case300.m", "GBnetwork": "GBnetwork/GBnetwork.m"}


def andes_case_path(name: str) -> Path:
    import andes

    return Path(andes.__file__).parent / "cases" / CASES[name]


def andes_power_flow(path: Path) -> dict[str, list]:
    """Bus numbers, voltage magnitudes (pu) and angles (degrees) from ANDES's power flow."""
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(path), no_output=True, default_config=True)
    ss.PFlow.config.tol = 1e-10
    ss.PFlow.run()
    if not ss.PFlow.converged:
        raise RuntimeError(f"ANDES power flow of {path} did not converge")
    return {"bus": [int(b) for b in ss.Bus.idx.v], "v": [float(x) for x in ss.Bus.v.v],
            "theta_deg": [float(x) for x in np.rad2deg(ss.Bus.a.v)]}


def simcore_power_flow(path: Path) -> dict[str, list]:
    pf = solve_power_flow(read_matpower(path), PowerFlowOptions(q_limits=False))
    return {"bus": pf.case.bus_numbers, "v": pf.v.tolist(),
            "theta_deg": np.rad2deg(pf.theta).tolist(), "max_mismatch": pf.max_mismatch}


def deviations(ours: dict[str, list], ref: dict[str, list]) -> tuple[float, float]:
    """Max |dV| (pu) and max |d theta| (degrees) over the buses of ``ref``, matched by number."""
    pos = {b: k for k, b in enumerate(ours["bus"])}
    idx = [pos[b] for b in ref["bus"]]
    dv = np.abs(np.asarray(ours["v"])[idx] - np.asarray(ref["v"]))
    da = np.abs(np.asarray(ours["theta_deg"])[idx] - np.asarray(ref["theta_deg"]))
    return float(dv.max()), float(da.max())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", type=Path, help="store ANDES's results as JSON here")
    parser.add_argument("--tol", type=float, default=1e-6, help="pass/fail threshold")
    args = parser.parse_args(argv)
    refs, worst = {}, 0.0
    for name in CASES:
        path = andes_case_path(name)
        ref = andes_power_flow(path)
        ours = simcore_power_flow(path)
        dv, da = deviations(ours, ref)
        worst = max(worst, dv, np.deg2rad(da))
        print(f"{name}: {len(ref['bus'])} buses, simcore mismatch {ours['max_mismatch']:.1e} "
              f"pu; deviation from ANDES {dv:.2e} pu, {da:.2e} deg")
        refs[name] = ref
    if args.write:
        args.write.write_text(json.dumps(refs))
        print(f"wrote {args.write}")
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    raise SystemExit(main())
