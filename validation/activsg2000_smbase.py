"""ACTIVSg2000's synchronous base (issue 12): the rightmost eigenvalues and, optionally, the
loss of the largest unit.

The base is ``gsc simulate --case activsg2000 --replace none`` with the paper's controls on
the 334 machines and the renewables as ``--renewables`` says (``gfl`` by default: voltage
control, ``simcore.models.gfl_params.FLEET_PARAMS``; ``constant-power`` shows the aperiodic
+10.1 1/s mode of the area-1 machines that made the base unstable). Prints the power flow's
active limits, the ten rightmost modes (sparse method, ``simcore.smallsignal``) with their
dominant states, and with ``--trip-largest`` the verdict of a ``--t-end`` run after the trip
at 1 s. See docs/models.md, "The synchronous base of ACTIVSg2000".

    python validation/activsg2000_smbase.py [--renewables gfl|constant-power]
        [--trip-largest] [--t-end 20] [--load-model p|i|z]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from service.cli import build_parser  # noqa: E402
from service.simulate_cmd import build_request  # noqa: E402
from simcore.powerflow import PowerFlowOptions, solve_power_flow  # noqa: E402
from simcore.run import simulate  # noqa: E402

N_SHOWN = 10


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--renewables", choices=("gfl", "constant-power"), default="gfl")
    ap.add_argument("--trip-largest", action="store_true")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--load-model", choices=("p", "i", "z"), default="p")
    args = ap.parse_args(argv)
    cli = ["simulate", "--case", "activsg2000", "--replace", "none", "--renewables",
           args.renewables, "--t-end", str(args.t_end if args.trip_largest else 0.01),
           "--load-model", args.load_model]
    cli += ["--trip-largest"] if args.trip_largest else ["--no-event"]
    request = build_request(build_parser().parse_args(cli))
    t0 = time.perf_counter()
    pf = solve_power_flow(request.case, PowerFlowOptions(q_limits=request.q_limits))
    trips = request.largest(pf.gen_p)
    result = simulate(request.scenario(trips), record=False, pf=pf)
    ss = result.small_signal
    print(f"renewables {args.renewables}: {ss.n_modes_total[0]} modes, method {ss.method}, "
          f"zero mode removed {bool(ss.zero_mode_removed[0])}", flush=True)
    print(f"active limits at the operating point: {ss.active_limits[0] or 'none'}")
    frame = ss.to_frame(0).sort_values("re", ascending=False).head(N_SHOWN)
    print(frame.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    print(f"max real part {ss.max_real[0]:.4g} 1/s")
    if args.trip_largest:
        t = trips[0]
        mw = pf.gen_p[t.position(request.case)] * request.case.base_mva
        v = result.verdict
        print(f"trip of {t.bus}:{t.id} ({mw:.0f} MW) at {t.time} s, t_end {args.t_end} s: "
              f"stable {bool(v.stable[0])}, failure {v.failure_reason[0]!r}, CoI nadir "
              f"{result.coi['nadir_hz'][0]:.4f} Hz, final {result.coi['final_hz'][0]:.4f} Hz")
    print(f"wall {time.perf_counter() - t0:.0f} s; {result.wall_s}")
    return 0 if np.all(ss.max_real < 0) else 1


if __name__ == "__main__":
    raise SystemExit(main())
