"""Peer comparison with ANDES: the trip of a classical machine.

The setting of ``validation/andes_classical.py`` (ANDES's own RAW file read by our RAW reader
and by ANDES, the GENCLS machines of ``tests/data/andes_<case>_gencls.dyr``, constant-power
loads, trapezoidal rule at a fixed 0.01 s, ANDES's 1e-8 pu branch regularisation on our side)
with another event: the generator at bus ``bus`` trips at t = 1 s (ANDES: ``Toggle`` on its
``GENCLS`` device; simcore: ``GeneratorTrip(1.0, bus)``). No governor: the remaining machines
take up the lost power through their damping ``D`` and inertia, so the frequency falls for the
whole run.

It prints the largest deviation of every bus voltage magnitude and of the speed of every
machine still in service (pu) over the run, and exits with 1 above ``--tol`` (default 1e-3 pu).
``--write`` stores ANDES's trajectories (every 0.1 s) in ``tests/data/andes_trip_<case>.json``,
the reference ``tests/simcore/test_andes_trip.py`` uses where ANDES is not installed.

The event: ieee14, the 35 MW unit at bus 8 (15.6 % of the load).

    python validation/andes_trip.py [--write] [--tol 1e-3]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simcore.build_machines import MachineSpec  # noqa: E402
from simcore.case import Case  # noqa: E402
from simcore.cases.attach import attach_dyr  # noqa: E402
from simcore.events import GeneratorTrip  # noqa: E402
from simcore.integrate import IntegratorOptions  # noqa: E402
from simcore.powerflow import PowerFlowOptions, solve_power_flow  # noqa: E402
from simcore.run import Scenario, simulate  # noqa: E402
from validation.andes_classical import DATA, KEEP_EVERY, dyr_path  # noqa: E402
from validation.andes_raw_check import with_andes_regularisation  # noqa: E402

TRIPS = {"ieee14": 8}  # case -> bus of the tripped generator
T_TRIP, T_END, DT = 1.0, 10.0, 0.01


def reference_path(name: str) -> Path:
    return DATA / f"andes_trip_{name}.json"


def simcore_run(case: Case, name: str, t_end: float = T_END) -> dict:
    """Our trajectories up to ``t_end`` (s): ``t``, ``v`` ``{bus: (T,)}``, ``omega``
    ``{bus: (T,)}`` of the machines left in service."""
    case = attach_dyr(with_andes_regularisation(case), dyr_path(name))
    bus = TRIPS[name]
    pf = solve_power_flow(case, PowerFlowOptions(q_limits=False))  # as ANDES's power flow
    result = simulate(Scenario(
        case=case, gsc=None, machines=MachineSpec("classical"), load_model="p",
        events=(GeneratorTrip(T_TRIP, bus),),
        integrator=IntegratorOptions(t_end=t_end, dt=DT)), pf=pf)
    if result.integration.failed[0]:
        raise RuntimeError(f"{name}: simcore run failed ({result.integration.reason[0]})")
    tr = result.trajectory
    return {
        "t": tr.t,
        "v": {b: tr.column(f"v_{b}")[0] for b in case.bus_numbers},
        "omega": {g.bus: tr.column(f"sm_{g.bus}.omega")[0] for g in case.generators
                  if g.bus != bus},
    }


def andes_run(raw: Path, name: str, t_end: float = T_END) -> dict:
    """ANDES's trajectories up to ``t_end`` (s), as :func:`simcore_run`."""
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(raw), addfile=str(dyr_path(name)), setup=False, no_output=True,
                    default_config=True)
    bus = TRIPS[name]
    gen_bus = [int(b) for b in ss.GENCLS.bus.v]
    dev = ss.GENCLS.idx.v[gen_bus.index(bus)]
    ss.add("Toggle", {"model": "GENCLS", "dev": dev, "t": T_TRIP})
    ss.setup()
    for key, value in (("pq2z", 0), ("p2p", 1.0), ("p2i", 0.0), ("p2z", 0.0), ("q2q", 1.0),
                       ("q2i", 0.0), ("q2z", 0.0)):
        setattr(ss.PQ.config, key, value)
    ss.PFlow.config.tol = 1e-12
    ss.PFlow.run()
    cfg = ss.TDS.config
    cfg.tf, cfg.tstep, cfg.fixt, cfg.shrinkt, cfg.tol = t_end, DT, 1, 0, 1e-10
    cfg.criteria = 0  # else ANDES stops once the tripped rotor's angle drifts 180 deg away
    ss.TDS.run()
    ts = ss.dae.ts
    t = np.asarray(ts.t)
    buses = [int(b) for b in ss.Bus.idx.v]
    v = {b: np.asarray(ts.y[:, ss.Bus.v.a[k]]) for k, b in enumerate(buses)}
    omega = {b: np.asarray(ts.x[:, ss.GENCLS.omega.a[k]]) for k, b in enumerate(gen_bus)
             if b != bus}
    return {"t": t, "v": v, "omega": omega}


def max_deviation(ours: dict, ref: dict) -> dict[str, float]:
    """:func:`validation.andes_classical.max_deviation` at the trip time."""
    from validation import andes_classical

    saved = andes_classical.T_STEP
    andes_classical.T_STEP = T_TRIP
    try:
        return andes_classical.max_deviation(ours, ref)
    finally:
        andes_classical.T_STEP = saved


def main(argv: list[str] | None = None) -> int:
    from simcore.cases.psse_raw import read_raw
    from validation.andes_raw_check import andes_case_path

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="store ANDES's trajectories")
    parser.add_argument("--tol", type=float, default=1e-3, help="pu (default 1e-3)")
    args = parser.parse_args(argv)
    worst = 0.0
    for name in TRIPS:
        raw = andes_case_path(name)
        ref = andes_run(raw, name)
        dev = max_deviation(simcore_run(read_raw(raw), name), ref)
        worst = max(worst, *dev.values())
        print(f"{name}: trip at bus {TRIPS[name]}: max |dv| = {dev['v']:.3e} pu, "
              f"max |d omega| = {dev['omega']:.3e} pu over {T_END:g} s "
              f"({len(ref['t'])} ANDES points)")
        if args.write:
            sel = slice(None, None, KEEP_EVERY)
            data = {
                "case": name, "andes_version": __import__("andes").__version__,
                "trip_bus": TRIPS[name], "t_trip": T_TRIP, "dt": DT,
                "t": ref["t"][sel].tolist(),
                "v": {str(b): s[sel].tolist() for b, s in ref["v"].items()},
                "omega": {str(b): s[sel].tolist() for b, s in ref["omega"].items()},
            }
            reference_path(name).write_text(json.dumps(data) + "\n")
            print(f"wrote {reference_path(name).relative_to(ROOT)}")
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
