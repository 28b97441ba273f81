"""A campaign's self-contained HTML report: provenance, counts, the paper's figure types and the
tables, in one file with no external asset (figures are base64 PNG, the CSS is inline).

Figures (matplotlib, Agg canvas, no pyplot state):

- per parameter, the *unstable simulation rate* against the parameter in the campaign's bins
  (log-spaced on a log axis for a log-scale parameter): bars stacked by primary failure reason
  (exclusive groups, so they add up to the rate) and black markers at the rate with its Wilson
  confidence interval as error bars;
- per parameter, ``mu_ts`` of the stable realisations against the parameter with the top-N
  configurations highlighted and numbered by rank;
- with ``resimulation``, the best configuration's frequency and voltage trajectories.

The page is Jinja2 templates (``campaigns/templates/page.html.j2`` including one template per
section), rendered from :func:`campaigns.analysis.summarise`'s summary, autoescaped: every piece
of user text (spec, provenance, parameter names) is escaped as ``html.escape`` does.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from markupsafe import Markup
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from campaigns import analysis
from campaigns import report_sections as sections
from campaigns.spec import CampaignSpec, grid_case

REASON_COLOURS = {
    "eig_unstable": "#d62728",
    "eig_fast": "#ff7f0e",
    "cf_not_settled": "#1f77b4",
    "limits": "#9467bd",
    "numeric": "#7f7f7f",
    "invalid_parameters": "#8c564b",
    "other": "#bcbd22",
}

TOP_COLUMNS = (
    "rank",
    "index",
    "sign",
    "mu_ts",
    "mu_t_rho",
    "mu_t_omega",
    "mu_s_omega",
    "mu_s_v",
    "final_frequency",
    "frequency_nadir",
    "max_rocof_hz_s",
    "min_voltage",
    "max_voltage",
)

CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.6em; border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #bbb; }
h3 { font-size: 1.05em; }
table { border-collapse: collapse; margin: .5em 0 1em; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f0f0f0; }
td.k, th.k { text-align: left; }
pre { background: #f7f7f7; border: 1px solid #ddd; padding: .8em; overflow-x: auto;
      font-size: .85em; }
figure { margin: 1em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .85em; color: #555; }
.note { font-size: .85em; color: #555; }
details summary { cursor: pointer; color: #335; }
.mono, code { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: .9em; }
p.scenario { background: #f4f7fb; border-left: 4px solid #4a78b0; padding: .6em .9em; }
table.glossary td { text-align: left; }
table { max-width: 100%; display: block; overflow-x: auto; }
"""


# ----------------------------------------------------------------------------- formatting


def _esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _fmt(value: Any) -> str:
    """A cell's text: 4 significant digits for floats, '—' for missing values."""
    if value is None or value is pd.NA:
        return "—"
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        if not math.isfinite(value):
            return "—"
        return f"{value:.4g}"
    if isinstance(value, Mapping | list | tuple):
        return json.dumps(analysis.jsonable(value))
    try:
        if pd.isna(value):
            return "—"
    except (TypeError, ValueError):
        pass
    return str(value)


def _png(fig: Figure) -> str:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(fig: Figure, alt: str, caption: str) -> str:
    return (
        f'<figure><img alt="{_esc(alt)}" src="data:image/png;base64,{_png(fig)}">'
        f"<figcaption>{_esc(caption)}</figcaption></figure>"
    )


def _escaped(value: Any) -> Markup:
    """Jinja2 ``finalize``: every printed value escaped as :func:`html.escape` does (markup
    made by the templates themselves passes as it is)."""
    return value if isinstance(value, Markup) else Markup(_esc(value))


#: The page's templates: autoescaped; ``cell`` formats a table cell, ``with_unit`` a column head.
_PAGE = sections.environment(finalize=_escaped)
_PAGE.globals.update(cell=_fmt, with_unit=lambda column: _with_unit(column))


# ----------------------------------------------------------------------------- figures


def _centres(low: np.ndarray, high: np.ndarray, scale: str) -> np.ndarray:
    return np.sqrt(low * high) if scale == "log" else (low + high) / 2


def unstable_rate_figure(
    df: pd.DataFrame,
    param: str,
    low: float,
    high: float,
    scale: str,
    bins: int = 20,
    confidence: float = 0.95,
) -> Figure:
    """Unstable rate (%) of ``param`` per bin: bars stacked by primary failure reason, markers
    at the rate with its Wilson interval."""
    fig = Figure(figsize=(7.0, 3.6))
    ax = fig.add_subplot()
    if not (np.isfinite(low) and np.isfinite(high)):
        ax.text(0.5, 0.5, "no finite values", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(_with_unit(param))
        return fig
    rate = analysis.unstable_rate_bins(df, param, bins, low, high, scale, confidence)
    parts = analysis.primary_reason_bins(df, param, bins, low, high, scale)
    lo, hi = rate["low"].to_numpy(), rate["high"].to_numpy()
    n = np.maximum(rate["n"].to_numpy(), 1)
    width = hi - lo
    if np.all(width == 0):  # a fixed value: one bar of visible width
        width = np.full_like(lo, max(abs(lo[0]) * 0.1, 1e-3))
        lo = lo - width / 2
    bottom = np.zeros(len(rate))
    for name in analysis.PRIMARY_REASONS:
        share = 100 * parts[name].to_numpy() / n
        if not share.any():
            continue
        ax.bar(
            lo,
            share,
            width=width,
            bottom=bottom,
            align="edge",
            color=REASON_COLOURS[name],
            alpha=0.75,
            edgecolor="white",
            linewidth=0.5,
            label=name,
        )
        bottom += share
    x = _centres(rate["low"].to_numpy(), rate["high"].to_numpy(), scale)
    r = 100 * rate["rate"].to_numpy()
    yerr = np.clip(
        np.vstack([r - 100 * rate["ci_low"].to_numpy(), 100 * rate["ci_high"].to_numpy() - r]),
        0,
        None,
    )
    ok = np.isfinite(r)
    ax.errorbar(
        x[ok],
        r[ok],
        yerr=yerr[:, ok],
        fmt="o-",
        color="black",
        ms=3.5,
        lw=1,
        capsize=2.5,
        label=f"unstable rate ({confidence:.0%} CI)",
    )
    if scale == "log" and low > 0 and high > low:
        ax.set_xscale("log")
    ax.set_ylim(0, 105)
    ax.set_xlabel(_with_unit(param))
    ax.set_ylabel("unstable simulations (%)")
    ax.set_title(f"Unstable simulation rate vs {param}")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    fig.subplots_adjust(left=0.09, right=0.74, bottom=0.14, top=0.9)
    return fig


def mu_ts_figure(
    df: pd.DataFrame, param: str, top: pd.DataFrame, scale: str, by: str = "mu_ts"
) -> Figure:
    """``by`` of the stable realisations against ``param``, the ``top`` rows highlighted."""
    fig = Figure(figsize=(7.0, 3.6))
    ax = fig.add_subplot()
    stable = ~analysis.unstable_mask(df)
    x = df[param].to_numpy(dtype=float)
    y = df[by].to_numpy(dtype=float) if by in df else np.full(len(df), np.nan)
    ok = stable & np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        ax.text(
            0.5,
            0.5,
            "no stable realisation with a finite " + by,
            ha="center",
            va="center",
            transform=ax.transAxes,
        )
    else:
        ax.scatter(
            x[ok],
            y[ok],
            s=6,
            color="#1f77b4",
            alpha=0.35,
            linewidths=0,
            label=f"stable ({int(ok.sum())})",
            rasterized=True,
        )
        if len(top):
            tx, ty = top[param].to_numpy(dtype=float), top[by].to_numpy(dtype=float)
            ax.scatter(
                tx,
                ty,
                s=70,
                marker="*",
                color="#d62728",
                edgecolors="black",
                linewidths=0.5,
                zorder=3,
                label=f"top {len(top)}",
            )
            for rank, xi, yi in zip(top["rank"], tx, ty, strict=True):
                ax.annotate(
                    str(rank),
                    (xi, yi),
                    textcoords="offset points",
                    xytext=(4, 4),
                    fontsize=7,
                    color="#d62728",
                )
        if scale == "log" and np.all(x[ok] > 0):
            ax.set_xscale("log")
        if np.all(y[ok] > 0) and y[ok].max() / y[ok].min() > 100:
            ax.set_yscale("log")
        ax.legend(fontsize=7, loc="best", markerscale=2)
    ax.set_xlabel(_with_unit(param))
    ax.set_ylabel(_with_unit(by))
    ax.set_title(f"{by} vs {param} (stable realisations)")
    ax.grid(True, which="major", alpha=0.3)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.14, top=0.9)
    return fig


def trajectory_figure(
    resimulation: Mapping[str, Any],
    *,
    f_hz: float | None = None,
    events: Sequence[tuple[float, str]] = (),
) -> Figure:
    """Frequency and voltage against time, one line per bus; with ``f_hz`` (the nominal
    frequency) a second frequency axis in Hz, and each ``(time s, label)`` of ``events`` marked
    by a dashed vertical line."""
    fig = Figure(figsize=(7.6 if f_hz else 7.0, 5.2))
    ax_w, ax_v = fig.subplots(2, 1, sharex=True)
    t = np.asarray(resimulation.get("t", []), dtype=float)
    for ax, key, label in ((ax_w, "omega", "frequency ω (pu)"), (ax_v, "v", "voltage v (pu)")):
        series = resimulation.get(key) or {}
        for bus, values in series.items():
            y = np.asarray([np.nan if v is None else v for v in values], dtype=float)
            m = min(len(t), len(y))
            ax.plot(t[:m], y[:m], lw=1, label=f"bus {bus}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        for time_s, text in events:
            ax.axvline(time_s, color="#c00000", lw=0.9, ls="--")
            if ax is ax_w:
                ax.annotate(text, (time_s, 1.0), xycoords=("data", "axes fraction"),
                            xytext=(3, -10), textcoords="offset points", fontsize=7,
                            color="#c00000")
        if series:
            ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.17 if f_hz else 1.01,
                                                                     0.5), frameon=False)
    if f_hz:
        hz = ax_w.secondary_yaxis("right", functions=(lambda w: w * f_hz, lambda f: f / f_hz))
        hz.set_ylabel("frequency (Hz)")
        hz.ticklabel_format(useOffset=False)
    ax_w.ticklabel_format(axis="y", useOffset=False)
    ax_w.set_title("Best configuration: re-simulation")
    ax_v.set_xlabel("time (s)")
    fig.subplots_adjust(left=0.14, right=0.72 if f_hz else 0.84, bottom=0.1, top=0.93,
                        hspace=0.12)
    return fig


# ----------------------------------------------------------------------------- page


def _provenance_rows(df: pd.DataFrame, provenance: Mapping[str, Any]) -> list[tuple[str, Any]]:
    rows = [(str(k), v) for k, v in provenance.items()]
    keys = {k for k, _ in rows}
    if not any("per_s" in k or "per_second" in k for k in keys):
        for k in ("wall_time_s", "wall_s", "wall_time"):
            wall = provenance.get(k)
            if isinstance(wall, int | float) and wall > 0 and len(df):
                rows.append(("realisations_per_s (derived)", len(df) / wall))
                break
    rows.append(("realisations in table", len(df)))
    return rows


def _settled(summary: Mapping[str, Any], **given: Any) -> dict[str, Any]:
    """The summary's settings, checked against the keyword arguments given with it."""
    if summary.get("schema") != 1:
        raise ValueError(f"summary: expected schema 1 (campaigns.analysis.summarise), got "
                         f"{summary.get('schema')!r}")
    settings = dict(summary["settings"])
    for key, value in given.items():
        if value is not None and value != settings.get(key):
            raise ValueError(f"{key}: {value!r} differs from the summary's {key} "
                             f"{settings.get(key)!r}; leave it out or summarise again")
    return settings


def _number(value: Any) -> float:
    """A summary bound (``None`` for a non-finite one) as a float."""
    return math.nan if value is None else float(value)


def render_report(
    df: pd.DataFrame,
    spec_json: str,
    provenance: Mapping[str, Any],
    *,
    summary: Mapping[str, Any] | None = None,
    ranges: Mapping[str, Sequence] | None = None,
    resimulation: Mapping[str, Any] | None = None,
    bins: int | None = None,
    top_n: int | None = None,
    threshold: float | None = None,
    confidence: float | None = None,
    title: str | None = None,
    campaign_spec: CampaignSpec | None = None,
    insight: Mapping[str, Any] | None = None,
) -> str:
    """The report as one HTML string, rendered from ``summary`` (templates
    ``campaigns/templates/page.html.j2`` and one per section; the figures are drawn from ``df``).

    ``summary``: :func:`campaigns.analysis.summarise` of ``df`` (its bins, counts, recommended
    ranges and top configurations are shown as they are); without it, the summary is computed
    here from ``ranges`` (``{param: (low, high[, scale])}``, default: the data's min/max, log when
    every value is > 0), ``bins`` (20), ``top_n`` (5), ``threshold`` (0.05) and ``confidence``
    (0.95); with it, those settings come from the summary and a different one given here is an
    error. ``resimulation``: ``{"t": [...], "omega": {bus: [...]}, "v": {bus: [...]}}``
    (optional ``"configuration"``: a dict shown as a table). Figures: two per parameter, plus
    one with ``resimulation``.

    ``campaign_spec``: the spec as an object, for the scenario in words at the top (and the
    event times and nominal frequency of the trajectory figure); ``insight``: the ``maps``,
    ``recommended_region`` and ``sensitivity`` blocks of the summary
    (:func:`campaigns.products.insight`), each adding its section (and a figure for the maps
    and the indices)."""
    if summary is None:
        resolved = analysis.resolve_ranges(df, ranges)
        summary = analysis.summarise(
            df,
            ranges={p: r for p, r in resolved.items() if np.isfinite(r[0]) and np.isfinite(r[1])},
            bins=20 if bins is None else bins,
            top_n=5 if top_n is None else top_n,
            threshold=0.05 if threshold is None else threshold,
            confidence=0.95 if confidence is None else confidence,
        )
    settings = _settled(summary, bins=bins, top_n=top_n, threshold=threshold,
                        confidence=confidence)
    missing = [p for p in summary["parameters"] if p not in df]
    if missing:
        raise ValueError(f"summary: parameters {missing} are not columns of the results table")
    top = pd.DataFrame.from_records(summary["top"])
    rate_figures, top_figures = {}, {}
    for p, pr in summary["parameters"].items():
        low, high = _number(pr["low"]), _number(pr["high"])
        rate_figures[p] = _png(unstable_rate_figure(df, p, low, high, pr["scale"],
                                                    settings["bins"], settings["confidence"]))
        top_figures[p] = _png(mu_ts_figure(df, p, top, pr["scale"], by=settings["by"]))
    name = (
        provenance.get("campaign_name")
        or provenance.get("name")
        or provenance.get("campaign_id")
        or provenance.get("campaign")
    )
    first = summary["top"][0] if summary["top"] else {}
    trajectories = None
    if resimulation is not None:
        conf = resimulation.get("configuration")
        f_hz, events = _trajectory_context(campaign_spec)
        trajectories = {
            "configuration": list(conf.items()) if isinstance(conf, Mapping) else None,
            "figure": _png(trajectory_figure(resimulation, f_hz=f_hz, events=events)),
        }
    scenario = (sections.render("scenario", s=sections.scenario_words(campaign_spec),
                                glossary=sections.GLOSSARY)
                if campaign_spec is not None else "")
    return _PAGE.get_template("page.html.j2").render(
        title=title or ("Campaign report" + (f": {name}" if name else "")),
        css=CSS,
        scenario=scenario,
        provenance=_provenance_rows(df, provenance),
        summary=summary,
        insight=_insight_sections(insight, settings["confidence"]) if insight else [],
        rate_figures=rate_figures,
        top_figures=top_figures,
        failure_names=analysis.FAILURE_NAMES,
        top_columns=[c for c in TOP_COLUMNS[:2] if c in first] + list(summary["parameters"])
        + [c for c in TOP_COLUMNS[2:] if c in first],
        trajectories=trajectories,
        spec_json=spec_json,
    )


#: Units of the result columns shown in tables (pu of the device base for the parameters).
UNITS = {
    "rank": "", "index": "", "sign": "±1", "mu_ts": "–", "mu_t_rho": "–", "mu_t_omega": "–",
    "mu_s_omega": "–", "mu_s_v": "–", "final_frequency": "pu", "frequency_nadir": "pu",
    "frequency_zenith": "pu", "max_rocof_hz_s": "Hz/s", "min_voltage": "pu",
    "max_voltage": "pu",
}


def _with_unit(column: str) -> str:
    unit = UNITS.get(column, "pu")  # the sampled parameters: pu, device base
    return f"{column} ({unit})" if unit else column


def _trajectory_context(spec: CampaignSpec | None) -> tuple[float | None, list]:
    if spec is None:
        return None, []
    events = []
    for ev in spec.contingency:
        label = {"load_step": "load step", "branch_outage": "branch outage",
                 "device_trip": "converter trip"}[ev.type]
        events.append((ev.time, f"{label}, t = {ev.time:g} s"))
    return grid_case(spec).f_hz, events


def _insight_sections(insight: Mapping[str, Any], confidence: float) -> list[str]:
    out = []
    maps, region = insight.get("maps"), insight.get("recommended_region")
    if insight.get("dual_sign"):
        this = next((r for r in insight["dual_sign"] if r["this"]), insight["dual_sign"][0])
        out.append(sections.render("dual_sign", rows=insight["dual_sign"], sign=this["sign"]))
    if region is not None:
        out.append(sections.render("region", r=region))
    if maps and maps.get("pairs"):
        fig = _img(sections.maps_figure(maps, region), "stability maps",
                   "Stable share per cell (colour), stable realisations (dots), "
                   "recommended region (red).")
        out.append(sections.render("maps", m=maps, figure=fig))
    sens = insight.get("sensitivity")
    if sens is not None:
        fig = (_img(sections.sensitivity_figure(sens), "Sobol indices",
                    "First-order and total Sobol' indices with their intervals.")
               if sens.get("available") else "")
        out.append(sections.render("sensitivity", s=sens, figure=fig, confidence=confidence))
    return out


def write_report(path: str | os.PathLike, html_text: str) -> Path:
    """Write ``html_text`` to ``path`` (UTF-8) through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(html_text)
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; a report is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
