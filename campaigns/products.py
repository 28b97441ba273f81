"""What a stored campaign produces for people: the summary (JSON) and the HTML report.

Shared by ``gsc campaign report`` and the REST service. Tied followers repeat their leader's
value, so they are analysed once, under the leader's name.

Besides :func:`campaigns.analysis.summarise`, the summary carries ``maps``
(:mod:`campaigns.maps`), ``recommended_region`` (:mod:`campaigns.region`, with the per-parameter
ranges conditioned on it and the checks of it stored as linked campaigns) and ``sensitivity``
(:mod:`campaigns.sensitivity`, for ``sampling: saltelli`` campaigns); a refinement
(``sampling.focus``) adds ``weighted``, its rates for the original distribution
(:func:`campaigns.refine.weighted_rates`).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pandas as pd

from campaigns import region as region_mod
from campaigns.analysis import jsonable, summarise
from campaigns.maps import stability_maps
from campaigns.orchestrate import store_resolver
from campaigns.refine import weighted_rates
from campaigns.report import render_report
from campaigns.resimulate import resimulate_best
from campaigns.sensitivity import sobol
from campaigns.spec import CampaignSpec, resolve_base
from campaigns.stored import campaign_spec
from storage import Store
from storage.repository import CampaignRecord

#: How many campaigns are searched for the checks of a region.
MAX_LINKED = 1000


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
    spec = campaign_spec(store, rec)
    df = store.read_results(rec.id).drop(columns=list(spec.follower_columns), errors="ignore")
    return spec, df


def campaign_summary(store: Store, rec: CampaignRecord, **options: Any) -> dict[str, Any]:
    """:func:`campaigns.analysis.summarise` of the campaign's done chunks (``options`` passed
    on: ``bins``, ``top_n``, ``threshold``...) plus a ``campaign`` block (id, name, state, seed,
    code version)."""
    spec, df = analysis_table(store, rec)
    return _campaign_summary(store, rec, spec, df, **options)


def _campaign_summary(store: Store, rec: CampaignRecord, spec: CampaignSpec, df: pd.DataFrame,
                      **options: Any) -> dict[str, Any]:
    summary = summarise(df, ranges=spec_ranges(spec), **options)
    summary.update(insight(store, rec, spec, df, confidence=options.get("confidence", 0.95)))
    summary["campaign"] = {"id": rec.id, "name": rec.name, "state": rec.state,
                           "seed": spec.seed, "code_version": rec.code_version,
                           "origin": spec.origin.model_dump() if spec.origin else None}
    return summary


def linked_campaigns(store: Store, campaign_id: str, kind: str) -> list[tuple[CampaignRecord,
                                                                              CampaignSpec]]:
    """The campaigns made from ``campaign_id`` (``origin.campaign``) of ``kind``, oldest
    first."""
    rows, _ = store.list_campaigns(limit=MAX_LINKED)
    out = []
    for r in reversed(rows):
        origin = json.loads(r.spec_json).get("origin") or {}
        if origin.get("campaign") == campaign_id and origin.get("kind") == kind:
            out.append((r, campaign_spec(store, r)))
    return out


def region_data(store: Store, rec: CampaignRecord) -> tuple[pd.DataFrame, np.ndarray | None]:
    """The results the region is found from: the campaign's done chunks and those of its
    region checks (realisations drawn inside earlier boxes), one table, with the importance
    weights (:func:`campaigns.region.mixture_weights`) that make the pooled rows a sample of
    the campaign's distribution (``None`` without checks)."""
    spec, df = analysis_table(store, rec)
    parts, draws = [df], [(len(df), {})]
    for r, check in linked_campaigns(store, rec.id, "region"):
        if r.done:
            rows = store.read_results(r.id).drop(columns=list(check.follower_columns),
                                                  errors="ignore")
            parts.append(rows)
            draws.append((len(rows), region_mod.box_of(check)))
    if len(parts) == 1:
        return df, None
    pooled = pd.concat(parts, ignore_index=True)
    return pooled, region_mod.mixture_weights(pooled, draws, spec_ranges(spec))


def region_checks(store: Store, rec: CampaignRecord, *, alpha: float,
                  confidence: float) -> list[dict[str, Any]]:
    """Every check of the campaign's region, oldest first: its round, box, campaign id, state,
    the bounds it drew in and :func:`campaigns.region.verification` of its done chunks."""
    out = []
    for r, spec in linked_campaigns(store, rec.id, "region"):
        df = store.read_results(r.id) if r.done else pd.DataFrame()
        stats = region_mod.verification(df, alpha=alpha, confidence=confidence) if len(df) \
            else {"n": 0}
        out.append({"round": spec.origin.round, "box": spec.origin.box, "campaign": r.id,
                    "state": r.state, "bounds": region_mod.box_of(spec), **stats})
    return out


def dual_sign_rows(store: Store, rec: CampaignRecord, spec: CampaignSpec) -> list[dict]:
    """The campaigns of the same study (same name, same parameters) by ``gsc.dual_sign``,
    for a campaign with dual converters: ``[{"sign", "campaign", "done", "stable",
    "unstable" (numerical failures included), "failed", "rate", "this"}]``; ``[]`` without a
    dual converter."""
    dual = np.asarray(resolve_base(spec, store_resolver(store))[3])
    if not dual.any():
        return []
    rows, _ = store.list_campaigns(name=spec.name, limit=MAX_LINKED)
    out = []
    for r in rows:
        other = campaign_spec(store, r)
        if other.name != spec.name or other.parameters != spec.parameters or other.origin \
                or not r.done:
            continue
        unstable = r.unstable + r.failed
        out.append({"sign": int(other.gsc.sign), "campaign": r.id, "done": r.done,
                    "stable": r.stable, "unstable": unstable, "failed": r.failed,
                    "rate": unstable / r.done, "this": r.id == rec.id})
    return sorted(out, key=lambda x: (-x["sign"], not x["this"]))


def _verified(checks: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The region the latest round checked (box 0): its bounds and verified statistics."""
    last = [c for c in checks if c["box"] == 0 and c.get("n")]
    return last[-1] if last else None


def insight(store: Store, rec: CampaignRecord, spec: CampaignSpec, df: pd.DataFrame, *,
            alpha: float = region_mod.ALPHA, confidence: float = 0.95) -> dict[str, Any]:
    """The ``maps``, ``recommended_region`` and ``sensitivity`` blocks of a campaign."""
    ranges = spec_ranges(spec)
    checks = region_checks(store, rec, alpha=alpha, confidence=confidence)
    data, weights = region_data(store, rec) if checks else (df, None)
    region = region_mod.find_region(data, ranges, alpha=alpha, confidence=confidence,
                                    weights=weights)
    region["from_realisations"] = len(data)
    region["conditioned"] = region_mod.conditioned_ranges(data, region, ranges,
                                                          threshold=alpha, confidence=confidence)
    region["verification"] = checks
    region["verified"] = _verified(checks)
    if spec.sampling.method == "saltelli":
        sensitivity = sobol(df, spec, confidence=confidence)
    else:
        sensitivity = {"method": None, "available": False,
                       "reason": f"sampling.method is {spec.sampling.method!r}; Sobol' indices "
                                 "need a campaign run with sampling: saltelli"}
    out = {"maps": stability_maps(df, ranges), "recommended_region": region,
           "sensitivity": sensitivity}
    if spec.sampling.focus is not None:  # a refinement: rates back on the original ranges
        out["weighted"] = weighted_rates(spec, df, confidence=confidence)
    return jsonable(out)


#: The summary's blocks that add sections to the report (:func:`insight`).
INSIGHT_KEYS = ("maps", "recommended_region", "sensitivity", "weighted")


def campaign_report(store: Store, rec: CampaignRecord, wall: float | None = None,
                    summary: dict[str, Any] | None = None) -> str:
    """The self-contained HTML report of the campaign's done chunks (with the re-simulation of
    its best configuration); ``wall``: this run's wall time in s, shown when given;
    ``summary``: :func:`campaign_summary` of this campaign when the caller has it (the report
    then shows it as it is), else computed here."""
    spec, df = analysis_table(store, rec)
    if summary is None:
        summary = _campaign_summary(store, rec, spec, df)
    elif (summary.get("campaign") or {}).get("id") != rec.id:
        raise ValueError(f"summary: not the summary of campaign {rec.id} (its campaign.id is "
                         f"{(summary.get('campaign') or {}).get('id')!r})")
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
    extra = {key: summary[key] for key in INSIGHT_KEYS if key in summary}
    extra["dual_sign"] = dual_sign_rows(store, rec, spec)
    return render_report(df, rec.spec_json, provenance, summary=summary, resimulation=best,
                         campaign_spec=spec, insight=extra)
