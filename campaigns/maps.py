"""Pairwise stability maps: for every pair of sampled parameters, the stable share on a 2-D grid
of bins (``log10``-spaced for log-scale parameters), with the counts, and the stable
realisations to draw on top. Pure functions, no I/O.

Schema of ``summary["maps"]`` (:func:`stability_maps`)::

    {"bins": int, "verdict": "stable",
     "parameters": {NAME: {"low": float, "high": float, "scale": "log" | "linear",
                           "edges": [float, ...]}},          # bins + 1 edges
     "pairs": [{"x": NAME, "y": NAME,
                "n": [[int, ...], ...],        # n[iy][ix]: realisations in the cell
                "stable": [[int, ...], ...],   # stable ones among them
                "share": [[float | null, ...], ...]},        # stable / n, null when n = 0
               ...],                           # x before y in table order, every pair once
     "stable_points": {"total": int, "returned": int,
                       "index": [int, ...], NAME: [float, ...], ...}}

Cells are ``[low, high)`` per axis, the last one closed (``analysis.assign_bins``); rows
outside a parameter's range are left out of that parameter's pairs. ``stable_points`` keeps at
most ``max_points`` stable realisations, evenly spaced in table order (deterministic).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from itertools import combinations
from typing import Any

import numpy as np
import pandas as pd

from campaigns import analysis

__all__ = ["pair_grid", "stability_maps"]

MAP_BINS = 10
MAX_POINTS = 2000


def pair_grid(df: pd.DataFrame, x: str, y: str, x_edges: np.ndarray, y_edges: np.ndarray,
              *, verdict: str = "stable") -> dict[str, np.ndarray]:
    """``{"n", "stable", "share"}`` arrays ``(len(y_edges) - 1, len(x_edges) - 1)`` (row = y
    bin); ``share`` is NaN in an empty cell."""
    ix = analysis.assign_bins(df[x].to_numpy(dtype=float), x_edges)
    iy = analysis.assign_bins(df[y].to_numpy(dtype=float), y_edges)
    nx, ny = len(x_edges) - 1, len(y_edges) - 1
    ok = (ix >= 0) & (iy >= 0)
    cell = iy[ok] * nx + ix[ok]
    stable = ~analysis.unstable_mask(df, verdict)[ok]
    n = np.bincount(cell, minlength=nx * ny).reshape(ny, nx)
    k = np.bincount(cell[stable], minlength=nx * ny).reshape(ny, nx)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(n > 0, k / np.maximum(n, 1), np.nan)
    return {"n": n, "stable": k, "share": share}


def stability_maps(
    df: pd.DataFrame,
    ranges: Mapping[str, Sequence] | None = None,
    bins: int = MAP_BINS,
    *,
    verdict: str = "stable",
    max_points: int = MAX_POINTS,
) -> dict[str, Any]:
    """The ``maps`` block (schema in the module docstring), JSON-ready."""
    resolved = {p: r for p, r in analysis.resolve_ranges(df, ranges).items()
                if np.isfinite(r[0]) and np.isfinite(r[1])}
    edges = {p: analysis.bin_edges(lo, hi, bins, scale) for p, (lo, hi, scale) in
             resolved.items()}
    pairs = []
    for x, y in combinations(resolved, 2):
        grid = pair_grid(df, x, y, edges[x], edges[y], verdict=verdict)
        pairs.append({"x": x, "y": y, **{k: v.tolist() for k, v in grid.items()}})
    stable = df.loc[~analysis.unstable_mask(df, verdict)]
    total = len(stable)
    if total > max_points:
        keep = np.unique(np.linspace(0, total - 1, max_points).round().astype(int))
        stable = stable.iloc[keep]
    points: dict[str, Any] = {"total": total, "returned": len(stable)}
    if "index" in stable:
        points["index"] = stable["index"].tolist()
    for p in resolved:
        points[p] = stable[p].tolist()
    return analysis.jsonable({
        "bins": bins,
        "verdict": verdict,
        "parameters": {p: {"low": lo, "high": hi, "scale": scale, "edges": edges[p].tolist()}
                       for p, (lo, hi, scale) in resolved.items()},
        "pairs": pairs,
        "stable_points": points,
    })
