"""The HTML report of a tuning (campaigns.tune): the scenario, the history of the best stable
``mu_ts`` per generation, the best configurations and the trajectories of the best ones
(re-simulated from their generation's campaign)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from campaigns import report as report_mod
from campaigns import report_sections as sections
from campaigns.orchestrate import store_resolver
from campaigns.resimulate import resimulate
from campaigns.spec import CampaignSpec
from campaigns.stored import campaign_spec
from storage import Store

__all__ = ["history_figure", "render_tuning"]

TRAJECTORIES = 3  # best configurations re-simulated


def history_figure(tuning: Mapping[str, Any]) -> Figure:
    """Best stable ``mu_ts`` so far against the realisations spent (log y)."""
    fig = Figure(figsize=(6.5, 3.2))
    ax = fig.add_subplot()
    spent = np.cumsum([g["n"] for g in tuning["generations"]])
    best = np.array([np.nan if g["best_so_far"] is None else g["best_so_far"]
                     for g in tuning["generations"]], dtype=float)
    gen = np.array([np.nan if g["best_mu_ts"] is None else g["best_mu_ts"]
                    for g in tuning["generations"]], dtype=float)
    ax.step(spent, best, where="post", color="#1f77b4", label="best so far")
    ax.plot(spent, gen, "o", ms=3, color="#ff7f0e", label="best of the generation")
    if np.isfinite(best).any():
        ax.set_yscale("log")
    ax.set_xlabel("realisations spent (–)")
    ax.set_ylabel("best stable mu_ts (–)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, frameon=False)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.15, top=0.95)
    return fig


def render_tuning(store: Store, spec: CampaignSpec, tuning: Mapping[str, Any]) -> str:
    """The tuning report as one HTML page (Jinja2 template ``tuning.html.j2``)."""
    cols = [c for p in spec.parameters if p.continuous for c in p.columns]
    keys = ["rank", "index", *cols, "sign", "mu_ts"]
    columns = [report_mod._with_unit(k) for k in keys]
    f_hz, events = report_mod._trajectory_context(spec)
    figures = []
    for b in tuning["best"][:TRAJECTORIES]:
        rec = store.get_campaign(b["campaign"])
        gen_spec = campaign_spec(store, rec)
        row = store.read_results(rec.id)
        row = row[row["index"] == b["index"]]
        traj = resimulate(gen_spec, row, store_resolver(store))
        fig = report_mod.trajectory_figure(traj, f_hz=f_hz, events=events)
        fig.axes[0].set_title(f"Rank {b['rank']}: re-simulation (mu_ts {b['mu_ts']:.3g})")
        figures.append(report_mod._img(fig, f"trajectories of rank {b['rank']}",
                                       "Frequency (top, pu and Hz) and voltage (bottom, pu); "
                                       "dashed red lines: the events."))
    history = report_mod._img(history_figure(tuning), "tuning history",
                              "Best stable mu_ts found against the realisations spent.")
    scenario = sections.render("scenario", s=sections.scenario_words(spec),
                               glossary=sections.GLOSSARY)
    return sections.render("tuning", t=tuning, css=report_mod.CSS, scenario=scenario,
                           history=history, keys=keys, columns=columns,
                           trajectories=figures)
