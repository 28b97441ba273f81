"""``run_study``: the case and event once, the sm base, the dVSM base, the matching, the four
runs; ``write_study``: ``study.json`` and ``report.html``."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from campaigns.study import matching
from campaigns.study.dvsm_base import dvsm_base
from campaigns.study.results import section, series
from campaigns.study.scenarios import (
    CONVERTER_SCENARIOS,
    SCENARIO_TEXT,
    SM,
    ConverterParams,
    build_scenario,
    preset_params,
)
from campaigns.study.setup import StudyCase, StudyError, StudyOptions, prepare_case
from simcore.build import PAPER_FLEET_MACHINES, unit_assignment
from simcore.fleet import FleetError, describe
from simcore.machines_data import DynamicDataError
from simcore.run import RunResult, simulate

SCENARIOS = (SM, *CONVERTER_SCENARIOS)
SCHEMA_VERSION = 1


@dataclass(frozen=True)
class StudyResult:
    """``summary``: the JSON-ready content of ``study.json``; ``series``: per scenario the
    report's time series (:func:`campaigns.study.results.series`)."""

    summary: dict
    series: dict[str, dict[str, np.ndarray]]


def run_study(opt: StudyOptions, log: Callable[[str], None] | None = None) -> StudyResult:
    """Run the study; raises :class:`StudyError` for bad input. Scenario verdicts (also an
    unstable sm base) are results, not errors."""
    say = log or (lambda _msg: None)
    t_start = time.perf_counter()
    unknown = [s for s in opt.scenarios if s not in SCENARIOS]
    if unknown or SM not in opt.scenarios:
        raise StudyError(f"--scenarios: expected sm and any of {', '.join(SCENARIOS[1:])}, "
                         f"got {', '.join(opt.scenarios)}")
    sc = prepare_case(opt)
    event = sc.event()
    say(f"{sc.case.name}: {_event_words(event)}")
    bases: dict[str, tuple[ConverterParams, dict]] = {}
    for name in opt.scenarios[1:]:
        if name == "dvsm":
            bases[name] = dvsm_base(opt.dvsm_from, opt.data_dir)
        else:
            bases[name] = (preset_params(name), {"from": "preset", "preset": name})
    monitor_pos = np.array([sc.case.bus_index(b) for b in sc.monitor_buses], dtype=int)
    record = [f"v_{b}" for b in sc.monitor_buses]
    runs: dict[str, RunResult] = {}
    out: dict[str, dict] = {}
    say("sm: the synchronous base")
    runs[SM] = _run(sc, opt, SM, None, record)
    out[SM] = section(runs[SM])
    sm_q = _quantities(runs[SM], sc, opt, monitor_pos)
    out[SM]["matching_quantities"] = sm_q.to_dict()
    notes = matching.target_notes(out[SM], out[SM]["max_real_eig"], sm_q)
    t_d = opt.trip_time
    short = min(opt.t_end, t_d + opt.grid_code.rocof_window_s + 2 * opt.dt)
    ss_t_end = opt.match_t_end or opt.t_end
    for name in opt.scenarios[1:]:
        base, provenance = bases[name]
        params, match_rec = base, {"enabled": False, "reason": "--match none"}
        if opt.match:
            say(f"{name}: matching {', '.join(opt.match)} to the sm base")

            def run_probe(p: ConverterParams, t_end, name=name) -> matching.Quantities:
                return matching.probe(build_scenario(sc, opt, name, p, t_end), sc.power_flow,
                                      monitor_pos)

            t0 = time.perf_counter()
            params, match_rec = matching.match_converters(run_probe, base, sm_q, notes,
                                                          opt.match, short, ss_t_end)
            match_rec = {"enabled": True, "what": list(opt.match), **match_rec,
                         "wall_s": time.perf_counter() - t0,
                         "probe_t_end_s": {"rocof": short, "steady_state": ss_t_end}}
        say(f"{name}: the run")
        runs[name] = _run(sc, opt, name, params, record)
        out[name] = section(runs[name])
        out[name]["matching_quantities"] = _quantities(runs[name], sc, opt,
                                                       monitor_pos).to_dict()
        out[name]["parameters"] = {"base": base.to_dict(), "base_from": provenance,
                                   "matched": params.to_dict(), "matching": match_rec}
    for name, s in out.items():
        s["description"] = SCENARIO_TEXT[name]
        s["fleet"] = _fleet(runs[name], sc, name)
    summary = {
        "schema_version": SCHEMA_VERSION,
        "case": sc.case.name,
        "case_arg": opt.case,
        "dyr": opt.dyr,
        "grid": _grid(sc),
        "event": event,
        "settings": _settings(opt),
        "monitored": {"buses": list(sc.monitor_buses), "named_units": list(sc.named_units)},
        "scenarios": out,
        "table": [{"scenario": n, **out[n]["mu"]} for n in out],
        "wall_s": time.perf_counter() - t_start,
    }
    summary["words"] = scenario_words(summary)
    return StudyResult(summary, {n: series(r) for n, r in runs.items()})


def _run(sc: StudyCase, opt: StudyOptions, name: str, params, record) -> RunResult:
    try:
        return simulate(build_scenario(sc, opt, name, params), record=record,
                        pf=sc.power_flow)
    except (FleetError, DynamicDataError) as exc:
        raise StudyError(f"--case: scenario {name}: {exc}") from None


def _quantities(result: RunResult, sc: StudyCase, opt: StudyOptions,
                monitor_pos: np.ndarray) -> matching.Quantities:
    integ = result.integration
    lay = result.system.layout
    return matching.quantities(
        result.series["t"], result.series["omega_coi"][0], sc.case.f_hz, opt.trip_time,
        opt.grid_code.rocof_window_s, np.asarray(sc.power_flow.v)[monitor_pos],
        integ.z[0, lay.v_col(monitor_pos)], bool(integ.failed[0]), float(integ.fail_time[0]))


def _fleet(result: RunResult, sc: StudyCase, name: str) -> dict:
    sce = result.scenario
    assignment = unit_assignment(sc.case, sce.fleet, sce.machines or PAPER_FLEET_MACHINES,
                                 sc.imports)
    return describe(sc.case, assignment)


def _grid(sc: StudyCase) -> dict:
    case = sc.case
    areas = sorted({b.area for b in case.buses})
    return {"name": case.name, "buses": len(case.buses), "branches": len(case.branches),
            "generators": len(case.generators), "areas": len(areas),
            "f_hz": case.f_hz, "base_mva": case.base_mva, "load_mw": sc.load_mw,
            "generation_mw": float(np.sum(sc.power_flow.gen_p)) * case.base_mva}


def _settings(opt: StudyOptions) -> dict:
    gc = opt.grid_code
    return {"t_end_s": opt.t_end, "dt_s": opt.dt, "trip_time_s": opt.trip_time,
            "trip_largest": opt.n_largest, "trip_generators": [
                {"bus": b, "id": i} for b, i in opt.trip_generators],
            "trip_imports": [{"bus": b, "mw": mw} for b, mw in opt.trip_imports],
            "match": list(opt.match), "match_t_end_s": opt.match_t_end,
            "dvsm_from": opt.dvsm_from, "renewables": opt.renewables,
            "load_model": opt.load_model, "filter": opt.filter.to_dict(),
            "scenarios": list(opt.scenarios),
            "grid_code": {"frequency_hz": gc.frequency_hz, "voltage_kv": list(gc.voltage_kv),
                          "voltage_nominal_kv": gc.voltage_nominal_kv,
                          "rocof_hz_s": gc.rocof_hz_s, "rocof_window_s": gc.rocof_window_s}}


def _event_words(event: dict) -> str:
    parts = []
    for t in event["trips"]:
        what = "import" if t["kind"] == "import_trip" else "generator"
        unit = f"{t['bus']}" + (f" (id {t['id']})" if t["id"] and what == "generator" else "")
        parts.append(f"the {what} at bus {unit}, {t['mw_lost']:.1f} MW")
    share = event["share_of_load_pct"]
    return (f"loss of {' and '.join(parts)} at t = {event['time_s']:g} s: "
            f"{event['mw_lost']:.1f} MW lost"
            + (f", {share:.2f} % of the {event['load_mw']:.0f} MW load" if share else ""))


def scenario_words(summary: dict) -> dict[str, str]:
    """The scenario in words (grid, fleet, event, MW lost), from the numbers of the run."""
    g = summary["grid"]
    sm_fleet = summary["scenarios"][SM]["fleet"]
    conv = next((s["fleet"] for n, s in summary["scenarios"].items() if n != SM), {})
    kinds = {"machine": "synchronous machines", "gsc": "GSC converters",
             "static": "constant-power renewables/imports", "gfl": "grid-following renewables",
             "infinite": "infinite buses"}

    def fleet_words(fleet: dict) -> str:
        return ", ".join(f"{d['count']} {kinds.get(k, k)} ({d['mva']:.0f} MVA)"
                         for k, d in fleet.items())

    return {
        "grid": (f"{g['name']}: {g['buses']} buses, {g['branches']} branches, "
                 f"{g['generators']} generating units in {g['areas']} area(s), "
                 f"{g['f_hz']:g} Hz; load {g['load_mw']:.0f} MW, generation "
                 f"{g['generation_mw']:.0f} MW at the operating point"),
        "fleet_sm": fleet_words(sm_fleet),
        "fleet_converters": fleet_words(conv) if conv else "",
        "event": _event_words(summary["event"]),
    }


def write_study(result: StudyResult, out: Path) -> list[Path]:
    """Write ``study.json`` and ``report.html`` into ``out`` (created)."""
    from campaigns.study.report import render_report

    out.mkdir(parents=True, exist_ok=True)
    path_json = out / "study.json"
    path_json.write_text(json.dumps(_jsonable(result.summary), indent=1, allow_nan=False)
                         + "\n")
    path_html = out / "report.html"
    path_html.write_text(render_report(result.summary, result.series))
    return [path_json, path_html]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | np.ndarray):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj
