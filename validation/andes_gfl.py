"""Peer comparison with ANDES: one grid-following plant (REGC_A + REEC_A) on IEEE 14.

The setting of ``validation/andes_classical.py`` (ANDES's own ``ieee14.raw`` read by our RAW
reader and by ANDES, constant-power loads, trapezoidal rule at a fixed 0.01 s, ANDES's 1e-8 pu
branch regularisation on our side, the power flow without reactive limits) with the unit at bus
3 replaced by a grid-following plant: ANDES's ``REGCA1`` + ``REECA1`` (constant Q: ``PFFLAG =
VFLAG = QFLAG = PFLAG = 0``, Q priority) and simcore's :class:`~simcore.models.gfl_regca.GFLModel`
(``q_control="q"``, no PLL) with the same parameters (:data:`PARAMS`, the documented defaults
of :class:`~simcore.models.gfl_params.GFLParams`). The other units are the GENCLS machines of
``tests/data/andes_ieee14_gfl.dyr``. The event: the constant-power load step of
``validation/andes_classical.py`` (+0.2 + j0.1 pu at bus 9, t = 1 s), 10 s.

It prints the largest deviation of every bus voltage magnitude and of the plant's P and Q (pu
system base) and exits with 1 above ``--tol`` (default 1e-3 pu). ``--write`` stores ANDES's
trajectories (every 0.1 s) in ``tests/data/andes_gfl_ieee14.json``, the reference that
``tests/simcore/test_andes_gfl.py`` uses without ANDES.

    python validation/andes_gfl.py [--write] [--tol 1e-3]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simcore.build import build_system  # noqa: E402
from simcore.build_gfl import static_to_gfl  # noqa: E402
from simcore.build_machines import MachineSpec  # noqa: E402
from simcore.case import Case  # noqa: E402
from simcore.cases.attach import attach_dyr  # noqa: E402
from simcore.events import LoadStep  # noqa: E402
from simcore.integrate import IntegratorOptions, TrapezoidIntegrator  # noqa: E402
from simcore.models.gfl_params import GFLParams  # noqa: E402
from simcore.powerflow import PowerFlowOptions, solve_power_flow  # noqa: E402
from simcore.trajectory import TrajectoryRecorder  # noqa: E402
from validation.andes_classical import DATA, DT, KEEP_EVERY, STEPS, T_END, T_STEP  # noqa: E402
from validation.andes_raw_check import with_andes_regularisation  # noqa: E402

NAME = "ieee14"
PLANT_BUS = 3
# ANDES always applies the VDL1/VDL2 tables (min with Imax); flat tables at Imax are the same
# limit as ours without them (and avoid an initialisation mismatch ANDES reports with tables
# above Imax)
_FLAT = (GFLParams().i_max,) * 4
SCENARIOS = {  # constant Q, and local voltage control (PI, Kvi = 40); Q priority, no PLL
    "q": GFLParams(iq_points=_FLAT, ip_points=_FLAT),
    "v": GFLParams(q_control="v", iq_points=_FLAT, ip_points=_FLAT),
}
DYR = DATA / "andes_ieee14_gfl.dyr"


def reference_path(mode: str) -> Path:
    return DATA / f"andes_gfl_{NAME}_{mode}.json"


def andes_parameters(prm: GFLParams, v0: float) -> tuple[dict, dict]:
    """``REGCA1`` and ``REECA1`` parameters for ``prm`` (ANDES's names); ``v0`` the plant's
    power-flow voltage (ANDES's voltage reference ``Vref1``: with ``VFLAG = 0`` ANDES's PI input
    is ``Vref1 + Qref - vt`` with ``Qref = Vref1 - v0``, so ``Vref1 = v0`` gives ours,
    ``v0 - vt``)."""
    regc = {"Tg": prm.tg, "Rrpwr": prm.rrpwr, "Brkpt": prm.brkpt, "Zerox": prm.zerox,
            "Lvplsw": float(prm.lvplsw), "Lvpl1": prm.lvpl1, "Volim": prm.volim,
            "Lvpnt1": prm.lvpnt1, "Lvpnt0": prm.lvpnt0, "Iolim": prm.iolim,
            "Tfltr": prm.tfltr, "Khv": prm.khv, "Iqrmax": prm.iqrmax, "Iqrmin": prm.iqrmin}
    reec = {"PFFLAG": 0, "VFLAG": 0, "QFLAG": int(prm.q_control == "v"), "PFLAG": 0,
            "Vref1": v0,
            "PQFLAG": 0 if prm.pq_priority == "q" else 1,
            "Vdip": prm.v_dip, "Vup": prm.v_up, "Trv": prm.trv, "dbd1": prm.dbd1,
            "dbd2": prm.dbd2, "Kqv": prm.kqv, "Iqh1": prm.iqh1, "Iql1": prm.iql1,
            "Vref0": prm.v_ref0, "Tp": prm.tp, "QMax": prm.q_max, "QMin": prm.q_min,
            "Kvp": prm.kvp, "Kvi": prm.kvi, "Tiq": prm.tiq, "PMAX": prm.p_max,
            "PMIN": prm.p_min, "Imax": prm.i_max, "Tpord": prm.tpord}
    for k, (vq, iq, vp, ip) in enumerate(zip(prm.vq_points, prm.iq_points, prm.vp_points,
                                                 prm.ip_points, strict=True), start=1):
        reec.update({f"Vq{k}": vq, f"Iq{k}": iq, f"Vp{k}": vp, f"Ip{k}": ip})
    return regc, reec


def simcore_run(case: Case, mode: str, t_end: float = T_END) -> dict:
    """Our trajectories: ``t``, ``v`` ``{bus: (T,)}``, the plant's ``p`` and ``q`` (T,) pu
    system base."""
    case = attach_dyr(with_andes_regularisation(case), DYR)
    k = next(i for i, g in enumerate(case.generators) if g.bus == PLANT_BUS)
    pf = solve_power_flow(case, PowerFlowOptions(q_limits=False))  # as ANDES's power flow
    system = build_system(case, None, B=1, pf=pf, load_model="p",
                          machines=MachineSpec("classical"), static_generators=(k,))
    system = static_to_gfl(system, pf, SCENARIOS[mode])
    gfl = system.model("gfl")
    lay = system.layout
    n = lay.n
    rec = TrajectoryRecorder(np.arange(n), lay.state_names + lay.algeb_names,
                             system.angle_vector())
    bus, p, q = STEPS[NAME]
    result = TrapezoidIntegrator(system, IntegratorOptions(t_end=t_end, dt=DT)).run(
        events=[LoadStep(T_STEP, bus, p, q)], observers=[rec])
    if result.failed[0]:
        raise RuntimeError(f"simcore run failed ({result.reason[0]})")
    tr = rec.result()
    z = tr.values[0]
    s = gfl.injection(z[:, : lay.nx], z[:, lay.nx :], np.zeros(len(z), dtype=int))
    return {"t": tr.t, "v": {b: tr.column(f"v_{b}")[0] for b in case.bus_numbers},
            "p": s.real[:, 0], "q": s.imag[:, 0]}


def andes_run(raw: Path, mode: str, v0: float, t_end: float = T_END) -> dict:
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(raw), addfile=str(DYR), setup=False, no_output=True,
                    default_config=True)
    gen = next(idx for idx, b in zip(ss.PV.idx.v, ss.PV.bus.v, strict=True)
               if int(b) == PLANT_BUS)
    regc, reec = andes_parameters(SCENARIOS[mode], v0)
    ss.add("REGCA1", {"idx": "GFL", "bus": PLANT_BUS, "gen": gen, "Sn": 100.0, **regc})
    ss.add("REECA1", {"idx": "GFLC", "reg": "GFL", **reec})
    bus, p, q = STEPS[NAME]
    ss.add("PQ", {"idx": "STEP", "name": "STEP", "bus": bus, "p0": p, "q0": q, "u": 0})
    ss.add("Toggle", {"model": "PQ", "dev": "STEP", "t": T_STEP})
    ss.setup()
    for key, value in (("pq2z", 0), ("p2p", 1.0), ("p2i", 0.0), ("p2z", 0.0), ("q2q", 1.0),
                       ("q2i", 0.0), ("q2z", 0.0)):
        setattr(ss.PQ.config, key, value)
    ss.PFlow.config.tol = 1e-12
    ss.PFlow.run()
    cfg = ss.TDS.config
    cfg.tf, cfg.tstep, cfg.fixt, cfg.shrinkt, cfg.tol = t_end, DT, 1, 0, 1e-10
    ss.TDS.run()
    ts = ss.dae.ts
    buses = [int(b) for b in ss.Bus.idx.v]
    return {"t": np.asarray(ts.t),
            "v": {b: np.asarray(ts.y[:, ss.Bus.v.a[k]]) for k, b in enumerate(buses)},
            "p": np.asarray(ts.y[:, ss.REGCA1.Pe.a[0]]),
            "q": np.asarray(ts.y[:, ss.REGCA1.Qe.a[0]])}


def max_deviation(ours: dict, ref: dict) -> dict[str, float]:
    """Largest ``|ours - ref|`` (pu) of the voltages and of the plant's P and Q at the
    reference times (each side of the event interpolated apart, as in andes_classical)."""
    t_ref = np.asarray(ref["t"], dtype=float)
    t_ours = np.asarray(ours["t"], dtype=float)
    jump = int(np.nonzero((np.diff(t_ours) == 0) & (np.abs(t_ours[:-1] - T_STEP) < 1e-9))[0][0])
    pre, post = slice(0, jump + 1), slice(jump + 1, None)
    before = t_ref <= T_STEP + 1e-9
    after = ~before

    def interp(y):
        y = np.asarray(y)
        mine = np.empty_like(t_ref)
        mine[before] = np.interp(t_ref[before], t_ours[pre], y[pre])
        mine[after] = np.interp(t_ref[after], t_ours[post], y[post])
        return mine

    out = {"v": max(float(np.max(np.abs(interp(ours["v"][int(b)]) - np.asarray(s))))
                    for b, s in ref["v"].items())}
    for key in ("p", "q"):
        out[key] = float(np.max(np.abs(interp(ours[key]) - np.asarray(ref[key]))))
    return out


def main(argv: list[str] | None = None) -> int:
    from simcore.cases.psse_raw import read_raw
    from validation.andes_raw_check import andes_case_path

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="store ANDES's trajectories")
    parser.add_argument("--tol", type=float, default=1e-3, help="pu (default 1e-3)")
    args = parser.parse_args(argv)
    raw = andes_case_path(NAME)
    case = read_raw(raw)
    v0 = next(g.v_set for g in case.generators if g.bus == PLANT_BUS)
    worst = 0.0
    for mode in SCENARIOS:
        ref = andes_run(raw, mode, v0)
        dev = max_deviation(simcore_run(case, mode), ref)
        worst = max(worst, *dev.values())
        print(f"{NAME} ({mode}): max |dv| = {dev['v']:.3e} pu, max |dP| = {dev['p']:.3e} pu, "
              f"max |dQ| = {dev['q']:.3e} pu over {T_END:g} s ({len(ref['t'])} ANDES points); "
              f"ANDES ptp P = {np.ptp(ref['p']):.3e}, Q = {np.ptp(ref['q']):.3e}")
        if args.write:
            sel = slice(None, None, KEEP_EVERY)
            data = {"case": NAME, "mode": mode, "andes_version": __import__("andes").__version__,
                    "plant_bus": PLANT_BUS, "step": dict(zip(("bus", "p", "q"), STEPS[NAME],
                                                             strict=True)),
                    "t_step": T_STEP, "dt": DT, "t": ref["t"][sel].tolist(),
                    "v": {str(b): s[sel].tolist() for b, s in ref["v"].items()},
                    "p": ref["p"][sel].tolist(), "q": ref["q"][sel].tolist()}
            reference_path(mode).write_text(json.dumps(data) + "\n")
            print(f"wrote {reference_path(mode).relative_to(ROOT)}")
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
