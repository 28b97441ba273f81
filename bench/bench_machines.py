"""Benchmark: synchronous machines and their controls on the compiled Newton kernel (issue 11,
section 6: "WSCC 9, two-axis + DC1, B = 256, at least 5x faster than today's numpy path").

WSCC 9-bus, every generator a synchronous machine (``--model``, default two-axis) with the
controls asked for (default the DC1 exciter), constant-impedance loads, a sustained P+Q step
at bus 5 at t = 1 s whose size is drawn per realisation (uniform in [0.05, 0.5] pu, random
sign), eigen check + ``--t-end`` s at ``--dt``. The same batch runs with the compiled kernel
(simcore.compiled) and with the numpy back-end in the same process; prints the wall time of
each (whole run and time domain alone), the ratio, the Newton counts and the largest
difference between the two result tables (they must agree to round-off).

    python bench/bench_machines.py [--B 256] [--t-end 20] [--dt 0.01] [--model two-axis]
        [--exciter dc1] [--governor none] [--pss none]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: the figure is per process
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from simcore import compiled
from simcore.build_machines import MachineSpec
from simcore.cases import load_case
from simcore.events import LoadStep
from simcore.integrate import IntegratorOptions
from simcore.run import Scenario, simulate


def scenario(spec: MachineSpec, B: int, t_end: float, dt: float, backend: str,
             seed: int = 7) -> Scenario:
    rng = np.random.default_rng(seed)
    size = rng.uniform(0.05, 0.5, B)
    sign = np.where(rng.random(B) < 0.5, 1.0, -1.0)
    return Scenario(load_case("wscc9"), None, B=B, machines=spec, load_model="z",
                    events=(LoadStep(1.0, 5, size, size, sign=sign),),
                    integrator=IntegratorOptions(t_end=t_end, dt=dt, backend=backend))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--B", type=int, default=256)
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--model", default="two-axis")
    ap.add_argument("--exciter", default="dc1")
    ap.add_argument("--governor", default="none")
    ap.add_argument("--pss", default="none")
    args = ap.parse_args()
    if not compiled.available():
        raise SystemExit("numba is not installed: no compiled kernel to measure")
    spec = MachineSpec(args.model, exciter=args.exciter, governor=args.governor, pss=args.pss)
    simulate(scenario(spec, 2, 1.5, args.dt, "compiled"), record=False)  # JIT warm-up
    simulate(scenario(spec, 2, 1.5, args.dt, "numpy"), record=False)
    print(f"WSCC 9, {args.model} + exciter {args.exciter}, governor {args.governor}, "
          f"pss {args.pss}; B = {args.B}, {args.t_end:g} s at h = {args.dt:g} s")
    out = {}
    for backend in ("compiled", "numpy"):
        c0, t0 = time.process_time(), time.perf_counter()
        res = simulate(scenario(spec, args.B, args.t_end, args.dt, backend), record=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        st = res.integration.stats
        out[backend] = (wall, cpu, res)
        print(f"  {backend:9s} wall {wall:8.2f} s, CPU {cpu:8.2f} s  "
              f"({args.B / wall:7.1f} realisations/s)  "
              f"stages {({k: round(v, 2) for k, v in res.wall_s.items()})}  Newton "
              f"{st.newton_iterations} iterations, {st.jacobian_updates} matrices, "
              f"failed {int(res.integration.failed.sum())}")
    (wc, cc, rc), (wn, cn, rn) = out["compiled"], out["numpy"]
    print(f"  ratio numpy / compiled: wall {wn / wc:.2f}x, CPU {cn / cc:.2f}x")
    a, c = rn.table(), rc.table()
    num = [col for col in a.columns if a[col].dtype.kind == "f" and col != "wall_s"]
    other = [col for col in a.columns if col not in num and col != "wall_s"]
    diff = np.abs(c[num].to_numpy(float) - a[num].to_numpy(float))
    same_nan = np.array_equal(np.isnan(c[num].to_numpy(float)), np.isnan(a[num].to_numpy(float)))
    print(f"  tables: non-numeric columns equal {bool((a[other] == c[other]).all().all())}, "
          f"NaN pattern equal {same_nan}, largest numeric difference {np.nanmax(diff):.2e}")


if __name__ == "__main__":
    main()
