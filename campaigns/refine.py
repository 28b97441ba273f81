"""Refinement: a linked campaign whose realisations concentrate where the first campaign is
stable or undecided, with importance weights that keep the rates of the original distribution
unbiased.

The new campaign is the original spec with ``sampling.focus`` (campaigns.sampling): each
realisation is drawn, with probability ``share`` (default 1/2), inside a focus box, else from
the parameters' own ranges: a *defensive mixture* (Hesterberg 1995), whose weights
``p / q = 1 / ((1 - s) + s 1[x in box] / vol)`` are bounded by ``1 / (1 - s)``, so no
realisation can dominate the weighted rates. The focus box is the recommended region's
candidate box (campaigns.region) when there is one, else the bounding box (log10 for log-scale
parameters) of the stable realisations padded by one bin of the original ranges
(``PAD_BINS / 20`` of each range), else, with no stable realisation, the campaign cannot be
refined. Deterministic per ``(seed, i)`` like every campaign (a fresh seed derived from the
original campaign id), stored, resumable and reported like any other, linked by
``origin: {campaign, kind: "refine"}``.

Weighted rates (:func:`weighted_rates`): ``mean(w * unstable)`` (unbiased) with a Wilson
interval on Kish's effective sample size, next to the plain (unweighted) share.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pandas as pd

from campaigns import analysis
from campaigns.region import find_region
from campaigns.sampling import focus_weights
from campaigns.spec import CampaignSpec

__all__ = ["focus_bounds", "refine_seed", "refine_spec", "weighted_rates"]

SHARE = 0.5
PAD = 0.05  # of each (log) range, added on both sides of the stable bounding box


def focus_bounds(spec: CampaignSpec, df: pd.DataFrame) -> tuple[dict[str, list[float]], str]:
    """``(bounds, why)``: the focus box of a refinement of ``spec``'s results ``df`` (module
    docstring) and which rule gave it (``"region"`` or ``"stable"``). :class:`ValueError`
    without a stable realisation."""
    cont = {c: p for p in spec.parameters if p.continuous for c in p.columns}
    ranges = {c: (p.low, p.high, "log" if p.distribution == "log_uniform" else "linear")
              for c, p in cont.items()}
    region = find_region(df, ranges)
    if region["found"]:
        return {c: list(b) for c, b in region["boxes"][0]["bounds"].items() if c in cont}, \
            "region"
    stable = df.loc[~analysis.unstable_mask(df)]
    if not len(stable):
        raise ValueError("campaign: no stable realisation to refine around (nothing to focus "
                         "on); run more realisations first")
    out = {}
    for c, (lo, hi, scale) in ranges.items():
        v = stable[c].to_numpy(dtype=float)
        if scale == "log":
            pad = PAD * (np.log10(hi) - np.log10(lo))
            a = max(np.log10(lo), np.log10(v.min()) - pad)
            b = min(np.log10(hi), np.log10(v.max()) + pad)
            out[c] = [max(lo, float(10**a)), min(hi, float(10**b))]
        else:
            pad = PAD * (hi - lo)
            out[c] = [max(lo, float(v.min() - pad)), min(hi, float(v.max() + pad))]
    return out, "stable"


def refine_seed(campaign_id: str, seed: int, k: int = 0) -> int:
    """The seed of the ``k``-th refinement of campaign ``campaign_id`` (reproducible)."""
    digest = hashlib.sha256(f"refine:{campaign_id}:{seed}:{k}".encode()).digest()
    return int.from_bytes(digest[:4], "big")


def refine_spec(spec: CampaignSpec, campaign_id: str, df: pd.DataFrame, n: int, *,
                share: float = SHARE, k: int = 0) -> CampaignSpec:
    """The spec of refinement ``k`` of campaign ``campaign_id`` (its ``spec`` and results
    ``df``): ``n`` realisations, ``sampling.focus`` on :func:`focus_bounds`, a fresh seed."""
    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    if spec.sampling.method != "random" or spec.sampling.focus is not None:
        raise ValueError(f"campaign: only a plain random campaign can be refined (sampling "
                         f"{spec.sampling.method!r}{' with focus' if spec.sampling.focus else ''})")
    bounds, _ = focus_bounds(spec, df)
    data = spec.model_dump(mode="json")
    data.update({"name": f"{spec.name} refine {k + 1}", "n_realisations": n,
                 "seed": refine_seed(campaign_id, spec.seed, k),
                 "chunk_size": min(spec.chunk_size, n),
                 "sampling": {"method": "random", "focus": {"bounds": bounds, "share": share}},
                 "origin": {"campaign": campaign_id, "kind": "refine", "round": k}})
    return CampaignSpec.model_validate(data)


def weighted_rates(spec: CampaignSpec, df: pd.DataFrame, *, confidence: float = 0.95,
                   verdict: str = "stable") -> dict[str, Any]:
    """Rates for the parameters' own distribution from a focused campaign: ``{"n", "n_eff",
    "unstable_rate", "ci_low", "ci_high", "failed_numeric_rate", "unweighted_unstable_rate",
    "focus": {bounds, share}}`` (``unstable`` includes numerical failures)."""
    w = focus_weights(spec, df)
    unstable = analysis.unstable_mask(df, verdict).astype(float)
    failed = analysis._false(df, "sim_ok").astype(float)
    n = len(df)
    rate = float(np.mean(w * unstable)) if n else None
    n_eff = float(w.sum() ** 2 / (w**2).sum()) if n else 0.0
    lo, hi = analysis.wilson_interval((rate or 0.0) * n_eff, n_eff, confidence)
    focus = spec.sampling.focus
    return analysis.jsonable({
        "n": n, "n_eff": n_eff, "unstable_rate": rate, "ci_low": float(lo), "ci_high": float(hi),
        "failed_numeric_rate": float(np.mean(w * failed)) if n else None,
        "unweighted_unstable_rate": float(unstable.mean()) if n else None,
        "focus": None if focus is None else focus.model_dump(mode="json"),
    })
