"""What a stored campaign produces for people: the summary (JSON) and the HTML report.

Shared by ``gsc campaign report`` and the REST service. Tied followers repeat their leader's
value, so they are analysed once, under the leader's name.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from campaigns.analysis import summarise
from campaigns.orchestrate import store_resolver
from campaigns.report import render_report
from campaigns.resimulate import resimulate_best
from campaigns.spec import CampaignSpec, load_spec
from storage import Store
from storage.repository import CampaignRecord


def spec_ranges(spec: CampaignSpec) -> dict[str, tuple[float, float, str]]:
    """``{column: (low, high, scale)}`` of every continuously sampled column (per-device ones
    included); ``scale`` is ``"log"`` or ``"linear"``."""
    out = {}
    for prm in spec.parameters:
        if prm.distribution in ("log_uniform", "uniform"):
            scale = "log" if prm.distribution == "log_uniform" else "linear"
            for col in prm.columns:
                out[col] = (prm.low, prm.high, scale)
    return out


def analysis_table(store: Store, rec: CampaignRecord) -> tuple[CampaignSpec, pd.DataFrame]:
    """The spec and the results of the done chunks, tied followers dropped."""
    spec = load_spec(rec.spec_json)
    df = store.read_results(rec.id).drop(columns=list(spec.follower_columns), errors="ignore")
    return spec, df


def campaign_summary(store: Store, rec: CampaignRecord, **options: Any) -> dict[str, Any]:
    """:func:`campaigns.analysis.summarise` of the campaign's done chunks (``options`` passed
    on: ``bins``, ``top_n``, ``threshold``...) plus a ``campaign`` block (id, name, state, seed,
    code version)."""
    spec, df = analysis_table(store, rec)
    summary = summarise(df, ranges=spec_ranges(spec), **options)
    summary["campaign"] = {"id": rec.id, "name": rec.name, "state": rec.state,
                           "seed": spec.seed, "code_version": rec.code_version}
    return summary


def campaign_report(store: Store, rec: CampaignRecord, wall: float | None = None) -> str:
    """The self-contained HTML report of the campaign's done chunks (with the re-simulation of
    its best configuration); ``wall``: this run's wall time in s, shown when given."""
    spec, df = analysis_table(store, rec)
    provenance = {
        "campaign id": rec.id, "name": rec.name, "state": rec.state,
        "code version": rec.code_version, "seed": spec.seed,
        "created": str(rec.created_at), "finished": str(rec.finished_at),
        "realisations": f"{rec.done} / {rec.total}",
    }
    if wall:
        provenance["wall time (this run)"] = f"{wall:.1f} s"
    if rec.wall_s:
        provenance["realisations/s"] = f"{rec.done / rec.wall_s:.1f}"
    best = resimulate_best(spec, df, store_resolver(store))
    return render_report(df, rec.spec_json, provenance, ranges=spec_ranges(spec),
                         resimulation=best)
