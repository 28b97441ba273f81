"""Benchmark: simcore from 9 to 10,000 buses (issue 11, part 6), and a side by side with ANDES.

1. Scaling table. For WSCC 9, IEEE 39, WECC 179, case300, ACTIVSg2000 and (where the file is
   there) ACTIVSg10k, with every generator a GSC VSM (the ``vsm`` preset's ``M, D, K``) and
   with classical machines: power flow, criteria eigenvalues (``analyse``, method ``auto``,
   no participation factors, as campaign chunks compute them),
   and a 20 s run at h = 0.01 s after a load step of 1 % of the total load, at most 20 % of
   that bus's load, at the bus of the largest load (t = 1 s). Each row runs in a fresh
   process (``--one``), so that its peak resident memory (``ru_maxrss``) is its own; times
   are wall seconds of that process with ``OMP_NUM_THREADS=1`` (one core), CPU seconds beside
   them (on a shared machine the wall time also counts the time other processes held the
   core).
   Classical machines: the DYR's H, D and x'd where the case has them (WSCC 9's built-in data,
   WECC 179's GENCLS file, ACTIVSg2000's GENROU/GENSAL through
   ``validation/activsg2000_classical.py``); elsewhere GENCLS H = 4 s, D = 2, x'd = 0.3 pu on a
   rating of at least 1.25 x the unit's output (MATPOWER files give 100 MVA for any unit).
2. ``--andes``: ACTIVSg2000 with classical machines in both tools (the case written by
   ``validation/activsg2000_classical.py``), trip of the largest generator at 1 s,
   constant-impedance loads, h = 1/30 s, 10 s: the largest bus-voltage deviation from ANDES
   2.0 over the run (pu, at ANDES's output times) and the time ratios of the power flow, the
   criteria eigenvalues (ours: every mode, no participation factors, as campaign chunks run
   them; ANDES: ``EIG.run``, every mode) and the time-domain run, measured in the same run,
   both tools warm (one short run of ours first: numba's cached kernels load on first use, as
   ANDES's generated code loads in ``andes.load``; the cold figure is printed too). The
   records' ``D = 0`` gives the state matrix the structure that halves the eigenvalue problem
   (``simcore.eig_second_order``); a last line times the general dense eig on the same case
   with ``D = 2`` on every unit, against ANDES's EIG again.

    python bench/bench_scale.py [--cases wscc9,ieee39,...] [--kinds gsc,classical]
                                [--t-end 20] [--andes]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from simcore.build import GSCSpec, build_system  # noqa: E402
from simcore.build_machines import MachineSpec  # noqa: E402
from simcore.cases import load_case  # noqa: E402
from simcore.cases.attach import attach_dyr  # noqa: E402
from simcore.events import LoadStep  # noqa: E402
from simcore.gsc_presets import get_gsc_preset  # noqa: E402
from simcore.integrate import IntegratorOptions  # noqa: E402
from simcore.powerflow import PowerFlowOptions, solve_power_flow  # noqa: E402
from simcore.run import Scenario, simulate  # noqa: E402

DATA = ROOT / "tests" / "data"
SHARED = ROOT.parent / "shared" / "cases"
CASES = {
    "wscc9": "wscc9",
    "ieee39": DATA / "ieee39.raw",
    "wecc179": DATA / "wecc179.raw",
    "case300": DATA / "case300.m",
    "activsg2000": "activsg2000",
    "activsg10k": SHARED / "activsg10k" / "case_ACTIVSg10k.m",
}
GENCLS_FILES = {"wecc179": DATA / "wecc179_gencls.dyr"}
DT = 0.01
REPEATS = 5  # timed runs of each tool's eigenvalues at ANDES's operating point (median)


def _classical(name: str, case):
    """``case`` with classical-machine data (see the module docstring)."""
    if name == "wscc9":
        return case
    if name in GENCLS_FILES:
        return attach_dyr(case, GENCLS_FILES[name])
    if name == "activsg2000":
        from simcore.cases import builtin_case_files
        from validation.activsg2000_classical import write_classical_case

        raw, dyr = builtin_case_files("activsg2000")
        out = Path(tempfile.mkdtemp())
        raw_c, dyr_c = write_classical_case(raw, dyr, out)
        return load_case(raw_c, dyr=dyr_c)
    from bench.bench_sparse import with_generic_gencls

    return with_generic_gencls(case)


def one(name: str, kind: str, t_end: float) -> dict:
    """One row of the scaling table, in this process."""
    case = load_case(CASES[name])
    if kind == "classical":
        case = _classical(name, case)
    t0, c0 = time.perf_counter(), time.process_time()
    pf = solve_power_flow(case, PowerFlowOptions())
    pf_s = time.perf_counter() - t0
    big = max(case.loads, key=lambda ld: abs(ld.p))
    total = sum(ld.p for ld in case.loads)
    step = min(0.01 * total, 0.2 * big.p)  # ACTIVSg10k: 1 % (1509 MW) at one bus collapses it
    event = LoadStep(1.0, big.bus, step, step * big.q / big.p if big.p else 0.0)
    gsc = GSCSpec(**get_gsc_preset("vsm").matrices()) if kind == "gsc" else None
    machines = MachineSpec("classical") if kind == "classical" else None
    scenario = Scenario(case=case, gsc=gsc, machines=machines, events=(event,),
                        integrator=IntegratorOptions(t_end=t_end, dt=DT),
                        participation=False)  # the criteria's modes, as campaign chunks
    t0 = time.perf_counter()
    res = simulate(scenario, record=False, pf=pf)
    total_s = time.perf_counter() - t0
    stats = res.integration.stats
    system = build_system(case, gsc, pf=pf, machines=machines)
    return {
        "case": name, "kind": kind, "buses": case.n_bus, "generators": len(case.generators),
        "N": system.layout.n, "pf_s": pf_s, "pf_iterations": pf.iterations,
        "eigen_s": res.wall_s["eigen"], "eigen_method": res.small_signal.method,
        "modes": int(res.small_signal.n_modes[0]), "max_real": float(res.small_signal.max_real[0]),
        "run_s": res.wall_s["simulation"], "total_s": total_s,
        "cpu_s": time.process_time() - c0,
        "ms_per_step": 1e3 * res.wall_s["simulation"] / max(stats.steps, 1),
        "newton_per_step": stats.newton_iterations / max(stats.steps, 1),
        "refreshes": stats.jacobian_updates, "stable": bool(res.verdict.stable[0]),
        "failure": str(res.integration.reason[0]),
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def scaling(cases: list[str], kinds: list[str], t_end: float) -> None:
    print(f"1. scaling: power flow, criteria eigenvalues, {t_end:g} s at h = {DT} s after a 1 % "
          "load step; one process per row, OMP_NUM_THREADS=1")
    head = (f"{'case':<12}{'kind':<10}{'buses':>6}{'N':>7} | {'pf s':>6}{'it':>3} | "
            f"{'eig s':>7}{'method':>7}{'modes':>6} | {'run s':>7}{'ms/step':>8}{'it/st':>6}"
            f"{'refr':>6} | {'cpu s':>7}{'MiB':>7}  verdict")
    print(head)
    for name in cases:
        if isinstance(CASES[name], Path) and not CASES[name].exists():
            print(f"{name:<12}(skipped: {CASES[name]} not found)")
            continue
        for kind in kinds:
            proc = subprocess.run([sys.executable, __file__, "--one", name, kind,
                                   "--t-end", str(t_end)], capture_output=True, text=True)
            if proc.returncode != 0:
                tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
                print(f"{name:<12}{kind:<10}failed: {tail}")
                continue
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            verdict = "stable" if r["stable"] else f"unstable {r['failure'] or ''}".strip()
            print(f"{r['case']:<12}{r['kind']:<10}{r['buses']:>6}{r['N']:>7} | "
                  f"{r['pf_s']:>6.3f}{r['pf_iterations']:>3} | {r['eigen_s']:>7.2f}"
                  f"{r['eigen_method']:>7}{r['modes']:>6} | {r['run_s']:>7.2f}"
                  f"{r['ms_per_step']:>8.2f}{r['newton_per_step']:>6.2f}{r['refreshes']:>6} | "
                  f"{r['cpu_s']:>7.2f}{r['peak_mib']:>7.0f}  {verdict}")


def side_by_side() -> int:
    """ACTIVSg2000, classical machines, trip of the largest unit: simcore vs ANDES 2.0."""
    from simcore.cases import builtin_case_files
    from simcore.events import GeneratorTrip
    from validation.activsg2000_classical import (
        andes_run,
        largest_generator,
        solved_voltages,
        write_classical_case,
    )
    from validation.andes_raw_check import with_andes_regularisation

    t_end, dt = 10.0, 1 / 30
    raw, dyr = builtin_case_files("activsg2000")
    out = Path(tempfile.mkdtemp())
    raw_c, dyr_c = write_classical_case(raw, dyr, out, solved_voltages(raw))
    bus, mid, mw = largest_generator(raw_c)
    print(f"\n2. ACTIVSg2000, classical machines, trip of {bus}:{mid} ({mw:.0f} MW) at 1 s, "
          f"constant-impedance loads, h = 1/30 s, {t_end:g} s: simcore vs ANDES 2.0")
    ref = andes_run(raw_c, dyr_c, (bus, mid), 1.0, t_end, dt)
    case = with_andes_regularisation(load_case(raw_c, dyr=dyr_c))
    names = [f"v_{b}" for b in case.bus_numbers]

    def scenario(t: float) -> Scenario:
        trip = (GeneratorTrip(1.0, bus, mid),) if t > 1.0 else ()
        return Scenario(case=case, gsc=None, machines=MachineSpec("classical"),
                        load_model="z", events=trip,
                        integrator=IntegratorOptions(t_end=t, dt=dt),
                        participation=False)  # the criteria's modes, as campaigns

    # both tools warm: ANDES generates and loads its code in andes.load (not timed); ours
    # loads numba's cached kernels and the solver bindings on first use, so one short run first
    t0 = time.perf_counter()
    cold = simulate(scenario(2 * dt), record=False,
                    pf=solve_power_flow(case, PowerFlowOptions(q_limits=False)))
    cold_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    pf = solve_power_flow(case, PowerFlowOptions(q_limits=False))  # as ANDES's power flow
    pf_s = time.perf_counter() - t0
    res = simulate(scenario(t_end), record=names, pf=pf)
    if res.integration.failed[0]:
        print(f"simcore run failed: {res.integration.reason[0]} at "
              f"{res.integration.fail_time[0]:.3f} s")
        return 1
    tr = res.trajectory
    t_ours = np.asarray(tr.t)
    jump = int(np.nonzero((np.diff(t_ours) == 0) & (np.abs(t_ours[:-1] - 1.0) < 1e-9))[0][0])
    pre, post = slice(0, jump + 1), slice(jump + 1, None)
    t_ref = np.asarray(ref["t"])
    before = t_ref <= 1.0 + 1e-9
    col = {b: k for k, b in enumerate(ref["bus"])}
    worst = 0.0
    for name, b in zip(names, case.bus_numbers, strict=True):
        y = tr.column(name)[0]
        mine = np.empty_like(t_ref)
        mine[before] = np.interp(t_ref[before], t_ours[pre], y[pre])
        mine[~before] = np.interp(t_ref[~before], t_ours[post], y[post])
        worst = max(worst, float(np.max(np.abs(mine - ref["v"][:, col[b]]))))
    w = ref["wall_s"]
    print(f"max |v_simcore - v_ANDES| over every bus and {len(t_ref)} ANDES points: {worst:.2e} pu")
    print(f"{'':<22}{'simcore s':>10}{'ANDES s':>10}{'ANDES/simcore':>15}")
    for label, ours, theirs in (("power flow", pf_s, w["power_flow"]),
                                ("criteria eigenvalues", res.wall_s["eigen"], w["eigenvalues"]),
                                ("time domain", res.wall_s["simulation"], w["time_domain"])):
        print(f"{label:<22}{ours:>10.3f}{theirs:>10.3f}{theirs / ours:>15.2f}")
    ss = res.small_signal
    print(f"(simcore eigenvalues: {ss.method} method, {int(ss.n_modes[0])} modes, max Re "
          f"{ss.max_real[0]:.2e}; ANDES: {len(ref['eig'])} modes, max Re "
          f"{np.max(np.real(ref['eig'])):.2e}: the records' D = 0 puts every mode on the "
          f"imaginary axis)")
    print(f"first run in the process (loads the compiled kernels): {cold_s:.3f} s for the power "
          f"flow, the eigenvalues ({cold.wall_s['eigen']:.3f} s) and 2 steps")
    return _eigen_against_andes()


def _eigen_against_andes() -> int:
    """The criteria eigenvalues at ANDES's operating point (its split of Q among the units of a
    bus, validation/activsg2000_eig.py), every mode matched one to one: with the records'
    D = 0 (the half-size problem) and with D = 2 on every unit (the H differ, so D / M is not
    uniform: the general dense eig)."""
    from validation.activsg2000_eig import (
        andes_modes,
        matched_deviation,
        simcore_modes,
        written_case,
    )

    for damping, what in ((0.0, "half-size problem"), (2.0, "general dense eig")):
        raw, dyr = written_case(Path(tempfile.mkdtemp()), damping=damping)
        theirs, their_s, unit_q = andes_modes(raw, dyr, repeats=REPEATS)
        simcore_modes(raw, dyr, unit_q)  # warm, as above
        runs = [simcore_modes(raw, dyr, unit_q) for _ in range(REPEATS)]
        ours, our_s = runs[0][0], float(np.median([wall for _, wall in runs]))
        print(f"eigenvalues, D = {damping:g} on every unit ({what}), ANDES's operating point, "
              f"median of {REPEATS}: simcore {our_s:.3f} s, ANDES EIG {their_s:.3f} s, ratio "
              f"{their_s / our_s:.2f}; {ours.size} modes, max deviation "
              f"{matched_deviation(ours, theirs):.2e}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--kinds", default="gsc,classical")
    parser.add_argument("--t-end", type=float, default=20.0)
    parser.add_argument("--andes", action="store_true", help="the side by side with ANDES 2.0")
    parser.add_argument("--one", nargs=2, metavar=("CASE", "KIND"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(one(*args.one, args.t_end)))
        return 0
    scaling(args.cases.split(","), args.kinds.split(","), args.t_end)
    return side_by_side() if args.andes else 0


if __name__ == "__main__":
    sys.exit(main())
