"""``report.html`` of a study: the scenario in words, the paper's table of ``mu`` per
scenario, the verdicts, the matching, and the paper's figure types (CoI frequency of the four
scenarios, representative voltages, total converter P and Q, two named units' P and Q). One
self-contained file: figures are base64 PNG (matplotlib, Agg canvas), the CSS is the campaign
report's; the page is a Jinja2 template (``campaigns/templates/study.html.j2``)."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from campaigns.report import CSS, _png
from campaigns.report_sections import render
from campaigns.study.results import MU_NAMES

COLOURS = {"sm": "#222222", "vsm": "#1f77b4", "vsm_coupled": "#2ca02c", "dvsm": "#d62728"}
MU_LABELS = {"mu_t_rho": "μ<sub>t,ρ</sub>", "mu_t_omega": "μ<sub>t,ω</sub>",
             "mu_t": "μ<sub>t</sub>", "mu_s_omega": "μ<sub>s,ω</sub>",
             "mu_s_v": "μ<sub>s,v</sub>", "mu_s": "μ<sub>s</sub>", "mu_ts": "μ<sub>ts</sub>"}


def _figure(rows: int, height: float = 3.0) -> tuple[Figure, list]:
    fig = Figure(figsize=(9, height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def _finish(axes, ylabel: list[str]) -> None:
    for ax, lab in zip(axes, ylabel, strict=True):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time t (s)")


def coi_figure(series: dict) -> str:
    fig, (ax,) = _figure(1, 3.6)
    for name, s in series.items():
        ax.plot(s["t"], s["f_coi"], color=COLOURS.get(name), label=name)
    _finish([ax], ["CoI frequency (Hz)"])
    return _png(fig)


def voltage_figure(series: dict, buses: list[int]) -> str:
    fig, axes = _figure(len(series), 2.4)
    for ax, (name, s) in zip(axes, series.items(), strict=True):
        for bus in buses:
            key = f"v_kv_{bus}"
            if key in s:
                ax.plot(s["t_traj"], s[key], lw=1, label=f"bus {bus}")
        ax.set_title(name, fontsize=9, loc="left")
    _finish(axes, ["voltage (kV)"] * len(axes))
    return _png(fig)


def converter_figure(series: dict) -> str | None:
    conv = {n: s for n, s in series.items() if "p_conv" in s}
    if not conv:
        return None
    fig, (ax_p, ax_q) = _figure(2, 3.0)
    for name, s in conv.items():
        ax_p.plot(s["t"], s["p_conv"], color=COLOURS.get(name), label=name)
        ax_q.plot(s["t"], s["q_conv"], color=COLOURS.get(name), label=name)
    _finish([ax_p, ax_q], ["converters' total P (MW)", "converters' total Q (Mvar)"])
    return _png(fig)


def units_figure(series: dict, units: list[int]) -> str | None:
    if not units:
        return None
    fig, axes = _figure(2 * len(units), 2.4)
    for i, bus in enumerate(units):
        for name, s in series.items():
            if f"p_{bus}" in s:
                axes[2 * i].plot(s["t"], s[f"p_{bus}"], color=COLOURS.get(name), label=name)
                axes[2 * i + 1].plot(s["t"], s[f"q_{bus}"], color=COLOURS.get(name),
                                     label=name)
    labels = []
    for bus in units:
        labels += [f"P at bus {bus} (MW)", f"Q at bus {bus} (Mvar)"]
    _finish(axes, labels)
    return _png(fig)


def render_report(summary: dict, series: dict[str, dict[str, np.ndarray]]) -> str:
    buses = summary["monitored"]["buses"]
    units = summary["monitored"]["named_units"]
    figures = [
        ("Centre-of-inertia frequency of the scenarios", coi_figure(series)),
        ("Voltages at the representative buses (one per area)", voltage_figure(series, buses)),
        ("Total active and reactive power of the converters", converter_figure(series)),
        (f"Active and reactive power of the named units (buses "
         f"{', '.join(map(str, units))})", units_figure(series, units)),
    ]
    return render("study", css=CSS, s=summary, words=summary["words"],
                  mu_names=MU_NAMES, mu_labels=MU_LABELS,
                  figures=[(cap, png) for cap, png in figures if png is not None])
