"""Analysis of a campaign's results table: unstable rates per parameter, the best configurations,
recommended ranges and a JSON-ready summary. Pure functions, no I/O.

Input: the results table, one row per realisation (see ``RESULT_COLUMNS``); every other numeric,
non-boolean column is a sampled parameter (``M22``, ``D12``, ``M22@bus3``, ...; see
``parameter_columns``). Criteria columns may be plain ``bool`` or pandas ``"boolean"`` with NA
meaning "not simulated" (unknown): NA never counts as a failure.

Definitions
-----------
- *unstable*: the verdict column (``stable`` by default, or ``paper_stable``) is not True.
- *by criterion*: among the unstable realisations, how many fail each criterion; one realisation
  may count under several names (``FAILURE_NAMES``)::

      eig_unstable    eig_stable  is False
      eig_fast        eig_fast_ok is False
      cf_not_settled  cf_settled  is False   (NA, not simulated, excluded)
      limits          limits_ok   is False   (NA excluded; the simulator also sets it False on
                                              a numeric failure)
      numeric         sim_ok      is False   (NA excluded)
      invalid_parameters  failure_reason == "invalid_parameters" (draws the simulator cannot
                      take, e.g. M not positive semi-definite; campaigns.chunk marks their
                      eigen criteria False without computing them, so these rows count here
                      only, not under eig_unstable / eig_fast)

- *primary reason* (``primary_reason``): one group per realisation from ``failure_reason``,
  the simulator's choice (numeric failure first, then eig_unstable, cf_not_settled, eig_fast,
  limits), ``invalid_parameters`` kept apart; the numeric reasons (``newton_divergence``,
  ``voltage_floor``, ``nan``, ``internal_voltage_ceiling``, ...) are grouped as ``numeric``.
  These groups are exclusive, so they stack to the unstable count (the report's bar charts
  use them).
- *bins*: ``bins`` equal-width intervals of ``log10(value)`` (``scale="log"``) or of the value
  (``"linear"``) over ``[low, high]``; each bin is ``[low, high)``, the last one ``[low, high]``.
  Values outside ``[low, high]`` or NaN are left out of the bins (not of the overall counts).
- *confidence interval*: the Wilson score interval of the binomial proportion at ``confidence``.
- *recommended ranges*: maximal runs of adjacent bins whose ``ci_high`` (the upper end of the
  confidence interval, by default; ``statistic="rate"`` uses the point estimate) is
  ``<= threshold`` and which hold at least ``min_n`` realisations, as ``(low, high)``. Using the
  upper bound is conservative: a thinly populated bin is not recommended on luck.

``summarise`` schema (``json.dumps(..., allow_nan=False)`` works; NaN/NA become ``null``)::

    {
      "schema": 1,
      "settings": {"verdict": "stable", "bins": 20, "confidence": 0.95, "threshold": 0.05,
                   "statistic": "ci_high", "min_n": 1, "top_n": 5, "by": "mu_ts"},
      "counts": {"total": int, "stable": int, "unstable": int,
                 "failed_numeric": int,      # sim_ok False
                 "not_simulated": int,       # simulated False (eigen screening)
                 "unstable_rate": float | null},
      "by_criterion": {"eig_unstable": int, "eig_fast": int, "cf_not_settled": int,
                       "limits": int, "numeric": int, "invalid_parameters": int},
      "parameters": {
        NAME: {"scale": "log" | "linear", "low": float | null, "high": float | null,
               "bins": [{"low": float, "high": float, "n": int, "unstable": int,
                         "rate": float | null, "ci_low": float | null,
                         "ci_high": float | null,
                         "by_criterion": {"eig_unstable": int, ..., "invalid_parameters": int}},
                        ...],
               "recommended": [[low, high], ...]},
        ...
      },
      "top": [{"rank": 1, "index": int, NAME: float, ..., "mu_ts": float, ...}, ...]
    }

Parameter columns: see ``parameter_columns`` (``sign``, ``sign_2``, ... are not parameters).
``top`` holds every column of the ``top_n`` best stable rows (``top_configurations``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import norm

from campaigns.columns import INVALID_PARAMETERS, RESULT_COLUMNS
from campaigns.jsonsafe import jsonable

#: Failure name -> the criterion column that is False when it fails.
CRITERIA_FAILURES = {
    "eig_unstable": "eig_stable",
    "eig_fast": "eig_fast_ok",
    "cf_not_settled": "cf_settled",
    "limits": "limits_ok",
    "numeric": "sim_ok",
}

#: Every failure name counted per bin and overall ("by criterion").
FAILURE_NAMES = (*CRITERIA_FAILURES, INVALID_PARAMETERS)

#: ``failure_reason`` values kept as their own group; any other non-empty reason is numeric.
CRITERION_REASONS = ("eig_unstable", "eig_fast", "cf_not_settled", "limits", INVALID_PARAMETERS)
#: The primary-reason groups, in stacking order.
PRIMARY_REASONS = (
    "eig_unstable",
    "eig_fast",
    "cf_not_settled",
    "limits",
    "numeric",
    INVALID_PARAMETERS,
    "other",
)

_SIGN = re.compile(r"sign(_\d+)?")

BIN_COLUMNS = ("low", "high", "n", "unstable", "rate", "ci_low", "ci_high")


# ----------------------------------------------------------------------------- helpers


def _false(df: pd.DataFrame, col: str) -> np.ndarray:
    """``col is False`` per row (NA and a missing column: not False)."""
    if col not in df:
        return np.zeros(len(df), dtype=bool)
    s = df[col].astype("boolean")
    return (s == False).fillna(False).to_numpy(dtype=bool)  # noqa: E712


def _true(df: pd.DataFrame, col: str) -> np.ndarray:
    """``col is True`` per row (NA and a missing column: not True)."""
    if col not in df:
        return np.zeros(len(df), dtype=bool)
    return df[col].astype("boolean").fillna(False).to_numpy(dtype=bool)


def unstable_mask(df: pd.DataFrame, verdict: str = "stable") -> np.ndarray:
    """Rows whose verdict (``stable`` or ``paper_stable``) is not True."""
    if verdict not in df:
        raise KeyError(f"verdict: column {verdict!r} not in the results table")
    return ~_true(df, verdict)


def criterion_failures(df: pd.DataFrame, verdict: str = "stable") -> dict[str, np.ndarray]:
    """Per failure name (``FAILURE_NAMES``), the unstable rows that fail that criterion; rows
    with invalid parameters count under ``invalid_parameters`` only."""
    unstable = unstable_mask(df, verdict)
    reason = df["failure_reason"] if "failure_reason" in df else pd.Series("", index=df.index)
    invalid = unstable & (reason == INVALID_PARAMETERS).fillna(False).to_numpy(dtype=bool)
    out = {name: unstable & ~invalid & _false(df, col) for name, col in CRITERIA_FAILURES.items()}
    out[INVALID_PARAMETERS] = invalid
    return out


def primary_reason(df: pd.DataFrame, verdict: str = "stable") -> pd.Series:
    """One group per row from ``failure_reason``: ``""`` for the stable rows, else one of
    ``PRIMARY_REASONS`` (numeric failure reasons grouped as ``numeric``; ``other`` for an
    unstable row with no reason)."""
    reason = (
        (df["failure_reason"] if "failure_reason" in df else pd.Series("", index=df.index))
        .fillna("")
        .astype(str)
    )
    group = np.where(
        reason.isin(CRITERION_REASONS), reason, np.where(reason == "", "other", "numeric")
    )
    group = np.where(unstable_mask(df, verdict), group, "")
    return pd.Series(group, index=df.index, dtype=object)


def wilson_interval(k, n, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval for ``k`` successes in ``n`` trials (NaN where ``n == 0``)."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence: must be in (0, 1), got {confidence}")
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    z = norm.ppf(0.5 + confidence / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        denom = 1 + z**2 / n
        centre = (p + z**2 / (2 * n)) / denom
        half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
        # the interval contains p mathematically; keep it so despite rounding (p = 0 or 1)
        low = np.where(n > 0, np.clip(np.minimum(centre - half, p), 0.0, 1.0), np.nan)
        high = np.where(n > 0, np.clip(np.maximum(centre + half, p), 0.0, 1.0), np.nan)
    return low, high


def parameter_columns(df: pd.DataFrame) -> list[str]:
    """The sampled-parameter columns: numeric, non-boolean columns not in ``RESULT_COLUMNS``,
    not ``mu_*`` (per-bus metrics) and not ``sign_<k>`` (later load steps), in table order."""
    fixed = set(RESULT_COLUMNS)
    out = []
    for col in df.columns:
        if col in fixed or str(col).startswith("mu_") or _SIGN.fullmatch(str(col)):
            continue
        dtype = df[col].dtype
        if pd.api.types.is_bool_dtype(dtype) or not pd.api.types.is_numeric_dtype(dtype):
            continue
        out.append(col)
    return out


def default_range(values, scale: str | None = None) -> tuple[float, float, str]:
    """``(low, high, scale)`` from the data: min/max of the finite values; log scale when every
    value is > 0 (unless ``scale`` is given). NaN bounds when there is no finite value."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, scale or "linear"
    if scale is None:
        scale = "log" if np.all(v > 0) else "linear"
    return float(v.min()), float(v.max()), scale


def bin_edges(low: float, high: float, bins: int = 20, scale: str = "log") -> np.ndarray:
    """``bins + 1`` edges over ``[low, high]``, evenly spaced in ``log10`` or linearly; a
    single bin when ``low == high``."""
    if scale not in ("log", "linear"):
        raise ValueError(f"scale: expected 'log' or 'linear', got {scale!r}")
    if int(bins) != bins or bins < 1:
        raise ValueError(f"bins: must be a positive integer, got {bins}")
    if not (np.isfinite(low) and np.isfinite(high)) or high < low:
        raise ValueError(f"range: expected finite low <= high, got ({low}, {high})")
    if scale == "log" and low <= 0:
        raise ValueError(f"range: log scale needs low > 0, got {low}")
    if high == low:
        return np.array([low, high], dtype=float)
    if scale == "log":
        return np.geomspace(low, high, int(bins) + 1)
    return np.linspace(low, high, int(bins) + 1)


def assign_bins(values, edges: np.ndarray) -> np.ndarray:
    """Bin number per value (``-1`` outside ``[edges[0], edges[-1]]`` or NaN); bins are
    ``[e_i, e_{i+1})`` and the last one is closed."""
    v = np.asarray(values, dtype=float)
    nb = len(edges) - 1
    idx = np.searchsorted(edges, v, side="right") - 1
    idx = np.where(v == edges[-1], nb - 1, idx)
    inside = np.isfinite(v) & (v >= edges[0]) & (v <= edges[-1])
    return np.where(inside, idx, -1)


# ----------------------------------------------------------------------------- analysis


def unstable_rate_bins(
    df: pd.DataFrame,
    param: str,
    bins: int = 20,
    low: float | None = None,
    high: float | None = None,
    scale: str = "log",
    confidence: float = 0.95,
    *,
    verdict: str = "stable",
) -> pd.DataFrame:
    """Unstable rate of ``param`` per bin: columns ``low, high, n, unstable, rate, ci_low,
    ci_high`` then one count per ``FAILURE_NAMES`` name. ``low``/``high`` default to the
    data's min/max; ``rate`` and the interval are NaN in an empty bin."""
    if param not in df:
        raise KeyError(f"param: column {param!r} not in the results table")
    values = df[param].to_numpy(dtype=float)
    d_low, d_high, _ = default_range(values, scale)
    low = d_low if low is None else float(low)
    high = d_high if high is None else float(high)
    columns = [*BIN_COLUMNS, *FAILURE_NAMES]
    if not (np.isfinite(low) and np.isfinite(high)):  # no data and no range
        return pd.DataFrame({c: pd.Series(dtype=float) for c in columns})
    edges = bin_edges(low, high, bins, scale)
    nb = len(edges) - 1
    idx = assign_bins(values, edges)
    inside = idx >= 0

    def count(mask: np.ndarray) -> np.ndarray:
        return np.bincount(idx[inside & mask], minlength=nb)

    n = count(np.ones(len(df), dtype=bool))
    unstable = count(unstable_mask(df, verdict))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(n > 0, unstable / np.maximum(n, 1), np.nan)
    ci_low, ci_high = wilson_interval(unstable, n, confidence)
    out = pd.DataFrame(
        {
            "low": edges[:-1],
            "high": edges[1:],
            "n": n,
            "unstable": unstable,
            "rate": rate,
            "ci_low": ci_low,
            "ci_high": ci_high,
        }
    )
    for name, mask in criterion_failures(df, verdict).items():
        out[name] = count(mask)
    return out


def primary_reason_bins(
    df: pd.DataFrame,
    param: str,
    bins: int = 20,
    low: float | None = None,
    high: float | None = None,
    scale: str = "log",
    *,
    verdict: str = "stable",
) -> pd.DataFrame:
    """Per bin (same edges as ``unstable_rate_bins``): ``low, high, n`` and the count of each
    ``PRIMARY_REASONS`` group; the groups sum to the bin's unstable count."""
    values = df[param].to_numpy(dtype=float)
    d_low, d_high, _ = default_range(values, scale)
    low = d_low if low is None else float(low)
    high = d_high if high is None else float(high)
    if not (np.isfinite(low) and np.isfinite(high)):
        return pd.DataFrame(
            {c: pd.Series(dtype=float) for c in ("low", "high", "n", *PRIMARY_REASONS)}
        )
    edges = bin_edges(low, high, bins, scale)
    nb = len(edges) - 1
    idx = assign_bins(values, edges)
    inside = idx >= 0
    group = primary_reason(df, verdict).to_numpy()
    out = pd.DataFrame(
        {"low": edges[:-1], "high": edges[1:], "n": np.bincount(idx[inside], minlength=nb)}
    )
    for name in PRIMARY_REASONS:
        out[name] = np.bincount(idx[inside & (group == name)], minlength=nb)
    return out


def top_configurations(
    df: pd.DataFrame, n: int = 5, by: str = "mu_ts", *, verdict: str = "stable"
) -> pd.DataFrame:
    """The ``n`` stable realisations with the lowest ``by`` (NaN left out), ties broken by
    ``index``; every column of the table, plus ``rank`` (1 = best) first."""
    if by not in df:
        raise KeyError(f"by: column {by!r} not in the results table")
    keep = _true(df, verdict) & np.isfinite(df[by].to_numpy(dtype=float))
    sub = df.loc[keep]
    order = [by, "index"] if "index" in sub else [by]
    top = sub.sort_values(order, kind="mergesort").head(max(int(n), 0)).reset_index(drop=True)
    top.insert(0, "rank", np.arange(1, len(top) + 1))
    return top


def recommended_ranges(
    bins_df: pd.DataFrame,
    threshold: float = 0.05,
    *,
    statistic: str = "ci_high",
    min_n: int = 1,
) -> list[tuple[float, float]]:
    """Merged ``(low, high)`` runs of adjacent bins with ``bins_df[statistic] <= threshold``
    (``"ci_high"``, conservative, by default, or ``"rate"``) and at least ``min_n`` realisations
    each; empty bins never qualify."""
    if statistic not in ("ci_high", "rate"):
        raise ValueError(f"statistic: expected 'ci_high' or 'rate', got {statistic!r}")
    ranges: list[tuple[float, float]] = []
    current: list[float] | None = None
    for row in bins_df.itertuples(index=False):
        value = getattr(row, statistic)
        ok = row.n >= max(min_n, 1) and np.isfinite(value) and value <= threshold
        if ok and current is not None:
            current[1] = float(row.high)
        elif ok:
            current = [float(row.low), float(row.high)]
        elif current is not None:
            ranges.append((current[0], current[1]))
            current = None
    if current is not None:
        ranges.append((current[0], current[1]))
    return ranges


def counts(df: pd.DataFrame, verdict: str = "stable") -> dict[str, Any]:
    """Overall counts (the ``counts`` block of ``summarise``)."""
    total = len(df)
    unstable = int(unstable_mask(df, verdict).sum())
    simulated = (
        df["simulated"].astype("boolean").fillna(False).to_numpy(dtype=bool)
        if "simulated" in df
        else np.ones(total, dtype=bool)
    )
    return {
        "total": total,
        "stable": total - unstable,
        "unstable": unstable,
        "failed_numeric": int(_false(df, "sim_ok").sum()),
        "not_simulated": int((~simulated).sum()),
        "unstable_rate": unstable / total if total else None,
    }


def resolve_ranges(
    df: pd.DataFrame, ranges: Mapping[str, Sequence] | None = None
) -> dict[str, tuple]:
    """``{param: (low, high, scale)}`` for every parameter column: from ``ranges`` where given
    (``scale`` optional there), else from the data (``default_range``)."""
    ranges = ranges or {}
    out = {}
    for p in parameter_columns(df):
        if p in ranges:
            r = tuple(ranges[p])
            scale = r[2] if len(r) > 2 else ("log" if r[0] > 0 else "linear")
            out[p] = (float(r[0]), float(r[1]), scale)
        else:
            out[p] = default_range(df[p].to_numpy(dtype=float))
    return out


def summarise(
    df: pd.DataFrame,
    ranges: Mapping[str, Sequence] | None = None,
    bins: int = 20,
    top_n: int = 5,
    threshold: float = 0.05,
    *,
    confidence: float = 0.95,
    verdict: str = "stable",
    statistic: str = "ci_high",
    min_n: int = 1,
    by: str = "mu_ts",
) -> dict[str, Any]:
    """The JSON-ready summary (schema in the module docstring)."""
    fails = criterion_failures(df, verdict)
    parameters = {}
    for p, (low, high, scale) in resolve_ranges(df, ranges).items():
        if np.isfinite(low) and np.isfinite(high):
            table = unstable_rate_bins(df, p, bins, low, high, scale, confidence, verdict=verdict)
        else:
            table = unstable_rate_bins(
                df, p, bins, scale=scale, confidence=confidence, verdict=verdict
            )
        rows = [
            {
                **{c: r[c] for c in BIN_COLUMNS},
                "by_criterion": {name: r[name] for name in FAILURE_NAMES},
            }
            for r in table.to_dict("records")
        ]
        rec = recommended_ranges(table, threshold, statistic=statistic, min_n=min_n)
        parameters[p] = {
            "scale": scale,
            "low": low,
            "high": high,
            "bins": rows,
            "recommended": [list(r) for r in rec],
        }
    top = top_configurations(df, top_n, by, verdict=verdict) if by in df else df.iloc[:0]
    summary = {
        "schema": 1,
        "settings": {
            "verdict": verdict,
            "bins": bins,
            "confidence": confidence,
            "threshold": threshold,
            "statistic": statistic,
            "min_n": min_n,
            "top_n": top_n,
            "by": by,
        },
        "counts": counts(df, verdict),
        "by_criterion": {name: int(m.sum()) for name, m in fails.items()},
        "parameters": parameters,
        "top": top.to_dict("records"),
    }
    return jsonable(summary)
