"""The 20 rightmost modes of ACTIVSg2000 with classical machines: simcore against ANDES 2.0's EIG.

Issue 11 asks that the rightmost modes of a classical ACTIVSg2000 equal ANDES's EIG to 1e-6.
The case is the side by side's (``validation/activsg2000_classical.py``: GENCLS from the
GENROU/GENSAL records, set-points at the limited power flow's voltages) with one change: the
records' ``D = 0`` leaves every mode undamped (both tools put every eigenvalue on the imaginary
axis to round-off), so "rightmost" would pick round-off. Here every unit has ``D = DAMPING`` pu
on its MBASE (the same in both tools), which spreads the real parts.

Both tools linearise the same operating point: ANDES's power flow (no reactive limits) and
simcore's with ``q_limits=False``, constant-impedance loads (ANDES's ``pq2z``). The bus
voltages agree to 1e-6 pu, but where several units share a bus the split of its reactive
power is a convention of each power flow (simcore: by RMPCT, here equal shares; ANDES: not
equal, e.g. at bus 7428) and it sets each machine's internal emf, hence the modes it takes
part in (up to 9e-4 apart with each tool's own split). So simcore's machines are initialised
with ANDES's per-unit reactive powers (same bus totals): both tools linearise the same point.
ANDES's state matrix keeps the zero mode of the uniform angle shift (no element fixes the
angle reference); simcore removes it exactly (docs/model.md): the ANDES value nearest 0 is
dropped before the comparison. Each of our rightmost modes is matched to its nearest ANDES
eigenvalue; the deviation is ``|ours - ANDES| / max(1, |ANDES|)``.

    python validation/activsg2000_eig.py            # compare (needs ANDES, the dev extra)
    python validation/activsg2000_eig.py --store    # also rewrite the stored reference
    python validation/activsg2000_eig.py --undamped [--store]   # D = 0: every mode

With the records' own ``D = 0`` (``--undamped``) "rightmost" means nothing, so the whole
spectra are compared, one to one (``matched_deviation``); simcore takes these modes from the
half-size problem of undamped swing equations (``simcore.eig_second_order``).

The stored reference (``tests/data/activsg2000_classical_eig_andes.json``: ANDES's rightmost
modes) lets ``tests/simcore/test_andes_eig.py`` check simcore without ANDES.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DAMPING = 2.0  # pu on MBASE, every unit's GENCLS D (see the module docstring)
N_MODES = 20  # modes compared
N_STORED = 40  # ANDES modes stored (a margin for pairs split at the 20th)
REFERENCE = ROOT / "tests" / "data" / "activsg2000_classical_eig_andes.json"
UNDAMPED_REFERENCE = ROOT / "tests" / "data" / "activsg2000_classical_undamped_eig_andes.json"


def written_case(out: Path, damping: float = DAMPING) -> tuple[Path, Path]:
    """The classical ACTIVSg2000 files of this comparison (``D = damping`` on every unit),
    written into ``out``."""
    from simcore.cases import builtin_case_files
    from validation.activsg2000_classical import solved_voltages, write_classical_case

    raw, dyr = builtin_case_files("activsg2000")
    return write_classical_case(raw, dyr, out, solved_voltages(raw), damping=damping)


def simcore_modes(raw: Path, dyr: Path, unit_q: dict[str, float] | None = None
                  ) -> tuple[np.ndarray, float]:
    """simcore's criteria modes (rightmost first) and the wall time of ``analyse``;
    ``unit_q`` (``"bus:id" -> Q`` pu system base) replaces the power flow's split of the
    reactive power among the units of a bus."""
    from simcore.build import build_system
    from simcore.build_machines import MachineSpec
    from simcore.cases import load_case
    from simcore.powerflow import PowerFlowOptions, solve_power_flow
    from simcore.smallsignal import analyse
    from validation.andes_raw_check import with_andes_regularisation

    case = with_andes_regularisation(load_case(raw, dyr=dyr))
    pf = solve_power_flow(case, PowerFlowOptions(q_limits=False))
    if unit_q is not None:
        q = np.array([unit_q.get(f"{g.bus}:{g.machine_id}", pf.gen_q[k])
                      for k, g in enumerate(case.generators)])
        pf = replace(pf, gen_q=q)
    system = build_system(case, None, pf=pf, load_model="z", machines=MachineSpec("classical"))
    t0 = time.perf_counter()
    ss = analyse(system, vectors=False)
    wall = time.perf_counter() - t0
    lam = ss.eigenvalues[0, : int(ss.n_modes[0])]
    return lam[np.argsort(-lam.real, kind="stable")], wall


def andes_modes(raw: Path, dyr: Path, repeats: int = 1
                ) -> tuple[np.ndarray, float, dict[str, float]]:
    """ANDES 2.0's EIG eigenvalues without the zero mode (rightmost first), its wall time (the
    median of ``repeats`` runs) and its power flow's reactive power of each in-service unit
    (``"bus:id" -> Q``, pu)."""
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(str(raw), addfile=str(dyr), no_output=True, default_config=True)
    ss.PFlow.run()
    unit_q = {}
    for dev in (ss.PV, ss.Slack):
        for bus, sub, on, q in zip(dev.bus.v, dev.subidx.v, dev.u.v, dev.q.v, strict=True):
            if on:
                unit_q[f"{int(bus)}:{str(sub).strip()}"] = float(q)
    ss.TDS.init()
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ss.EIG.run()
        walls.append(time.perf_counter() - t0)
    wall = float(np.median(walls))
    mu = np.asarray(ss.EIG.mu, dtype=complex)
    mu = np.delete(mu, int(np.argmin(np.abs(mu))))  # the uniform angle shift's zero mode
    return mu[np.argsort(-mu.real, kind="stable")], wall, unit_q


def deviations(ours: np.ndarray, reference: np.ndarray, n: int = N_MODES) -> np.ndarray:
    """``|ours_k - nearest reference| / max(1, |reference|)`` for our ``n`` rightmost."""
    out = np.empty(n)
    for k, lam in enumerate(ours[:n]):
        j = int(np.argmin(np.abs(reference - lam)))
        out[k] = abs(lam - reference[j]) / max(1.0, abs(reference[j]))
    return out


def matched_deviation(ours: np.ndarray, reference: np.ndarray) -> float:
    """Largest ``|ours - reference| / max(1, |reference|)`` over the best one-to-one matching
    of two whole spectra (where "rightmost" means nothing: every mode undamped)."""
    from scipy.optimize import linear_sum_assignment

    cost = (np.abs(ours[:, None] - reference[None, :])
            / np.maximum(1.0, np.abs(reference))[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def undamped(store: bool) -> int:
    """The records' own ``D = 0``: every mode, matched one to one with ANDES's (our modes come
    from the half-size problem of ``simcore.eig_second_order``)."""
    raw, dyr = written_case(Path(tempfile.mkdtemp()), damping=0.0)
    theirs, their_wall, unit_q = andes_modes(raw, dyr)
    ours, our_wall = simcore_modes(raw, dyr, unit_q)
    dev = matched_deviation(ours, theirs)
    print(f"classical ACTIVSg2000, D = 0 (the records'): {ours.size} simcore modes, "
          f"{theirs.size} ANDES modes (zero mode dropped); every mode matched one to one: "
          f"max deviation {dev:.2e} (issue: 1e-6)")
    print(f"wall: simcore analyse {our_wall:.3f} s, ANDES EIG.run {their_wall:.3f} s")
    if store:
        import andes

        UNDAMPED_REFERENCE.write_text(json.dumps({
            "what": "ANDES EIG eigenvalues (zero mode dropped) of classical ACTIVSg2000 with "
                    "D = 0, validation/activsg2000_eig.py --undamped",
            "andes_version": andes.__version__, "damping": 0.0,
            "re": theirs.real.tolist(), "im": theirs.imag.tolist(), "unit_q": unit_q,
        }, indent=1) + "\n")
        print(f"stored {UNDAMPED_REFERENCE}")
    return 0 if dev <= 1e-6 else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--store", action="store_true", help="rewrite the stored reference")
    parser.add_argument("--undamped", action="store_true",
                        help="the records' D = 0: compare every mode (one-to-one matching)")
    args = parser.parse_args(argv)
    if args.undamped:
        return undamped(args.store)
    raw, dyr = written_case(Path(tempfile.mkdtemp()))
    theirs, their_wall, unit_q = andes_modes(raw, dyr)
    ours, our_wall = simcore_modes(raw, dyr, unit_q)
    dev = deviations(ours, theirs)
    back = deviations(theirs, ours)  # and ANDES's rightmost are among ours
    print(f"classical ACTIVSg2000, D = {DAMPING} pu on every unit: {ours.size} simcore modes, "
          f"{theirs.size} ANDES modes (zero mode dropped)")
    print(f"{'k':>3} {'simcore':>28} {'ANDES (nearest)':>28} {'rel. dev':>9}")
    for k, lam in enumerate(ours[:N_MODES]):
        ref = theirs[int(np.argmin(np.abs(theirs - lam)))]
        print(f"{k:>3} {lam.real:>13.8f}{lam.imag:+14.8f}j {ref.real:>13.8f}{ref.imag:+14.8f}j"
              f" {dev[k]:9.1e}")
    print(f"max deviation, our {N_MODES} rightmost: {dev.max():.2e}; ANDES's {N_MODES} "
          f"rightmost: {back.max():.2e} (issue: 1e-6)")
    print(f"wall: simcore analyse {our_wall:.3f} s, ANDES EIG.run {their_wall:.3f} s "
          f"(ratio {their_wall / our_wall:.2f})")
    if args.store:
        import andes

        REFERENCE.write_text(json.dumps({
            "what": "ANDES EIG eigenvalues (rightmost first, zero mode dropped) of classical "
                    "ACTIVSg2000, validation/activsg2000_eig.py",
            "andes_version": andes.__version__, "damping": DAMPING,
            "re": theirs[:N_STORED].real.tolist(), "im": theirs[:N_STORED].imag.tolist(),
            "unit_q": unit_q,
        }, indent=1) + "\n")
        print(f"stored {REFERENCE}")
    return 0 if max(dev.max(), back.max()) <= 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
