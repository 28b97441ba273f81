"""Files written by ``gsc simulate --out DIR``: time series, summary JSON and a plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from service.errors import CLIError
from service.summary import to_json
from simcore.build_machines import machine_models
from simcore.run import RunResult

FORMATS = ("csv", "parquet")  # the choices of --format


def converter_names(result: RunResult) -> list[str]:
    """Generator name suffixes: the terminal bus number (``<bus>_<k>`` where a bus has several)
    of every converter, or of every synchronous machine."""
    if result.system.has_model("gsc"):
        return [label.removeprefix("gsc_") for label in result.system.model("gsc").labels]
    return [lab.removeprefix("sm_") for m in machine_models(result.system) for lab in m.labels]


def timeseries_frame(result: RunResult, b: int = 0) -> pd.DataFrame:
    """Columns ``t`` (s); ``v_<bus>`` (pu), ``theta_<bus>`` (deg, unwrapped) for every bus in
    case order; ``omega_<bus>`` (pu), ``rho_<bus>`` (1/s) of every converter's internal voltage
    (synchronous machines: ``omega_<bus>`` only, the rotor speed).
    An event gives two rows with the same ``t`` (before and after the jump)."""
    traj = result.trajectory
    if traj is None:
        raise ValueError("the run kept no trajectory (record=False)")
    cols: dict[str, np.ndarray] = {"t": traj.t}
    for bus in result.system.case.bus_numbers:
        cols[f"v_{bus}"] = traj.column(f"v_{bus}")[b]
        cols[f"theta_{bus}"] = np.rad2deg(traj.column(f"theta_{bus}")[b])
    gsc = result.system.has_model("gsc")
    for name in converter_names(result):
        if gsc:
            cols[f"omega_{name}"] = traj.column(f"gsc_{name}.omega")[b]
            cols[f"rho_{name}"] = traj.column(f"gsc_{name}.rho")[b]
        else:  # synchronous machines: rotor speed, no internal rho
            cols[f"omega_{name}"] = traj.column(f"sm_{name}.omega")[b]
    cols.update(monitor_columns(result, b))
    return pd.DataFrame(cols)


def monitor_columns(result: RunResult, b: int = 0) -> dict[str, np.ndarray]:
    """``omega_coi`` (pu, simcore.coi), ``v_kv_<bus>`` of the monitored buses (kV),
    ``p_gsc``, ``q_gsc`` (all converters) and ``p_gen_<bus>``, ``q_gen_<bus>`` of the
    monitored generator buses (pu system base)."""
    series, case = result.series, result.system.case
    if "omega_coi" not in series:
        return {}
    cols = {"omega_coi": series["omega_coi"][b]}
    traj = result.trajectory
    for bus in result.monitored.get("buses", []):
        kv = case.buses[case.bus_index(bus)].base_kv
        cols[f"v_kv_{bus}"] = traj.column(f"v_{bus}")[b] * kv
    if "p_gsc" in series:
        cols["p_gsc"], cols["q_gsc"] = series["p_gsc"][b], series["q_gsc"][b]
        for k, bus in enumerate(result.monitored.get("unit_buses", [])):
            cols[f"p_gen_{bus}"] = series["p_gen"][b, :, k]
            cols[f"q_gen_{bus}"] = series["q_gen"][b, :, k]
    return cols


def write_outputs(result: RunResult, summary: dict, out: Path, fmt: str = "csv") -> list[Path]:
    """Write ``timeseries.<fmt>``, ``summary.json`` and ``plot.png`` into ``out`` (created)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CLIError("--out", f"cannot create {out}: {exc.strerror or exc}") from None
    frame = timeseries_frame(result)
    series = out / f"timeseries.{fmt}"
    if fmt == "csv":
        frame.to_csv(series, index=False)
    else:
        frame.to_parquet(series, index=False)
    summary_path = out / "summary.json"
    summary_path.write_text(to_json(summary, indent=2) + "\n")
    plot_path = out / "plot.png"
    plot_timeseries(frame, converter_names(result), plot_path, title=_title(summary))
    return [series, summary_path, plot_path]


def _title(summary: dict) -> str:
    st = summary["settings"]
    verdict = "stable" if summary["stable"] else f"unstable ({summary['failure_reason']})"
    if st.get("generators", "gsc") != "gsc":
        return f"{summary['case']}, {st['generators']} machines: {verdict}"
    return f"{summary['case']}, preset {st['preset']}: {verdict}"


def plot_timeseries(frame: pd.DataFrame, names: list[str], path: Path, title: str = "") -> None:
    """Two panels against time: internal frequency ``omega`` (pu) and terminal voltage (pu) of
    every converter, one line per bus. Uses the Agg canvas; no pyplot state."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 6.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_f, ax_v = fig.subplots(2, 1, sharex=True)
    t = frame["t"].to_numpy()
    for name in names:
        bus = name.split("_")[0]
        ax_f.plot(t, frame[f"omega_{name}"], label=f"bus {name}")
        ax_v.plot(t, frame[f"v_{bus}"], label=f"bus {name}")
    ax_f.set_ylabel("internal frequency ω (pu)")
    ax_v.set_ylabel("terminal voltage v (pu)")
    ax_v.set_xlabel("time t (s)")
    ax_f.ticklabel_format(axis="y", useOffset=False)
    ax_v.ticklabel_format(axis="y", useOffset=False)
    for ax in (ax_f, ax_v):
        ax.grid(True, alpha=0.3)
        ax.legend(title="IBR", loc="best")
    if title:
        ax_f.set_title(title)
    fig.savefig(path, dpi=110)
