"""The recommended region: a joint box (or a small union of boxes) of parameter space whose stable
share is at least ``1 - alpha``, found from a campaign's results and checked on fresh draws.

Finding it (:func:`find_region`) is PRIM, the patient rule induction method (Friedman and
Fisher 1999, "bump hunting"; the usual tool of scenario discovery): in the unit cube of the
parameters (``log10`` for log-scale parameters), start from the whole sampled box and peel,
again and again, the ``peel`` share of the remaining realisations off the one face (a low or a
high bound of one parameter) whose removal leaves the highest stable share; stop when fewer than
``min_n`` realisations are left. Of the boxes on that trajectory, the region is the one with the
most stable realisations among those whose stable share is *confidently* at least
``1 - alpha`` (the lower end of its Wilson interval at ``confidence``); when no box is (too few
realisations: all 73 of a box must be stable for a 95 % lower bound of 0.95), the one with the
most stable realisations among those whose share is at least ``1 - alpha``, pasted (each face
moved back out, one step at a time, while the share stays above the target). ``criterion``
says which rule chose it (``"ci_low"`` or ``"share"``): region checks add realisations inside
the box, so later rounds reach the confident rule.
A union: with ``max_boxes > 1`` the realisations of a box are removed and the search is repeated
on the rest (covering). Each box carries its Wilson interval at ``confidence`` and its best
(lowest) ``mu_ts`` among its stable realisations.

Checking it: :func:`region_specs` gives one campaign spec per box, the original spec with every
continuous parameter drawn inside the box (same distribution) and a fresh seed, linked to the
original campaign by ``origin: {campaign, kind: "region", box}``; :func:`verification` turns the
results of such a campaign into the verified stable share (Wilson interval) and best ``mu_ts``.

Per-parameter ranges conditioned on the region (:func:`conditioned_ranges`): the recommended
ranges of one parameter computed from the realisations whose *other* parameters lie in the box.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from campaigns import analysis
from campaigns.spec import CampaignSpec

__all__ = [
    "conditioned_ranges",
    "find_region",
    "inside",
    "mixture_weights",
    "region_seed",
    "region_specs",
    "verification",
]

ALPHA = 0.05  # default: a region's stable share must be >= 1 - ALPHA
PEEL = 0.05  # share of the box's realisations peeled off per step
MIN_N = 20  # PRIM stops below this many realisations in the box
MAX_BOXES = 1


def _unit(values: np.ndarray, low: float, high: float, scale: str) -> np.ndarray:
    """Values mapped to [0, 1] over ``[low, high]`` (log10 for ``scale="log"``)."""
    if scale == "log":
        values, low, high = np.log10(values), np.log10(low), np.log10(high)
    span = high - low
    return (values - low) / span if span > 0 else np.zeros_like(values)


def _from_unit(u: float, low: float, high: float, scale: str) -> float:
    if scale == "log":
        return float(10 ** (np.log10(low) + u * (np.log10(high) - np.log10(low))))
    return float(low + u * (high - low))


def inside(df: pd.DataFrame, bounds: Mapping[str, Sequence[float]],
           skip: str | None = None) -> np.ndarray:
    """Rows of ``df`` inside the box ``{param: (low, high)}`` (closed), ``skip`` left free."""
    keep = np.ones(len(df), dtype=bool)
    for p, (lo, hi) in bounds.items():
        if p == skip:
            continue
        v = df[p].to_numpy(dtype=float)
        keep &= (v >= lo) & (v <= hi)
    return keep


class _Stats:
    """Weighted counts of the realisations in a box: ``n`` (raw), ``share`` (the weighted
    stable share), ``n_eff`` (Kish's effective sample size, ``n`` without weights)."""

    __slots__ = ("n", "n_eff", "share")

    def __init__(self, y: np.ndarray, w: np.ndarray, m: np.ndarray):
        self.n = int(m.sum())
        wm = w[m]
        total = wm.sum()
        self.share = float((wm * y[m]).sum() / total) if self.n else 0.0
        self.n_eff = float(total**2 / (wm**2).sum()) if self.n else 0.0

    def ci_low(self, confidence: float) -> float:
        return float(analysis.wilson_interval(self.share * self.n_eff, self.n_eff,
                                              confidence)[0])


def _in_box(box: np.ndarray, X: np.ndarray) -> np.ndarray:
    lo, hi = box[:, 0], box[:, 1]
    return np.all((lo <= X) & (hi >= X), axis=1)


def _peel(X: np.ndarray, y: np.ndarray, w: np.ndarray, peel: float,
          min_n: int) -> list[np.ndarray]:
    """The PRIM peeling trajectory: boxes ``(d, 2)`` in the unit cube, widest first."""
    d = X.shape[1]
    box = np.column_stack([np.zeros(d), np.ones(d)])
    boxes = [box.copy()]
    m = np.ones(len(X), dtype=bool)
    while m.sum() >= min_n:
        best = None
        for j in range(d):
            xj = X[m, j]
            uniq = np.unique(xj)
            if uniq.size < 2:
                continue
            lo_q, hi_q = np.quantile(xj, peel), np.quantile(xj, 1 - peel)
            # tied values (a Saltelli design repeats coordinates): peel the extreme value
            lo_q = lo_q if lo_q > uniq[0] else uniq[1]
            hi_q = hi_q if hi_q < uniq[-1] else uniq[-2]
            for side, q in ((0, lo_q), (1, hi_q)):
                keep = (X[:, j] >= q) if side == 0 else (X[:, j] <= q)
                keep &= m
                n = keep.sum()
                if n == m.sum() or n < min_n:  # peels nothing, or too much
                    continue
                share = (w[keep] * y[keep]).sum() / w[keep].sum()
                if best is None or share > best[0] or (share == best[0] and n > best[1]):
                    best = (share, n, j, side, q, keep)
        if best is None:
            break
        _, _, j, side, q, keep = best
        box[j, side] = q
        m = keep
        boxes.append(box.copy())
    return boxes


def _paste(X: np.ndarray, y: np.ndarray, w: np.ndarray, box: np.ndarray, target: float,
           step: float) -> np.ndarray:
    """Move faces back out by ``step`` (unit cube) while the share stays >= ``target``."""
    box = box.copy()
    improved = True
    while improved:
        improved = False
        m0 = _in_box(box, X)
        k0 = (w[m0] * y[m0]).sum()
        best = None
        for j in range(box.shape[0]):
            for side, sgn in ((0, -1), (1, 1)):
                trial = box.copy()
                trial[j, side] = np.clip(trial[j, side] + sgn * step, 0.0, 1.0)
                if trial[j, side] == box[j, side]:
                    continue
                m = _in_box(trial, X)
                k = (w[m] * y[m]).sum()
                if m.sum() > m0.sum() and _Stats(y, w, m).share >= target and (
                        best is None or k > best[0]):
                    best = (k, trial)
        if best is not None and best[0] > k0:
            box, improved = best[1], True
    return box


def find_region(
    df: pd.DataFrame,
    ranges: Mapping[str, Sequence] | None = None,
    *,
    alpha: float = ALPHA,
    confidence: float = 0.95,
    peel: float = PEEL,
    min_n: int = MIN_N,
    max_boxes: int = MAX_BOXES,
    verdict: str = "stable",
    by: str = "mu_ts",
    weights: np.ndarray | None = None,
) -> dict[str, Any]:
    """The recommended region of ``df`` (schema of ``summary["recommended_region"]`` without
    its ``verification`` and ``conditioned`` blocks)::

        {"alpha": float, "target": 1 - alpha, "confidence": float, "method": "prim",
         "parameters": [NAME, ...], "found": bool,
         "boxes": [{"bounds": {NAME: [low, high]}, "n": int, "stable": int,
                    "share": float, "ci_low": float, "ci_high": float, "n_eff": float,
                    "meets_target": bool,          # share >= 1 - alpha
                    "best_mu_ts": float | null, "best_index": int | null}, ...],
         "criterion": "ci_low" | "share"}     # the rule that chose the (last) box

    ``weights`` (one per row, default 1): importance weights that make the rows a sample of
    the sampled distribution when they come from several (a campaign and its region checks,
    :func:`mixture_weights`); ``share`` is then the weighted stable share and the Wilson
    interval uses Kish's effective sample size ``n_eff``.

    ``found`` is False (and ``boxes`` empty) when no box along the trajectory reaches the
    target share with ``min_n`` realisations."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha: must be in (0, 1), got {alpha}")
    if not 0 < peel < 0.5:
        raise ValueError(f"peel: must be in (0, 0.5), got {peel}")
    if max_boxes < 1:
        raise ValueError(f"max_boxes: must be >= 1, got {max_boxes}")
    w_all = np.ones(len(df)) if weights is None else np.asarray(weights, dtype=float)
    if w_all.shape != (len(df),) or not np.all(np.isfinite(w_all) & (w_all > 0)):
        raise ValueError("weights: expected one finite positive weight per row")
    resolved = {p: r for p, r in analysis.resolve_ranges(df, ranges).items()
                if np.isfinite(r[0]) and np.isfinite(r[1]) and r[1] > r[0]}
    params = list(resolved)
    target = 1.0 - alpha
    out: dict[str, Any] = {"alpha": alpha, "target": target, "confidence": confidence,
                           "method": "prim", "parameters": params, "found": False, "boxes": []}
    if not params or not len(df):
        return out
    X = np.column_stack([_unit(df[p].to_numpy(dtype=float), *resolved[p]) for p in params])
    finite = np.all(np.isfinite(X), axis=1)
    y = (~analysis.unstable_mask(df, verdict)).astype(float)
    left = finite.copy()
    for _ in range(int(max_boxes)):
        idx = np.flatnonzero(left)
        if idx.size < min_n:
            break
        Xs, ys, ws = X[idx], y[idx], w_all[idx]
        trajectory = _peel(Xs, ys, ws, peel, min_n)
        sure, good = [], []
        for box in trajectory:
            st = _Stats(ys, ws, _in_box(box, Xs))
            if st.n >= min_n and st.share >= target:
                good.append((st.share * st.n_eff, st.n, box))
                if st.ci_low(confidence) >= target:
                    sure.append((st.share * st.n_eff, st.n, box))
        if not good:
            break
        # the confident boxes first (lower bound >= target); else the point estimate
        _, _, box = max(sure or good, key=lambda t: (t[0], t[1]))
        if not sure:
            box = _paste(Xs, ys, ws, box, target, peel / 2)
        out["criterion"] = "ci_low" if sure else "share"
        bounds = {p: [_from_unit(box[j, 0], *resolved[p]), _from_unit(box[j, 1], *resolved[p])]
                  for j, p in enumerate(params)}
        # outermost faces are the sampled ranges themselves (no rounding through log10)
        for j, p in enumerate(params):
            if box[j, 0] == 0.0:
                bounds[p][0] = float(resolved[p][0])
            if box[j, 1] == 1.0:
                bounds[p][1] = float(resolved[p][1])
        member = left & inside(df, bounds)
        out["boxes"].append(_box_stats(df, member, w_all, bounds, target, confidence,
                                       verdict, by))
        left &= ~member
    out["found"] = bool(out["boxes"])
    return out


def mixture_weights(df: pd.DataFrame, draws: Sequence[tuple[int, Mapping[str, Any]]],
                    ranges: Mapping[str, Sequence]) -> np.ndarray:
    """Importance weights of rows pooled from several uniform (in the unit cube of
    ``ranges``: log10 for log scale) draws: ``draws`` lists ``(n_c, box_c)`` per source, the
    box ``{NAME: (low, high)}`` it drew in (a parameter left out: its whole range). A row's
    weight is ``1 / q(x)`` with ``q(x) = sum_c n_c 1[x in box_c] / vol_c`` the pooled
    density, normalised to a mean of 1, so weighted shares estimate the shares under the
    original (whole-range) distribution."""
    q = np.zeros(len(df))
    resolved = {p: tuple(ranges[p]) for p in ranges}
    for n_c, box in draws:
        vol = 1.0
        for p, (lo, hi, scale) in resolved.items():
            b = box.get(p, (lo, hi))
            u = _unit(np.array([b[0], b[1]], dtype=float), lo, hi, scale)
            vol *= max(u[1] - u[0], 1e-12)
        q += n_c * inside(df, {p: box[p] for p in box if p in ranges}) / vol
    if np.any(q <= 0):
        raise ValueError("draws: a row lies outside every source box")
    w = 1.0 / q
    return w / w.mean()


def _box_stats(df: pd.DataFrame, member: np.ndarray, w: np.ndarray, bounds: dict,
               target: float, confidence: float, verdict: str, by: str) -> dict[str, Any]:
    stable_row = ~analysis.unstable_mask(df, verdict)
    st = _Stats(stable_row.astype(float), w, member)
    lo, hi = analysis.wilson_interval(st.share * st.n_eff, st.n_eff, confidence)
    stable = member & stable_row
    best_mu, best_index = _best(df[stable], by)
    return {"bounds": bounds, "n": st.n, "stable": int(stable.sum()),
            "share": st.share if st.n else None, "n_eff": st.n_eff,
            "ci_low": float(lo), "ci_high": float(hi),
            "meets_target": bool(st.n and st.share >= target),
            "best_mu_ts": best_mu, "best_index": best_index}


def _best(stable_rows: pd.DataFrame, by: str) -> tuple[float | None, int | None]:
    if by not in stable_rows or not len(stable_rows):
        return None, None
    v = stable_rows[by].to_numpy(dtype=float)
    ok = np.isfinite(v)
    if not ok.any():
        return None, None
    i = int(np.argmin(np.where(ok, v, np.inf)))
    index = int(stable_rows["index"].iloc[i]) if "index" in stable_rows else None
    return float(v[i]), index


def conditioned_ranges(
    df: pd.DataFrame,
    region: Mapping[str, Any],
    ranges: Mapping[str, Sequence] | None = None,
    *,
    bins: int = 10,
    threshold: float = ALPHA,
    confidence: float = 0.95,
    verdict: str = "stable",
    min_n: int = 5,
) -> dict[str, Any]:
    """Per parameter, the recommended ranges (``analysis.recommended_ranges``, statistic
    ``rate``: the unstable rate of a bin at most ``threshold``, ``min_n`` realisations per bin)
    among the realisations whose other parameters lie in the region's first box:
    ``{NAME: {"n": int, "recommended": [[low, high], ...]}}`` (``{}`` without a region)."""
    if not region.get("boxes"):
        return {}
    bounds = region["boxes"][0]["bounds"]
    resolved = analysis.resolve_ranges(df, ranges)
    out = {}
    for p in bounds:
        sub = df.loc[inside(df, bounds, skip=p)]
        low, high, scale = resolved[p]
        table = analysis.unstable_rate_bins(sub, p, bins, low, high, scale, confidence,
                                            verdict=verdict)
        rec = analysis.recommended_ranges(table, threshold, statistic="rate", min_n=min_n)
        out[p] = {"n": len(sub), "recommended": [list(r) for r in rec]}
    return out


def region_seed(campaign_id: str, box: int, seed: int, round_: int = 0) -> int:
    """A seed for check ``round_`` of box ``box`` of campaign ``campaign_id`` that no campaign
    of the same spec shares by accident (derived from the id: reproducible)."""
    digest = hashlib.sha256(f"{campaign_id}:{box}:{seed}:{round_}".encode()).digest()
    return int.from_bytes(digest[:4], "big")


def region_specs(spec: CampaignSpec, campaign_id: str, region: Mapping[str, Any],
                 n: int, round_: int = 0) -> list[CampaignSpec]:
    """One spec per box of ``region``: ``spec`` with each continuous parameter of the box drawn
    inside the box's bounds (same distribution), ``n`` realisations (split evenly over the
    boxes, at least 1 each), random sampling, a fresh seed (:func:`region_seed`) and
    ``origin = {campaign: campaign_id, kind: "region", box: k, round: round_}``."""
    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    boxes = region.get("boxes") or []
    if not boxes:
        raise ValueError("region: no box to check (no recommended region was found)")
    data = spec.model_dump(mode="json")
    out = []
    per_box = max(1, n // len(boxes))
    for k, box in enumerate(boxes):
        params = []
        for p in data["parameters"]:
            p = dict(p)
            b = box["bounds"].get(p["name"]) if p.get("devices") is None else None
            if b is not None and p["distribution"] in ("log_uniform", "uniform"):
                p["low"], p["high"] = float(b[0]), float(b[1])
            params.append(p)
        new = {**data, "parameters": params, "n_realisations": per_box,
               "name": f"{spec.name} region check {round_ + 1}.{k + 1}",
               "seed": region_seed(campaign_id, k, spec.seed, round_),
               "sampling": {"method": "random"},
               "chunk_size": min(spec.chunk_size, per_box),
               "origin": {"campaign": campaign_id, "kind": "region", "box": k,
                          "round": round_}}
        out.append(CampaignSpec.model_validate(new))
    return out


def box_of(spec: CampaignSpec) -> dict[str, list[float]]:
    """The bounds a region-check spec draws in: ``{NAME: [low, high]}``."""
    return {p.name: [float(p.low), float(p.high)] for p in spec.parameters
            if p.continuous and p.devices is None}


def verification(df: pd.DataFrame, *, alpha: float = ALPHA, confidence: float = 0.95,
                 verdict: str = "stable", by: str = "mu_ts") -> dict[str, Any]:
    """The verified stable share of a region check's results: ``{"n", "stable", "unstable",
    "failed_numeric", "share", "ci_low", "ci_high", "meets_target" (share >= 1 - alpha),
    "confident" (ci_low >= 1 - alpha), "best_mu_ts", "best_index"}``."""
    c = analysis.counts(df, verdict)
    n, k = c["total"], c["stable"]
    lo, hi = (float(x) for x in analysis.wilson_interval(k, n, confidence))
    stable = df.loc[~analysis.unstable_mask(df, verdict)]
    best_mu, best_index = _best(stable, by)
    return analysis.jsonable({
        "n": n, "stable": k, "unstable": c["unstable"], "failed_numeric": c["failed_numeric"],
        "share": k / n if n else None, "ci_low": lo, "ci_high": hi,
        "meets_target": bool(n and k / n >= 1 - alpha),
        "confident": bool(n and lo >= 1 - alpha),
        "best_mu_ts": best_mu, "best_index": best_index,
    })
