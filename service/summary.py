"""The run summary: one JSON-ready dict built from a ``RunResult`` (realisation 0), its JSON
text (NaN -> null) and its human-readable rendering."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from campaigns.jsonsafe import jsonable
from simcore.build_machines import machine_models
from simcore.coi import coi_weights
from simcore.criteria import CRITERIA
from simcore.events import GeneratorTrip, ImportTrip, LoadStep
from simcore.metrics import MU_KEYS
from simcore.qep import device_qep, qep_coefficients
from simcore.run import Generators, RunResult

LEAST_DAMPED_SHOWN = 5  # oscillatory pairs and real modes in the text summary
FULL_TABLE_ROWS = 30  # per-bus / per-unit tables longer than this show extremes and a count

CRITERION_TEXT = {
    "cf_settled": "1. internal complex frequency settled over the last window",
    "eig_stable": "2. small-signal stable, max Re(lambda) < 0",
    "eig_fast_ok": "3. no mode faster than T_min",
    "limits_ok": "4. operating limits (frequency band, bus voltages)",
    "sim_ok": "   no numerical failure",
}


def summarise(result: RunResult, settings: dict, total_s: float) -> dict[str, Any]:
    """Everything ``gsc simulate --json`` prints, for realisation 0 of ``result``."""
    b = 0
    pf, ss, system = result.power_flow, result.small_signal, result.system
    gen = Generators.of(system)
    gsc = gen.gsc
    lay = system.layout
    z = result.integration.z[b]
    row = result.verdict.row(b)
    buses = result.gen_buses
    modes = ss.to_frame(b)
    events = contingencies(result)
    return {
        "case": system.case.name,
        "event": _main_event(events),
        "events": events,
        "stable": row["stable"],
        "paper_stable": row["paper_stable"],
        "failure_reason": row["failure_reason"],
        "criteria": row["criteria"],
        "power_flow": {
            "iterations": pf.iterations,
            "max_mismatch": pf.max_mismatch,
            "buses": pf.bus_frame().to_dict(orient="records"),
            "generators": pf.generator_frame().to_dict(orient="records"),
        },
        "eigenvalues": [[lam.real, lam.imag] for lam in ss.valid(b)],
        "zero_mode_removed": bool(ss.zero_mode_removed[b]),
        "active_limits": list(ss.active_limits[b]) if ss.active_limits else [],
        "n_modes": int(ss.n_modes[b]),
        "eigen_method": ss.method,
        "n_modes_total": int(ss.n_modes_total[b]) if ss.n_modes_total is not None
        else int(ss.n_modes[b]),
        "max_real_eig": float(ss.max_real[b]),
        "modes": modes.to_dict(orient="records"),
        "mu": {k: result.mu["total"][k][b] for k in MU_KEYS},
        "mu_per_bus": [
            {"bus": bus, **{k: result.mu["per_bus"][k][b, i] for k in MU_KEYS}}
            for i, bus in enumerate(buses)
        ],
        "metrics": {k: v[b] for k, v in result.metrics.items()},
        "coi": coi_section(result, b),
        "grid_code": grid_code_section(result, b),
        "power_balance": {k: v[b] for k, v in result.power_balance.items()},
        "monitored": monitored_section(result),
        "final": {
            "buses": list(buses),
            "omega": z[gen.omega_cols].tolist(),
            "v": z[lay.v_col(gen.bus_pos)].tolist(),
        },
        "qep": [] if gsc is None else [
            {"bus": bus, **_qep(gsc.params.M[b, i], gsc.params.D[b, i], gsc.params.K[b, i])}
            for i, bus in enumerate(buses[:gsc.n])  # mixed fleets: the converters come first
        ],
        "machines": _machines(system, b),
        "integration": {
            "steps": result.integration.stats.steps,
            "newton_iterations": result.integration.stats.newton_iterations,
            "jacobian_updates": result.integration.stats.jacobian_updates,
            "fail_time": result.integration.fail_time[b],
        },
        "settings": settings,
        "wall_s": {**result.wall_s, "total": total_s},
    }


def coi_section(result: RunResult, b: int = 0) -> dict[str, Any]:
    """CoI frequency metrics (Hz, Hz/s, s) and the weight of every unit (simcore.coi)."""
    system = result.system
    w = coi_weights(system)
    weights = w.weights()[b]
    units = []
    for m in w.units:
        for i, pos in enumerate(m.bus_pos):
            units.append({"bus": system.case.buses[pos].number, "model": m.name,
                          "status": float(m.status[b, i])})
    for k, unit in enumerate(units):
        unit.update({"h_s": float(w.inertia[b, k] / w.rating[k]),
                     "rating_mva": float(w.rating[k] * system.case.base_mva),
                     "weight": float(weights[k])})
    out = {k: v[b] for k, v in result.coi.items()}
    out["rocof_window_s"] = result.scenario.grid_code.rocof_window_s
    out["units"] = units
    return out


def grid_code_section(result: RunResult, b: int = 0) -> dict[str, Any]:
    """The grid-code checks with their bands: reported, not part of the verdict."""
    code, f_n = result.scenario.grid_code, result.system.case.f_hz
    gc = {c: {k: v[b] for k, v in d.items()} for c, d in result.grid_code.items()}
    gc["frequency"]["band_hz"] = list(code.frequency_band(f_n))
    gc["voltage"]["band_kv"] = list(code.voltage_kv)
    gc["voltage"]["band_nominal_kv"] = code.voltage_nominal_kv
    gc["voltage"]["band_pu"] = list(code.voltage_band_pu())
    gc["rocof"]["limit_hz_s"] = code.rocof_hz_s
    gc["rocof"]["window_s"] = code.rocof_window_s
    gc["ok"] = all(bool(gc[c]["ok"]) for c in ("frequency", "voltage", "rocof"))
    gc["part_of_verdict"] = False
    return gc


def monitored_section(result: RunResult) -> dict[str, Any]:
    """The representative buses (area, nominal kV) and the generator buses recorded."""
    case = result.system.case
    buses = []
    for number in result.monitored.get("buses", []):
        bus = case.buses[case.bus_index(number)]
        buses.append({"bus": number, "area": bus.area, "base_kv": bus.base_kv})
    return {"buses": buses, "unit_buses": list(result.monitored.get("unit_buses", [])),
            "choice": ("given" if result.scenario.monitor_buses is not None
                       else "per area: highest nominal kV, then largest generation")}


def contingencies(result: RunResult) -> list[dict[str, Any]]:
    """The run's events in time order, each ``{"kind", "time_s", ...}``: a load step
    ``{bus, p, q}`` (pu system base, realisation 0's sign applied); a generator trip
    ``{bus, id, mw_lost, share_of_load}``: the unit's electrical P at the operating point (MW)
    and its share of the total load P there (%), and ``mw_lost_total``,
    ``share_of_load_total``: the same for all the run's trips together; an import trip is
    ``kind = "import_trip"``."""
    case, pf = result.system.case, result.power_flow
    load_mw = sum(ld.demand(pf.v[case.bus_index(ld.bus)]).real for ld in case.loads)
    load_mw *= case.base_mva
    out = []
    for ev in sorted(result.scenario.events, key=lambda e: e.time):
        if isinstance(ev, GeneratorTrip):  # an import trip too (kind "import_trip")
            k = ev.position(case)
            mw = float(pf.gen_p[k]) * case.base_mva
            kind = "import_trip" if isinstance(ev, ImportTrip) else "generator_trip"
            out.append({"kind": kind, "bus": ev.bus,
                        "id": case.generators[k].machine_id.strip() or None,
                        "time_s": ev.time, "mw_lost": mw,
                        "share_of_load": 100.0 * mw / load_mw if load_mw else None})
        elif isinstance(ev, LoadStep):
            sign = float(np.ravel(ev.sign)[0])
            out.append({"kind": "load_step", "bus": ev.bus, "time_s": ev.time,
                        "p": sign * float(np.ravel(ev.p)[0]),
                        "q": sign * float(np.ravel(ev.q)[0])})
        else:
            out.append({"kind": type(ev).__name__, "time_s": ev.time})
    _trip_totals(out)
    return out


TRIP_KINDS = ("generator_trip", "import_trip")


def _main_event(events: list[dict]) -> dict | None:
    """The first generator or import trip, else the first event, else None (``event`` in the
    JSON)."""
    trips = [ev for ev in events if ev["kind"] in TRIP_KINDS]
    return (trips or events or [None])[0]


def _trip_totals(events: list[dict]) -> None:
    """Add the run's totals to every trip entry (so ``event`` stays an entry of ``events``)."""
    trips = [ev for ev in events if ev["kind"] in TRIP_KINDS]
    shares = [ev["share_of_load"] for ev in trips]
    total = {"mw_lost_total": sum(ev["mw_lost"] for ev in trips),
             "share_of_load_total": None if None in shares else sum(shares)}
    for ev in trips:
        ev.update(total)


def _machines(system, b: int) -> list[dict[str, Any]]:
    """Initial conditions of every synchronous machine: ``delta_deg`` (rotor angle, degrees),
    ``ed1``, ``eq1`` (``E'd``, ``E'q``, pu) and ``efd`` (field voltage, pu); ``[]`` for GSC."""
    out = []
    for m in machine_models(system):
        ic = m.initial_conditions(system.x0[b])
        for i, pos in enumerate(m.bus_pos):
            out.append({"bus": system.case.buses[pos].number, "model": m.kind,
                        **{k: float(ic[k][i]) for k in ("delta_deg", "ed1", "eq1", "efd")}})
    return out


def _qep(M: np.ndarray, D: np.ndarray, K: np.ndarray) -> dict[str, Any]:
    try:
        return device_qep(M, D, K).to_dict()
    except ValueError as exc:  # identically zero polynomial: every l is an eigenvalue
        return {"coefficients": qep_coefficients(M, D, K).tolist(), "roots": [], "error": str(exc)}


def to_json(summary: dict, indent: int | None = None) -> str:
    """Strict JSON (never ``NaN``)."""
    return json.dumps(jsonable(summary), indent=indent, allow_nan=False)


def _num(value: Any, fmt: str = ".6g") -> str:
    return (
        "n/a"
        if value is None or (isinstance(value, float) and not math.isfinite(value))
        else format(value, fmt)
    )


def _damping_key(mode: dict) -> tuple[float, float]:
    zeta = mode["damping_ratio"]
    return (zeta if math.isfinite(zeta) else math.inf, -mode["re"])


def _event_text(ev: dict | None) -> str:
    if ev is None:
        return "event: none"
    return (
        f"event: load step {ev['p']:+g} pu P {ev['q']:+g} pu Q (system base) "
        f"at bus {ev['bus']}, t = {ev['time']} s"
    )


def _trip_text(ev: dict) -> str:
    unit = f"bus {ev['bus']}" + (f" (ID {ev['id']!r})" if ev["id"] is not None else "")
    share = "" if ev["share_of_load"] is None else f", {ev['share_of_load']:.2f} % of the load"
    what = "import trip" if ev["kind"] == "import_trip" else "generator trip"
    return (f"event: {what} at {unit}, t = {ev['time_s']} s: {ev['mw_lost']:.2f} MW "
            f"lost{share}")


def _event_lines(s: dict) -> list[str]:
    """One line per event, in time order (``event: none`` without any)."""
    if "events" not in s:  # a summary written before the events list existed
        return [_event_text(s["settings"]["event"])]
    lines = []
    for ev in s["events"]:
        if ev["kind"] in TRIP_KINDS:
            lines.append(_trip_text(ev))
        elif ev["kind"] == "load_step":
            lines.append(_event_text({**ev, "time": ev["time_s"]}))
        else:
            lines.append(f"event: {ev['kind']} at t = {ev['time_s']} s")
    return lines or [_event_text(None)]


def _extremes(rows: list[dict], key: str, label: str, fmt: str, unit: str) -> str:
    """``label: min X (bus a), max Y (bus b)`` over ``rows`` (non-finite values skipped)."""
    good = [r for r in rows if r[key] is not None and math.isfinite(r[key])]
    if not good:
        return f"  {label}: n/a"
    lo = min(good, key=lambda r: r[key])
    hi = max(good, key=lambda r: r[key])
    return (f"  {label}: min {format(lo[key], fmt)}{unit} (bus {lo['bus']}), "
            f"max {format(hi[key], fmt)}{unit} (bus {hi['bus']})")


def _table(rows: list[dict], full: list[str], summary: list[str], what: str) -> list[str]:
    """``full`` (one line per row) for up to FULL_TABLE_ROWS rows, else a count line and the
    ``summary`` lines (extremes)."""
    if len(rows) <= FULL_TABLE_ROWS:
        return full
    return [f"  {len(rows)} {what} (more than {FULL_TABLE_ROWS}: extremes only; every row is "
            "in --json)", *summary]


def _coi_lines(s: dict) -> list[str]:
    """CoI frequency, grid-code checks and power balance (absent in older summaries)."""
    if "coi" not in s:
        return []
    c, gc, pb = s["coi"], s["grid_code"], s["power_balance"]
    fr, vo, ro = gc["frequency"], gc["voltage"], gc["rocof"]
    ok = lambda x: "pass" if x else "FAIL"  # noqa: E731
    return [
        "", "centre-of-inertia frequency (H-weighted):",
        f"  nadir {_num(c['nadir_hz'], '.4f')} Hz at {_num(c['nadir_time_s'], '.3f')} s, "
        f"zenith {_num(c['zenith_hz'], '.4f')} Hz, final {_num(c['final_hz'], '.4f')} Hz",
        f"  RoCoF {_num(c['rocof_hz_s'], '.4g')} Hz/s over {c['rocof_window_s']:g} s "
        f"(steepest step {_num(c['rocof_instant_hz_s'], '.4g')} Hz/s)",
        "grid code (reported, not part of the verdict):",
        f"  {ok(fr['ok'])}  frequency in [{fr['band_hz'][0]:g}, {fr['band_hz'][1]:g}] Hz: "
        f"worst {_num(fr['worst_hz'], '.4f')} Hz at {_num(fr['time_s'], '.3f')} s",
        f"  {ok(vo['ok'])}  voltage in [{vo['band_kv'][0]:g}, {vo['band_kv'][1]:g}] kV on "
        f"{vo['band_nominal_kv']:g} kV: worst {_num(vo['worst_kv'], '.2f')} kV "
        f"({_num(vo['worst_pu'], '.4f')} pu) at bus {vo['bus']}, {_num(vo['time_s'], '.3f')} s",
        f"  {ok(ro['ok'])}  RoCoF <= {ro['limit_hz_s']:g} Hz/s over {ro['window_s']:g} s: "
        f"worst {_num(ro['worst_hz_s'], '.4g')} Hz/s at {_num(ro['time_s'], '.3f')} s",
        f"power balance: generation change {_num(pb['generation_change_mw'], '.3f')} MW = "
        f"lost infeed {_num(pb['lost_infeed_mw'], '.3f')} + load change "
        f"{_num(pb['load_change_mw'], '.3f')} + loss change {_num(pb['loss_change_mw'], '.3f')}"
        f" MW; residual {_num(pb['residual_pct'], '.2g')} % ({ok(pb['ok'])})",
    ]


def render_text(s: dict) -> str:
    """The default (human) output of ``gsc simulate``."""
    st = s["settings"]
    n_gen = len(s["final"]["buses"])
    if st.get("generators", "gsc") == "gsc":
        units = (f"{n_gen} GSC converters, preset {st['preset']}"
                 f"{' (dual ordering)' if st['dual'] else ''}")
    else:
        damping = "the data's" if st["damping"] is None else f"{st['damping']:g}"
        units = (f"{n_gen} synchronous machines ({st['generators']}), exciter "
                 f"{st['exciter']}, governor {st['governor']}, pss {st['pss']}, D = {damping}")
    lines = [
        f"case {s['case']}: {units}, t_end = {st['t_end']} s, "
        f"dt = {st['dt']} s{' (adaptive)' if st['adaptive'] else ''}, "
        f"load model {st['load_model']}",
        *_event_lines(s),
    ]
    if st["params"]:
        lines.append("parameters: " + ", ".join(f"{k}={v:g}" for k, v in st["params"].items()))
    verdict = "STABLE" if s["stable"] else f"UNSTABLE ({s['failure_reason']})"
    lines += [
        "",
        f"verdict: {verdict}  (paper criteria 1-3: "
        f"{'stable' if s['paper_stable'] else 'unstable'})",
    ]
    for name in CRITERIA:
        ok = s["criteria"][name]
        text = CRITERION_TEXT[name]
        if name == "cf_settled" and s["machines"]:
            text = "1. rotor speeds settled over the last window"
        lines.append(f"  {'pass' if ok else 'FAIL'}  {name:<12} {text}")
    lines += [
        "",
        f"power flow ({s['power_flow']['iterations']} iterations, max mismatch "
        f"{s['power_flow']['max_mismatch']:.1e} pu); pu system base",
    ]
    buses, gens = s["power_flow"]["buses"], s["power_flow"]["generators"]
    lines += _table(
        buses,
        ["  bus   v [pu]   theta [deg]"]
        + [f"  {r['bus']:>3}  {r['v']:8.5f}  {r['theta_deg']:11.5f}" for r in buses],
        [_extremes(buses, "v", "v", ".5f", " pu"),
         _extremes(buses, "theta_deg", "theta", ".5f", " deg")], "buses")
    lines += _table(
        gens,
        ["  generator bus   p [pu]    q [pu]"]
        + [f"  {r['bus']:>13}  {r['p']:8.5f}  {r['q']:8.5f}" for r in gens],
        [_extremes(gens, "p", "generator p", ".5f", " pu"),
         _extremes(gens, "q", "generator q", ".5f", " pu"),
         f"  total generation p = {sum(r['p'] for r in gens):.5f} pu"], "generators")
    if s["machines"]:
        lines += ["", "machine initial conditions:"]
        lines += _table(
            s["machines"],
            ["  bus  model      delta [deg]   E'd [pu]   E'q [pu]   Efd [pu]"]
            + [f"  {r['bus']:>3}  {r['model']:<9} {r['delta_deg']:12.4f} {r['ed1']:10.4f} "
               f"{r['eq1']:10.4f} {r['efd']:10.4f}" for r in s["machines"]],
            [_extremes(s["machines"], "delta_deg", "delta", ".4f", " deg"),
             _extremes(s["machines"], "efd", "Efd", ".4f", " pu")], "machines")
    lines += [
        "",
        f"eigenvalues: {s['n_modes']} modes"
        f"{'' if s['eigen_method'] == 'dense' else ' of ' + str(s['n_modes_total'])}"
        f"{'' if s['eigen_method'] == 'dense' else ' (sparse: rightmost and fastest)'}"
        f"{' (structural zero mode removed)' if s['zero_mode_removed'] else ''}, "
        f"max Re = {_num(s['max_real_eig'], '.6g')} 1/s",
        "  least damped:        re [1/s]      im [rad/s]  damping   f [Hz]  dominant states",
    ]
    shown = sorted((m for m in s["modes"] if m["im"] >= 0), key=_damping_key)[:LEAST_DAMPED_SHOWN]
    lines += [
        f"  {m['re']:20.6g}  {m['im']:14.6g}  {_num(m['damping_ratio'], '7.4f')}  "
        f"{m['frequency_hz']:7.4f}  {m['dominant_states']}"
        for m in shown
    ]
    if s["active_limits"]:
        lines.append("  limits binding at the operating point (linearised without them): "
                     + ", ".join(s["active_limits"]))
    mu = s["mu"]
    lines += [
        "",
        "mu (post-disturbance):  " + "  ".join(f"{k} = {_num(mu[k], '.4e')}" for k in MU_KEYS),
    ]
    per_bus = s["mu_per_bus"]
    lines += _table(
        per_bus,
        [f"  bus {r['bus']:>3}:  " + "  ".join(f"{k} = {_num(r[k], '.4e')}" for k in MU_KEYS)
         for r in per_bus],
        [_extremes(per_bus, "ts", "mu ts per bus", ".4e", "")], "generator buses")
    lines += ["", "metrics:"]
    lines += [f"  {k:<17} {_num(v)}" for k, v in s["metrics"].items()]
    lines += _coi_lines(s)
    what = "internal omega" if not s["machines"] else "rotor speed omega"
    lines += ["", f"final state ({what}, terminal v):"]
    final = [{"bus": bus, "omega": w, "v": v} for bus, w, v in
             zip(s["final"]["buses"], s["final"]["omega"], s["final"]["v"], strict=True)]
    lines += _table(
        final,
        [f"  bus {r['bus']:>3}:  omega = {_num(r['omega'], '.10f')} pu  "
         f"v = {_num(r['v'], '.6f')} pu" for r in final],
        [_extremes(final, "omega", "omega", ".10f", " pu"),
         _extremes(final, "v", "v", ".6f", " pu")], "units")
    walls = s["wall_s"]
    lines += ["", "wall time: " + ", ".join(f"{k} {v:.3f} s" for k, v in walls.items())]
    return "\n".join(lines) + "\n"
