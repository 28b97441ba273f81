"""The grid-following converter's numba kernel (simcore.models.gfl_regca) against the numpy
equations it replaced (forward-mode ``_D`` arrays, read from git revision ``--rev``).

wscc9 with classical machines at buses 1, 2 and a converter at bus 3, constant-impedance
loads, every combination of: ``limits_active``, ``q_control`` (``q``, ``pf``, ``v``), PLL,
Q / P priority, VDL tables, droop ``kc``, LVPL on and off, and (for a subset) every lag
algebraic; ``i_max = 1`` so the current limit binds. Each set has 8 realisations on different
branches: a dip (freeze, Iqinj, LVG, LVPL), a high voltage (HVG, dip above ``v_up``), the
current limit, the voltage floor, ``pord`` above ``p_max`` with ``Iolim``, a dip on a VDL
slope, a large random perturbation, a PLL angle offset. Compares ``f``, ``g``, the dense
Jacobian and the injection; exits with 1 when the largest relative difference
(``|a - b| / max(1, |b|)``) exceeds ``--tol`` (default 1e-12).

    PYTHONPATH=. python validation/gfl_kernel_baseline.py [--rev dee584a] [--tol 1e-12]
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from bench.bench_gfl import BASELINE_REV, baseline_class, with_baseline
from simcore.build import build_system
from simcore.build_gfl import static_to_gfl
from simcore.build_machines import MachineSpec
from simcore.cases import load_case
from simcore.models.gfl_params import GFLParams
from simcore.powerflow import solve_power_flow

B = 8
TABLES = dict(vq_points=(0.2, 0.4, 0.8, 1.0), iq_points=(0.2, 0.5, 0.9, 1.2),
              vp_points=(0.2, 0.4, 0.8, 1.0), ip_points=(0.2, 0.5, 0.9, 1.2))
LAGS0 = dict(trv=0.0, tpord=0.0, tiq=0.0, tp=0.0, tfltr=0.0)


def _states(system, x, y, rng, pll: bool) -> None:
    gfl = system.model("gfl")
    vcol = system.layout.n_bus + gfl.bus_pos[0]

    def put(b, **kw):
        for k, val in kw.items():
            if k == "v":
                y[b, vcol] = val
            else:
                x[b, gfl.col(k)[0]] = val

    put(0, v=0.6, vt=0.62, vl=0.6, ip=0.9)  # dip, LVG, LVPL
    put(1, v=1.35, vt=1.3, vl=1.3)  # high voltage: HVG, dip (v > v_up)
    put(2, xv=1.5, pord=0.8, s4=1.5)  # Iqcmd on the current limit
    put(3, v=0.005, vt=0.3, vl=0.3, ip=0.5)  # below V_FLOOR
    put(4, pord=2.5, iq=-3.0, v=1.6)  # pord above p_max, Iolim
    put(5, vt=0.5, v=0.85, s4=-1.2, xv=-1.5)  # dip on a VDL slope, negative limits
    x[6] += 0.2 * rng.normal(size=x.shape[1])  # a large random perturbation
    y[6] += 0.1 * rng.normal(size=y.shape[1])
    if pll:
        put(7, th=x[7, gfl.col("th")[0]] + 1.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default=BASELINE_REV)
    ap.add_argument("--tol", type=float, default=1e-12)
    args = ap.parse_args()
    cls = baseline_class(args.rev)
    case = load_case("wscc9")
    pf = solve_power_flow(case)
    t0 = time.perf_counter()
    worst, count = 0.0, 0
    for lim, qc, pll, prio, vdl, kc, lvplsw, lags in itertools.product(
            (True, False), ("q", "pf", "v"), (False, True), ("q", "p"), (False, True),
            (0.0, 0.05), (True, False), (False, True)):
        if lags and (vdl or kc or not lvplsw):
            continue
        params = GFLParams(q_control=qc, pll=pll, pq_priority=prio, vdl=vdl, kc=kc, kvp=0.5,
                           lvplsw=lvplsw, q_max=2.0, q_min=-2.0, p_max=2.0, i_max=1.0,
                           **(TABLES if vdl else {}), **(LAGS0 if lags else {}))
        system = build_system(case, None, B=B, pf=pf, load_model="z",
                              machines=MachineSpec("classical", damping=1.0),
                              static_generators=(2,))
        system = static_to_gfl(system, pf, params)
        new = system.model("gfl")
        new.limits_active = lim
        rng = np.random.default_rng(count)
        x = system.x0 + 0.02 * rng.normal(size=system.x0.shape)
        y = system.y0 + 0.02 * rng.normal(size=system.y0.shape)
        _states(system, x, y, rng, pll)
        sel = np.array([5, 0, 2, 1, 3, 4, 6, 7])
        xs, ys = x[sel], y[sel]
        out = []
        for _ in ("kernel", "baseline"):
            gfl = system.model("gfl")
            out.append((*system.residual(xs, ys, sel), system.jacobian_dense(xs, ys, sel),
                        gfl.injection(xs, ys, sel)))
            with_baseline(system, cls)
        for a, b in zip(*out, strict=True):
            err = float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))
            worst = max(worst, err)
            if not err <= args.tol:
                print(f"FAIL limits={lim} q_control={qc} pll={pll} priority={prio} vdl={vdl} "
                      f"kc={kc} lvplsw={lvplsw} algebraic lags={lags}: {err:.3g}")
                raise SystemExit(1)
        count += 1
    print(f"{count} parameter sets x {B} realisations: largest relative difference "
          f"{worst:.3g} (tolerance {args.tol:g}; {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
