"""The report's sections that explain a campaign: the scenario in words with the glossary of
criterion codes, the stability maps, the recommended region and the Sobol' indices.

Rendered from Jinja2 templates (``campaigns/templates/*.html.j2``, autoescaped: every piece of
user text is escaped); the figures are matplotlib (Agg) PNGs inlined as base64 by
:mod:`campaigns.report`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from jinja2 import Environment, FileSystemLoader, StrictUndefined, select_autoescape
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from campaigns.spec import BranchOutageSpec, CampaignSpec, DeviceTripSpec, grid_case
from simcore.gsc_presets import get_gsc_preset

__all__ = [
    "GLOSSARY",
    "environment",
    "maps_figure",
    "render",
    "scenario_words",
    "sensitivity_figure",
]

TEMPLATES = Path(__file__).resolve().parent / "templates"

#: Criterion code -> when a realisation fails it (the codes of ``summary["by_criterion"]``).
GLOSSARY = (
    ("eig_unstable", "small-signal unstable: an eigenvalue of the linearised system at the "
                     "operating point has a real part >= 0 (criterion 2)"),
    ("eig_fast", "a mode faster than T_min: -Re(lambda) >= 1/t_min or |Im(lambda)| >= "
                 "2 pi/t_min (criterion 3)"),
    ("cf_not_settled", "the internal complex frequency (rho, omega) has not settled within "
                       "eps_rho, eps_omega over the last window of the run (criterion 1)"),
    ("limits", "an operating limit is crossed: frequency band or bus voltage band "
               "(criterion 4)"),
    ("numeric", "numerical failure of the time-domain run (Newton divergence, voltage "
                "collapse, NaN, ...): counted as unstable"),
    ("invalid_parameters", "the draw cannot be simulated (M not positive semi-definite)"),
)


def _pct(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{100 * value:.1f} %"


def _fmt(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def environment(**options: Any) -> Environment:
    """A Jinja2 environment on ``campaigns/templates``, autoescaped (``*.j2``, ``*.html``), strict
    about undefined names; ``options`` passed on (e.g. ``finalize``)."""
    return Environment(loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(
        enabled_extensions=("j2", "html")), undefined=StrictUndefined, trim_blocks=True,
        lstrip_blocks=True, **options)


_ENV = environment()
_ENV.globals.update(pct=_pct, fmt=_fmt)


def render(name: str, **context: Any) -> str:
    """Template ``campaigns/templates/<name>.html.j2`` with ``context``."""
    return _ENV.get_template(f"{name}.html.j2").render(**context)


def scenario_words(spec: CampaignSpec) -> dict[str, Any]:
    """The scenario of ``spec`` in words: grid, converters, event, t_f, step, sampling."""
    case = grid_case(spec)
    buses = [g.bus for g in case.generators]
    base = spec.gsc.preset or ("the campaign " + spec.gsc.base_from.campaign
                               if spec.gsc.base_from else "explicit matrices")
    is_dual = spec.gsc.dual if spec.gsc.dual is not None else bool(
        spec.gsc.preset and np.any(get_gsc_preset(spec.gsc.preset).dual))
    dual = (f" (dual ordering: p drives the voltage row, with the sign "
            f"{int(spec.gsc.sign):+d} on p_o - p)") if is_dual else ""
    events = []
    for ev in spec.contingency:
        if isinstance(ev, BranchOutageSpec):
            br = case.branches[ev.branch]
            events.append(f"at t = {ev.time:g} s the branch {br.from_bus}-{br.to_bus} "
                          f"(position {ev.branch}) trips")
        elif isinstance(ev, DeviceTripSpec):
            events.append(f"at t = {ev.time:g} s the converter at bus {ev.device} trips")
        else:
            sign = ("with a sign drawn per realisation (+1 or -1, even odds)"
                    if ev.sign == "random" else f"with the fixed sign {ev.sign:+d}")
            events.append(f"at t = {ev.time:g} s a sustained load step of {ev.p:g} pu P and "
                          f"{ev.q:g} pu Q (system base, {case.base_mva:g} MVA) hits bus "
                          f"{ev.bus}, {sign}")
    sampled = ", ".join(
        f"{c} {p.distribution.replace('_', '-')} on [{p.low:g}, {p.high:g}]" if p.continuous
        else f"{c} from {p.values}" for p in spec.parameters for c in p.columns)
    return {
        "grid": f"Grid {case.name} ({len(case.buses)} buses, {len(case.branches)} branches)",
        "converters": f"every generator is a GSC grid-forming converter of the same rating, at "
                      f"buses {', '.join(map(str, buses))}, base matrices from {base}{dual}",
        "event": ("Event: " + "; ".join(events) + ".") if events else "No event.",
        "t_end": f"{spec.simulation.t_end:g}", "dt": f"{spec.simulation.dt:g}",
        "adaptive": spec.simulation.adaptive,
        "sampled": (f"{spec.n_realisations} realisations ({spec.sampling.method} sampling, "
                    f"seed {spec.seed}) of {sampled}") if sampled else "no sampled parameter",
        "f_hz": float(case.f_hz),
    }


def maps_figure(maps: Mapping[str, Any], region: Mapping[str, Any] | None = None) -> Figure:
    """The pairwise stability maps as a lower-triangular grid of panels (x: column
    parameter, y: row parameter); the region's first box (verified, else candidate) in red."""
    params = list(maps["parameters"])
    d = len(params)
    size = max(d - 1, 1)
    fig = Figure(figsize=(2.6 * size + 1.4, 2.4 * size + 0.8))
    pairs = {(p["x"], p["y"]): p for p in maps["pairs"]}
    pts = maps["stable_points"]
    box = None
    if region:
        if region.get("verified"):
            box = region["verified"]["bounds"]
        elif region.get("boxes"):
            box = region["boxes"][0]["bounds"]
    mesh = None
    for row in range(1, d):
        for col in range(row):
            ax = fig.add_subplot(size, size, (row - 1) * size + col + 1)
            x, y = params[col], params[row]
            pair = pairs.get((x, y))
            px, py = maps["parameters"][x], maps["parameters"][y]
            share = np.array([[np.nan if v is None else v for v in r] for r in pair["share"]])
            mesh = ax.pcolormesh(px["edges"], py["edges"], np.ma.masked_invalid(share),
                                 cmap="RdYlGn", vmin=0, vmax=1, shading="flat")
            ax.set_facecolor("#d9d9d9")
            ax.scatter(pts.get(x, []), pts.get(y, []), s=3, color="black", alpha=0.6,
                       linewidths=0, rasterized=True)
            if box and x in box and y in box:
                (x0, x1), (y0, y1) = box[x], box[y]
                ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.4,
                                       edgecolor="#c00000"))
            if px["scale"] == "log":
                ax.set_xscale("log")
            if py["scale"] == "log":
                ax.set_yscale("log")
            ax.set_xlim(px["low"], px["high"])
            ax.set_ylim(py["low"], py["high"])
            ax.tick_params(labelsize=7)
            if row == d - 1:
                ax.set_xlabel(f"{x} (pu)", fontsize=8)
            if col == 0:
                ax.set_ylabel(f"{y} (pu)", fontsize=8)
    if mesh is not None:
        cax = fig.add_axes([0.92, 0.15, 0.015, 0.7])
        cb = fig.colorbar(mesh, cax=cax)
        cb.set_label("stable share (–)", fontsize=8)
        cb.ax.tick_params(labelsize=7)
    fig.subplots_adjust(left=0.09, right=0.89, bottom=0.08, top=0.97, wspace=0.35, hspace=0.35)
    return fig


def sensitivity_figure(sens: Mapping[str, Any]) -> Figure:
    """First-order and total Sobol' indices per parameter with their intervals, one panel
    per output."""
    outs = list(sens["outputs"].items())
    params = sens["parameters"]
    fig = Figure(figsize=(4.2 * len(outs) + 0.6, 3.2))
    x = np.arange(len(params))
    for k, (name, out) in enumerate(outs, start=1):
        ax = fig.add_subplot(1, len(outs), k)
        for shift, kind, colour in ((-0.18, "first", "#1f77b4"), (0.18, "total", "#ff7f0e")):
            val = np.array([out["indices"][p][kind] for p in params], dtype=float)
            ci = np.array([out["indices"][p][f"{kind}_ci"] for p in params], dtype=float)
            err = np.clip(np.vstack([val - ci[:, 0], ci[:, 1] - val]), 0, None)
            ax.bar(x + shift, val, width=0.34, color=colour, label=kind, yerr=err,
                   capsize=2.5, error_kw={"lw": 0.8})
        ax.set_xticks(x, params, fontsize=8)
        ax.axhline(0, color="black", lw=0.6)
        ax.set_ylabel("Sobol' index (–)", fontsize=8)
        ax.set_title("verdict (stable = 1)" if name == "stable" else "log10(mu_ts)",
                     fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12, top=0.9, wspace=0.3)
    return fig
