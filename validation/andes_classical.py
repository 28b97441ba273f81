"""Peer comparison with ANDES: classical machines, a sustained constant-power load step.

For ANDES's own ``wscc9.raw`` and ``ieee14.raw`` (from the installed ``andes`` package,
``pip install '.[dev]'``), read by our RAW reader and by ANDES, with the classical machines of
``tests/data/andes_<case>_gencls.dyr`` (GENCLS: ``H``, ``D``; ``x'd`` = RAW ZSORCE) in both:

- loads constant power in both tools (ANDES: ``PQ.config`` ``p2p = q2q = 1``, ``pq2z = 0``;
  by default ANDES turns PQ loads into constant impedances in the time domain);
- the same event: a constant-power load ``STEP`` switched on at t = 1 s (ANDES: a ``PQ``
  device out of service in the power flow, ``Toggle`` at 1 s; simcore: ``LoadStep``);
- the same integration: trapezoidal rule, fixed step 0.01 s, 10 s;
- ANDES's one network modelling difference removed: it adds 1e-8 pu to every branch ``r`` and
  ``x`` (``validation/andes_raw_check.py``); we add the same.

It prints the largest deviation of every bus voltage magnitude and every machine speed (pu)
over the 10 s and exits with 1 above ``--tol`` (default 1e-3 pu). ``--write`` stores ANDES's
trajectories (every 0.1 s) in ``tests/data/andes_classical_<case>.json`` and the case as our
RAW reader reads it in ``tests/data/andes_<case>_case.json`` (simcore's case JSON layout):
the reference and the grid that ``tests/simcore/test_andes_classical.py`` uses without ANDES.

The event: wscc9 -0.3 - j0.1 pu at bus 5 (a load decrease: with the RAW file's ZSORCE
``x'd = 1`` pu on MBASE, any increase, even 0.05 pu, ends in a voltage collapse within about
1 s in both tools alike, ANDES stopping at 2.01 s, simcore at 2.07 s for 0.05 pu), ieee14
+0.2 + j0.1 pu at bus 9.

    python validation/andes_classical.py [--write] [--tol 1e-3]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simcore.build_machines import MachineSpec  # noqa: E402
from simcore.case import Case  # noqa: E402
from simcore.cases.attach import attach_dyr  # noqa: E402
from simcore.cases.psse_raw import read_raw  # noqa: E402
from simcore.events import LoadStep  # noqa: E402
from simcore.integrate import IntegratorOptions  # noqa: E402
from simcore.powerflow import PowerFlowOptions, solve_power_flow  # noqa: E402
from simcore.run import Scenario, simulate  # noqa: E402
from validation.andes_raw_check import andes_case_path, with_andes_regularisation  # noqa: E402

DATA = ROOT / "tests" / "data"
STEPS = {"wscc9": (5, -0.3, -0.1), "ieee14": (9, 0.2, 0.1)}  # bus, pu P, pu Q (system base)
T_STEP, T_END, DT = 1.0, 10.0, 0.01
KEEP_EVERY = 10  # reference points every 0.1 s


def dyr_path(name: str) -> Path:
    return DATA / f"andes_{name}_gencls.dyr"


def reference_path(name: str) -> Path:
    return DATA / f"andes_classical_{name}.json"


def case_path(name: str) -> Path:
    return DATA / f"andes_{name}_case.json"


def case_dict(case: Case) -> dict:
    """``case`` in the JSON layout of ``simcore/cases/*.json`` (what ``case_from_dict`` reads)."""
    groups = ("buses", "loads", "shunts", "generators", "branches")
    return {"name": case.name, "base_mva": case.base_mva, "f_hz": case.f_hz,
            **{g: [asdict(item) for item in getattr(case, g)] for g in groups}}


def simcore_run(case: Case, name: str) -> dict:
    """Our trajectories on ``case`` (as read from the RAW file): ``t``, ``v`` ``{bus: (T,)}``,
    ``omega`` ``{bus: (T,)}``."""
    case = attach_dyr(with_andes_regularisation(case), dyr_path(name))
    bus, p, q = STEPS[name]
    pf = solve_power_flow(case, PowerFlowOptions(q_limits=False))  # as ANDES's power flow
    result = simulate(Scenario(
        case=case, gsc=None, machines=MachineSpec("classical"), load_model="p",
        events=(LoadStep(T_STEP, bus, p, q),),
        integrator=IntegratorOptions(t_end=T_END, dt=DT)), pf=pf)
    if result.integration.failed[0]:
        raise RuntimeError(f"{name}: simcore run failed ({result.integration.reason[0]})")
    tr = result.trajectory
    return {
        "t": tr.t,
        "v": {b: tr.column(f"v_{b}")[0] for b in case.bus_numbers},
        "omega": {g.bus: tr.column(f"sm_{g.bus}.omega")[0] for g in case.generators},
    }


def andes_run(raw: Path, name: str) -> dict:
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(raw), addfile=str(dyr_path(name)), setup=False, no_output=True,
                    default_config=True)
    bus, p, q = STEPS[name]
    ss.add("PQ", {"idx": "STEP", "name": "STEP", "bus": bus, "p0": p, "q0": q, "u": 0})
    ss.add("Toggle", {"model": "PQ", "dev": "STEP", "t": T_STEP})
    ss.setup()
    for key, value in (("pq2z", 0), ("p2p", 1.0), ("p2i", 0.0), ("p2z", 0.0), ("q2q", 1.0),
                       ("q2i", 0.0), ("q2z", 0.0)):
        setattr(ss.PQ.config, key, value)
    ss.PFlow.config.tol = 1e-12
    ss.PFlow.run()
    cfg = ss.TDS.config
    cfg.tf, cfg.tstep, cfg.fixt, cfg.shrinkt, cfg.tol = T_END, DT, 1, 0, 1e-10
    ss.TDS.run()
    ts = ss.dae.ts
    t = np.asarray(ts.t)
    buses = [int(b) for b in ss.Bus.idx.v]
    v = {b: np.asarray(ts.y[:, ss.Bus.v.a[k]]) for k, b in enumerate(buses)}
    gen_bus = [int(b) for b in ss.GENCLS.bus.v]
    omega = {b: np.asarray(ts.x[:, ss.GENCLS.omega.a[k]]) for k, b in enumerate(gen_bus)}
    return {"t": t, "v": v, "omega": omega}


def max_deviation(ours: dict, ref: dict) -> dict[str, float]:
    """Largest ``|ours - ref|`` (pu) of the voltages and the speeds at the reference times.

    Ours is interpolated (linearly) on each side of the event apart: before it on the
    pre-event steps, after it on the post-event steps (the event is a jump of the algebraic
    variables; both tools record the two sides)."""
    t_ref = np.asarray(ref["t"], dtype=float)
    t_ours = np.asarray(ours["t"], dtype=float)
    jump = int(np.nonzero((np.diff(t_ours) == 0) & (np.abs(t_ours[:-1] - T_STEP) < 1e-9))[0][0])
    pre, post = slice(0, jump + 1), slice(jump + 1, None)  # jump: the "before" row at T_STEP
    before = t_ref <= T_STEP + 1e-9  # ANDES records t = T_STEP before the switch
    after = ~before
    out = {}
    for key in ("v", "omega"):
        worst = 0.0
        for b, series in ref[key].items():
            y = np.asarray(ours[key][int(b)])
            mine = np.empty_like(t_ref)
            mine[before] = np.interp(t_ref[before], t_ours[pre], y[pre])
            mine[after] = np.interp(t_ref[after], t_ours[post], y[post])
            worst = max(worst, float(np.max(np.abs(mine - np.asarray(series)))))
        out[key] = worst
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="store ANDES's trajectories")
    parser.add_argument("--tol", type=float, default=1e-3, help="pu (default 1e-3)")
    args = parser.parse_args(argv)
    worst = 0.0
    for name in STEPS:
        raw = andes_case_path(name)
        ref = andes_run(raw, name)
        case = read_raw(raw)
        dev = max_deviation(simcore_run(case, name), ref)
        worst = max(worst, *dev.values())
        print(f"{name}: max |dv| = {dev['v']:.3e} pu, max |d omega| = {dev['omega']:.3e} pu "
              f"over {T_END:g} s ({len(ref['t'])} ANDES points)")
        if args.write:
            sel = slice(None, None, KEEP_EVERY)
            data = {
                "case": name, "andes_version": __import__("andes").__version__,
                "step": dict(zip(("bus", "p", "q"), STEPS[name], strict=True)),
                "t_step": T_STEP, "dt": DT,
                "t": ref["t"][sel].tolist(),
                "v": {str(b): s[sel].tolist() for b, s in ref["v"].items()},
                "omega": {str(b): s[sel].tolist() for b, s in ref["omega"].items()},
            }
            reference_path(name).write_text(json.dumps(data) + "\n")
            case_path(name).write_text(json.dumps(case_dict(case), indent=1) + "\n")
            print(f"wrote {reference_path(name).relative_to(ROOT)}, "
                  f"{case_path(name).relative_to(ROOT)}")
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
