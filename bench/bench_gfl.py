"""Benchmark: the grid-following converter (REGC_A + REEC_A) as a numba kernel (issue 11,
section 4) against its earlier numpy equations (forward-mode ``_D`` arrays), same process.

``sm`` (default): the study's sm scenario (``campaigns/study``: ACTIVSg2000, sixth-order
machines with DC1 + PSS2 + TG1, the 98 renewables as grid-following converters in voltage
control, constant-impedance loads, loss of the largest unit at 1 s), one realisation,
``--t-end`` s at 0.01 s, time domain only (no eigenvalue analysis). With its 5000+ variables it
runs on the sparse path (``backend="auto"``: the compiled Newton kernel stores dense inverses
and stops at 400 variables), so the figure is what the converter kernel saves there.

``small``: WSCC 9 with an infinite bus at bus 1, a classical machine at bus 2 and a converter
at bus 3 (tests/simcore/test_compiled.py's system), ``--B`` realisations, load steps of
0.1 to 0.4 pu at bus 9 at 0.5 s: the numpy back-end with the earlier equations, the numpy
back-end with the kernel, and the compiled Newton kernel (``backend="compiled"``).

The earlier equations are read from git (``--baseline-rev``, the last commit that had them).
Prints wall and CPU time per run, the ratios, the Newton counts and the largest difference of
the recorded trajectories (the converters' states and bus voltages) and final states.

    PYTHONPATH=. python bench/bench_gfl.py [--grid sm|small|both] [--t-end 20] [--B 256]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: the figure is per process
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from simcore.build import build_system
from simcore.build_gfl import static_to_gfl
from simcore.build_machines import MachineSpec
from simcore.cases import load_case
from simcore.events import LoadStep
from simcore.integrate import IntegratorOptions, TrapezoidIntegrator
from simcore.models.blocks import BlockBuilder
from simcore.models.gfl_params import GFLParams
from simcore.powerflow import solve_power_flow
from simcore.trajectory import TrajectoryRecorder

ROOT = Path(__file__).resolve().parents[1]
BASELINE_REV = "dee584a"  # main before the kernel: GFLModel._equations with class _D


def baseline_class(rev: str):
    """The earlier numpy ``GFLModel`` of git revision ``rev``."""
    src = subprocess.run(["git", "show", f"{rev}:simcore/models/gfl_regca.py"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "gfl_regca_baseline.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("gfl_regca_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.GFLModel


def with_baseline(system, cls):
    """``system`` with its converter model evaluated by ``cls`` (same state, same arrays)."""
    new = system.model("gfl")
    old = cls.__new__(cls)
    old.__dict__.update(new.__dict__)
    old._builder = BlockBuilder(new.layout)
    system.models = [old if m is new else m for m in system.models]
    return system


def run(system, opt: IntegratorOptions, events) -> dict:
    gfl, lay = system.model("gfl"), system.layout
    cols = np.concatenate([gfl.x_idx.reshape(-1), lay.nx + lay.n_bus + gfl.bus_pos])
    rec = TrajectoryRecorder(cols, [str(c) for c in cols], system.angle_vector())
    integ = TrapezoidIntegrator(system, opt)
    w0, c0 = time.perf_counter(), time.process_time()
    res = integ.run(list(events), observers=[rec])
    return {"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0, "res": res,
            "traj": rec.result().values, "compiled": integ.compiled}


def report(runs: dict[str, dict], base: str) -> None:
    ref = runs[base]
    for name, r in runs.items():
        st = r["res"].stats
        line = (f"  {name:34s} wall {r['wall']:8.2f} s  cpu {r['cpu']:8.2f} s  "
                f"newton {st.newton_iterations:7d}  failed {int(r['res'].failed.sum())}")
        if name != base:
            dz = np.nanmax(np.abs(r["res"].z - ref["res"].z))
            dt = np.nanmax(np.abs(r["traj"] - ref["traj"]))
            line += (f"  cpu ratio {ref['cpu'] / r['cpu']:.2f} x  max |dz| {dz:.2e}  "
                     f"max |d traj| {dt:.2e}")
        print(line)


def sm(t_end: float, cls) -> None:
    from campaigns.study.scenarios import build_scenario
    from campaigns.study.setup import StudyOptions, prepare_case

    opt = StudyOptions(t_end=t_end)
    sc = prepare_case(opt)
    scen = build_scenario(sc, opt, "sm", None)

    def system():
        return build_system(scen.case, scen.gsc, B=1, pf=sc.power_flow,
                            load_model=scen.load_model, machines=scen.machines,
                            static_generators=scen.static_generators, fleet=scen.fleet)

    first = system()
    n_gfl, n = first.model("gfl").n, first.layout.n
    print(f"sm scenario, ACTIVSg2000: {n} variables, {n_gfl} GFL converters, {t_end} s")
    ctx = first.context(first.x0, first.y0, np.arange(1))  # JIT / cache load, not timed
    first.residual(first.x0, first.y0, np.arange(1))
    first.model("gfl").jacobian(ctx)
    runs = {"numpy equations (baseline)": run(with_baseline(system(), cls), scen.integrator,
                                              scen.events),
            "numba kernel": run(first, scen.integrator, scen.events)}
    report(runs, "numpy equations (baseline)")


def small(B: int, t_end: float, cls) -> None:
    case = load_case("wscc9")
    pf = solve_power_flow(case)
    params = GFLParams(q_control="v", pll=True, kvp=0.5, kc=0.02, v_dip=1.0, i_max=0.7,
                       q_max=2.0, q_min=-2.0)

    def system():
        s = build_system(case, None, B=B, pf=pf, machines=MachineSpec("classical",
                                                                      damping=5.0),
                         load_model="z", static_generators=(2,), infinite_buses=(1,))
        return static_to_gfl(s, pf, params)

    size = np.linspace(0.1, 0.4, B)
    events = [LoadStep(0.5, 9, size, size)]
    print(f"WSCC 9 + infinite bus + classical machine + GFL converter, B = {B}, {t_end} s")
    for backend in ("numpy", "compiled"):  # JIT warm-up / cache load
        TrapezoidIntegrator(system(), IntegratorOptions(t_end=0.1, backend=backend)).run([])
    runs = {
        "numpy back-end, numpy equations": run(with_baseline(system(), cls), IntegratorOptions(
            t_end=t_end, backend="numpy"), events),
        "numpy back-end, numba kernel": run(system(), IntegratorOptions(
            t_end=t_end, backend="numpy"), events),
        "compiled back-end": run(system(), IntegratorOptions(t_end=t_end,
                                                             backend="compiled"), events),
    }
    report(runs, "numpy back-end, numpy equations")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", choices=("sm", "small", "both"), default="sm")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--B", type=int, default=256)
    ap.add_argument("--baseline-rev", default=BASELINE_REV)
    args = ap.parse_args()
    cls = baseline_class(args.baseline_rev)
    if args.grid in ("small", "both"):
        small(args.B, args.t_end, cls)
    if args.grid in ("sm", "both"):
        sm(args.t_end, cls)


if __name__ == "__main__":
    main()
