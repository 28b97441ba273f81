"""One scenario's section of ``study.json`` and its series for the report, from its run."""

from __future__ import annotations

import math

import numpy as np

from simcore.run import RunResult

MU_NAMES = ("mu_t_rho", "mu_t_omega", "mu_t", "mu_s_omega", "mu_s_v", "mu_s", "mu_ts")


def mu_values(result: RunResult, b: int = 0) -> dict[str, float]:
    """The paper's table: ``mu_t = mu_t,rho + mu_t,omega``, ``mu_s = mu_s,omega + mu_s,v``,
    ``mu_ts = mu_t + mu_s`` (simcore.metrics, weighted, summed over the generator buses)."""
    tot = {k: float(v[b]) for k, v in result.mu["total"].items()}
    return {"mu_t_rho": tot["t_rho"], "mu_t_omega": tot["t_omega"],
            "mu_t": tot["t_rho"] + tot["t_omega"], "mu_s_omega": tot["s_omega"],
            "mu_s_v": tot["s_v"], "mu_s": tot["s_omega"] + tot["s_v"], "mu_ts": tot["ts"]}


def grid_code_values(result: RunResult, b: int = 0) -> dict:
    """The grid-code checks (worst value and time of each) with their bands; reported, not
    part of the verdict."""
    code, f_n = result.scenario.grid_code, result.system.case.f_hz
    gc = {c: {k: _scalar(v[b]) for k, v in d.items()} for c, d in result.grid_code.items()}
    gc["frequency"]["band_hz"] = list(code.frequency_band(f_n))
    gc["voltage"]["band_kv"] = list(code.voltage_kv)
    gc["voltage"]["band_nominal_kv"] = code.voltage_nominal_kv
    gc["rocof"]["limit_hz_s"] = code.rocof_hz_s
    gc["rocof"]["window_s"] = code.rocof_window_s
    gc["ok"] = all(bool(gc[c]["ok"]) for c in ("frequency", "voltage", "rocof"))
    gc["part_of_verdict"] = False
    return gc


def section(result: RunResult, b: int = 0) -> dict:
    """Verdict, criteria, the seven mu, CoI nadir/final/RoCoF, grid code, power balance,
    eigen summary and wall times of realisation ``b``."""
    row = result.verdict.row(b)
    integ = result.integration
    return {
        "stable": row["stable"], "paper_stable": row["paper_stable"],
        "failure_reason": row["failure_reason"], "criteria": row["criteria"],
        "max_real_eig": float(result.small_signal.max_real[b]),
        "mu": mu_values(result, b),
        "coi": {k: _scalar(v[b]) for k, v in result.coi.items()},
        "grid_code": grid_code_values(result, b),
        "power_balance": {k: _scalar(v[b]) for k, v in result.power_balance.items()},
        "metrics": {k: _scalar(v[b]) for k, v in result.metrics.items()},
        "integration": {"steps": integ.stats.steps, "failed": bool(integ.failed[b]),
                        "fail_time_s": _scalar(integ.fail_time[b]),
                        "reason": str(integ.reason[b])},
        "wall_s": dict(result.wall_s),
    }


def series(result: RunResult, b: int = 0) -> dict[str, np.ndarray]:
    """``t`` (s), ``f_coi`` (Hz), ``v_kv_<bus>`` of the monitored buses (kV), ``p_conv``,
    ``q_conv`` (total of the converters, MW / Mvar; absent without converters) and
    ``p_<bus>``, ``q_<bus>`` of the named units (MW / Mvar)."""
    case, s = result.system.case, result.series
    out = {"t": np.asarray(s["t"]), "f_coi": case.f_hz * s["omega_coi"][b]}
    traj = result.trajectory
    if traj is not None:
        out["t_traj"] = traj.t
        for bus in result.monitored.get("buses", []):
            kv = case.buses[case.bus_index(bus)].base_kv
            out[f"v_kv_{bus}"] = traj.column(f"v_{bus}")[b] * kv
    if "p_gsc" in s and result.system.has_model("gsc"):
        out["p_conv"] = s["p_gsc"][b] * case.base_mva
        out["q_conv"] = s["q_gsc"][b] * case.base_mva
    for k, bus in enumerate(result.monitored.get("unit_buses", [])):
        if "p_gen" in s:
            out[f"p_{bus}"] = s["p_gen"][b, :, k] * case.base_mva
            out[f"q_{bus}"] = s["q_gen"][b, :, k] * case.base_mva
    return out


def _scalar(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
