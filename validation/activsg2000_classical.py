"""ACTIVSg2000 with classical machines, as the same case for simcore and ANDES 2.0.

The issue-11 side-by-side (``bench/bench_scale.py``) compares both tools on ACTIVSg2000 with
every generator a classical machine (GENCLS). This module writes that case from the RAW and
DYR files of the public grid (the built-in copy, or any path given):

- ``<stem>_gencls.dyr``: a GENCLS record (``H``, ``D``) for every in-service generator. Units
  with a GENROU/GENSAL record keep its ``H`` and ``D``; the 109 wind and solar units, which
  have no machine record, get ``H = RENEWABLE_H``, ``D = 0`` (a documented assumption: both
  tools then model every unit the same way).
- ``<stem>_gencls.raw``: the RAW file with each generator's source impedance ``ZSORCE`` set to
  ``0 + j x'd`` (the record's ``X'd``; ``RENEWABLE_XD`` for the units without one), because
  GENCLS takes its transient reactance from ``ZSORCE`` in PSS/E, in ANDES and in simcore; and
  its voltage set-point ``VS`` set to its bus voltage in simcore's power flow with reactive
  limits and remote regulation (``IREG = 0``). ANDES's power flow has neither (it holds every
  PV voltage, and its optional PV -> PQ switching is one-way): without the limits, 7 units at
  bus 7400 absorb 279 Mvar each and one sits at a 132 degree internal angle, an operating
  point whose linearisation is unstable in both tools. With the solved voltages as set-points
  the two power flows agree (to 1e-6 pu) on the operating point with the limits respected.
  Nothing else in the file changes (the generator lines are rewritten field by field).

``andes_run`` runs ANDES on those files: power flow, then the trip of one generator (a
``Toggle`` of its GENCLS device) at ``t_trip``, constant-impedance loads (ANDES's default
``pq2z``), trapezoidal rule at a fixed step, and reports the trajectories and wall times.

    python validation/activsg2000_classical.py [--raw R --dyr D] --out DIR [--andes]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simcore.cases.psse_dyr import MODELS, read_dyr  # noqa: E402
from simcore.cases.psse_raw import split_record  # noqa: E402

RENEWABLE_H = 2.0  # s on MBASE, units without a machine record (assumption, see module doc)
RENEWABLE_XD = 0.3  # pu on MBASE, their x'd
VS, IREG, ZR, ZX = 6, 7, 9, 10  # RAW v33 generator fields (0-based)
STAT = 14  # RAW v33 generator field: STAT
MACHINES = ("GENROU", "GENSAL")


def machine_constants(dyr: Path) -> dict[tuple[int, str], tuple[float, float, float]]:
    """``(bus, id) -> (H, D, X'd)`` from the GENROU/GENSAL records of ``dyr``."""
    out = {}
    for rec in read_dyr(dyr).records:
        if rec.model in MACHINES:
            params = dict(zip(MODELS[rec.model].symbols(), rec.params, strict=True))
            out[(rec.bus, rec.machine_id)] = (params["H"], params["D"], params["X'd"])
    return out


def write_classical_case(raw: Path, dyr: Path, out: Path,
                         voltages: dict[int, float] | None = None,
                         damping: float | None = None) -> tuple[Path, Path]:
    """Write ``<stem>_gencls.raw`` and ``<stem>_gencls.dyr`` into ``out``; returns both paths.

    ``damping`` (pu on MBASE), when given, is every unit's GENCLS ``D`` instead of its
    record's (ACTIVSg2000's records have ``D = 0``: every mode undamped, so no "rightmost"
    modes to compare; see ``validation/activsg2000_eig.py``).

    ``voltages`` (bus -> pu), when given, become the generators' set-points ``VS``, each at
    its own bus (``IREG = 0``): with the voltages of a power flow with reactive limits and
    remote regulation, a plain PV power flow of the written file (ANDES's, or simcore's with
    ``q_limits=False``) has that same solution."""
    out.mkdir(parents=True, exist_ok=True)
    constants = machine_constants(dyr)
    lines = raw.read_text(errors="replace").splitlines()
    start = next(k for k, ln in enumerate(lines) if "BEGIN GENERATOR DATA" in ln.upper())
    dyr_lines = []
    k = start + 1
    while not lines[k].strip().startswith("0 "):
        fields = split_record(lines[k])
        bus, mid = int(fields[0]), (fields[1] or "1").strip()
        h, d, xd = constants.get((bus, mid), (RENEWABLE_H, 0.0, RENEWABLE_XD))
        d = d if damping is None else damping
        raw_fields = lines[k].split(",")  # no field of a generator record holds a comma
        raw_fields[ZR] = f"{0.0:10.5f}"
        raw_fields[ZX] = f"{xd:10.5f}"
        if voltages is not None:
            raw_fields[VS] = f"{voltages[bus]:.10f}"
            raw_fields[IREG] = "0"
        lines[k] = ",".join(raw_fields)
        if int(fields[STAT]) == 1:
            dyr_lines.append(f"{bus} 'GENCLS' '{mid}' {h:.6f} {d:.6f} /")
        k += 1
    raw_out = out / f"{raw.stem}_gencls.raw"
    dyr_out = out / f"{raw.stem}_gencls.dyr"
    raw_out.write_text("\n".join(lines) + "\n")
    dyr_out.write_text("\n".join(dyr_lines) + "\n")
    return raw_out, dyr_out


def solved_voltages(raw: Path) -> dict[int, float]:
    """Bus voltages (pu) of simcore's power flow of ``raw`` with reactive limits and remote
    regulation (the default options), by bus number."""
    from simcore.cases.psse_raw import read_raw
    from simcore.powerflow import solve_power_flow

    case = read_raw(raw)
    pf = solve_power_flow(case)
    return {b.number: float(v) for b, v in zip(case.buses, pf.v, strict=True)}


def largest_generator(raw: Path) -> tuple[int, str, float]:
    """``(bus, id, MW)`` of the in-service generator with the largest scheduled output."""
    lines = raw.read_text(errors="replace").splitlines()
    start = next(k for k, ln in enumerate(lines) if "BEGIN GENERATOR DATA" in ln.upper())
    best = (0, "", -np.inf)
    k = start + 1
    while not lines[k].strip().startswith("0 "):
        f = split_record(lines[k])
        if int(f[STAT]) == 1 and float(f[2]) > best[2]:
            best = (int(f[0]), (f[1] or "1").strip(), float(f[2]))
        k += 1
    return best


def andes_run(raw: Path, dyr: Path, trip: tuple[int, str], t_trip: float, t_end: float,
              dt: float, eig: bool = True) -> dict:
    """ANDES 2.0: power flow, the trip of generator ``trip = (bus, id)`` at ``t_trip``, and
    (``eig``) its EIG routine; wall times in ``wall_s``."""
    import andes

    andes.config_logger(stream_level=40)
    walls = {}
    t0 = time.perf_counter()
    ss = andes.load(str(raw), addfile=str(dyr), setup=False, no_output=True,
                    default_config=True)
    gens = list(zip(ss.GENCLS.bus.v, ss.GENCLS.gen.v, ss.GENCLS.idx.v, strict=True))
    static = dict(zip(ss.PV.idx.v + ss.Slack.idx.v,
                      list(ss.PV.subidx.v) + list(ss.Slack.subidx.v), strict=True))
    dev = next(idx for bus, gen, idx in gens
               if int(bus) == trip[0] and str(static.get(gen, "1")).strip() == trip[1])
    ss.add("Toggle", {"model": "GENCLS", "dev": dev, "t": t_trip})
    ss.setup()
    walls["load"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ss.PFlow.run()
    walls["power_flow"] = time.perf_counter() - t0
    cfg = ss.TDS.config
    cfg.tf, cfg.tstep, cfg.fixt, cfg.shrinkt = t_end, dt, 1, 0
    cfg.no_tqdm = 1
    cfg.criteria = 0  # trajectories are compared; ANDES's own angle check stays out
    t0 = time.perf_counter()
    ss.TDS.run()
    walls["time_domain"] = time.perf_counter() - t0
    ts = ss.dae.ts
    out = {
        "t": np.asarray(ts.t),
        "v": np.asarray(ts.y[:, ss.Bus.v.a]),
        "bus": [int(b) for b in ss.Bus.idx.v],
        "omega": np.asarray(ts.x[:, ss.GENCLS.omega.a]),
        "gen_bus": [int(b) for b in ss.GENCLS.bus.v],
        "converged": bool(ss.PFlow.converged),
        "pf_iterations": int(ss.PFlow.niter),
    }
    if eig:
        ss2 = andes.load(str(raw), addfile=str(dyr), no_output=True, default_config=True)
        ss2.PFlow.run()
        ss2.TDS.init()
        t0 = time.perf_counter()
        ss2.EIG.run()
        walls["eigenvalues"] = time.perf_counter() - t0
        out["eig"] = np.asarray(ss2.EIG.mu)
    out["wall_s"] = walls
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--raw", type=Path)
    parser.add_argument("--dyr", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--andes", action="store_true", help="run ANDES on the written case")
    args = parser.parse_args(argv)
    raw, dyr = args.raw, args.dyr
    if raw is None or dyr is None:
        from simcore.cases import builtin_case_files  # the vendored copy

        raw, dyr = builtin_case_files("activsg2000")
    raw_out, dyr_out = write_classical_case(raw, dyr, args.out, solved_voltages(raw))
    print(f"wrote {raw_out} and {dyr_out}")
    if args.andes:
        bus, mid, mw = largest_generator(raw_out)
        res = andes_run(raw_out, dyr_out, (bus, mid), 1.0, 10.0, 1 / 30)
        print(f"ANDES: trip of {bus}:{mid} ({mw:.0f} MW); wall times {res['wall_s']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
