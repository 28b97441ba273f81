"""ANDES 2.0's small-signal analysis of ACTIVSg2000 with the DYR's own models (issue 12).

The RAW's generator voltage set-points are replaced by simcore's solved voltages (with
reactive limits, as ``validation/activsg2000_classical.py`` does: ANDES's power flow has no
limits); the DYR file is the case's own. ANDES keeps the renewables (no machine record) as PV
buses and maps GENSAL to GENROU (``x'q = x'd``). Two ANDES 2.0 workarounds: the limit-adjust
report fails on scalar limits (``Limiter._show_adjust`` is replaced by a no-op) and the
adjustment itself fails on ESDC1A (``allow_adjust`` off for every model). Prints the models,
the largest residual after the TDS initialisation, and the rightmost eigenvalues with their
dominant states. Dense EIG: minutes to tens of minutes on a shared machine.

    python validation/andes_activsg2000_eig.py [--raw R --dyr D] [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "validation"))

from activsg2000_classical import solved_voltages, write_classical_case  # noqa: E402

CASE = ROOT / "simcore" / "cases" / "activsg2000"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--raw", type=Path, default=CASE / "ACTIVSg2000.raw")
    ap.add_argument("--dyr", type=Path, default=CASE / "ACTIVSg2000.dyr")
    ap.add_argument("--out", type=Path, default=Path("andes_activsg2000"))
    ap.add_argument("--shown", type=int, default=10)
    args = ap.parse_args(argv)
    import andes
    import andes.core.discrete as discrete

    andes.config_logger(stream_level=40)
    discrete.Limiter._show_adjust = lambda self, *a, **k: None  # ANDES 2.0 bug, see above
    t0 = time.perf_counter()
    raw, _ = write_classical_case(args.raw, args.dyr, args.out, solved_voltages(args.raw))
    ss = andes.load(str(raw), addfile=str(args.dyr), setup=True, no_output=True,
                    default_config=True)
    groups = ("SynGen", "Exciter", "TurbineGov", "PSS", "StaticGen")
    print("models:", ", ".join(f"{n} {m.n}" for n, m in ss.models.items()
                               if m.n and m.group in groups), flush=True)
    ss.PFlow.run()
    for m in ss.models.values():
        if hasattr(m.config, "allow_adjust"):
            m.config.allow_adjust = 0
    ss.TDS.init()
    f = np.abs(ss.dae.f)
    names = ss.dae.x_name
    print(f"TDS init: {ss.dae.n} states; largest |f| {f.max():.3g} at {names[int(f.argmax())]}",
          flush=True)
    ss.EIG.run()
    mu = ss.EIG.mu
    pf = np.abs(ss.EIG.pfactors)
    for k in np.argsort(-mu.real)[: args.shown]:
        col = pf[k] if pf.shape[0] == mu.size else pf[:, k]
        top = np.argsort(-col)[:6]
        print(f"{mu[k].real:+.4f} {mu[k].imag:+.4f}j  " + ", ".join(
            f"{names[j]} {col[j]:.2f}" for j in top))
    print(f"wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
