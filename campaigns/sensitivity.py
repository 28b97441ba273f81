"""Global sensitivity: Sobol' first-order and total indices of the stability verdict and of
``mu_ts`` per sampled parameter, from a campaign run with ``sampling: saltelli``
(campaigns.sampling: realisation ``i`` is row ``i % n`` of block ``i // n`` of the stacked
design ``[A; B; AB_1; ...; AB_d]``).

The indices are ``scipy.stats.sobol_indices`` (estimators of Saltelli 2010 for the first order,
Jansen 1999 for the total) given the evaluations as ``{"f_A", "f_B", "f_AB"}``; SciPy is a
dependency already, maintained, and takes precomputed runs, which is what a campaign is.
Confidence intervals: percentile bootstrap over the ``n`` base rows (each resample keeps the
``d + 2`` runs of a row together), ``n_boot`` resamples from a generator seeded by the
campaign's seed, so a summary is reproducible (``SobolResult.bootstrap`` draws from an unseeded
generator).

Outputs:

- ``stable``: 1 for a stable realisation, 0 otherwise (numerical failures included);
- ``mu_ts``: ``log10(mu_ts)``; a realisation without a finite ``mu_ts`` (not simulated after
  the eigenvalue screening, or a numerical failure) or an unstable one takes the largest
  ``log10(mu_ts)`` of the campaign, i.e. instability counts as the worst performance seen.

Schema of ``summary["sensitivity"]``::

    {"method": "saltelli", "n_base": int, "n_boot": int, "confidence": float,
     "parameters": [NAME, ...],
     "outputs": {"stable": {"variance": float,
                            "indices": {NAME: {"first": float, "first_ci": [lo, hi],
                                               "total": float, "total_ci": [lo, hi]}}},
                 "mu_ts": {...}}}

or ``{"method": "saltelli", "available": false, "reason": str}`` when the design is incomplete.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import sobol_indices

from campaigns import analysis
from campaigns.sampling import saltelli_blocks
from campaigns.spec import CampaignSpec

__all__ = ["outputs", "sobol"]

N_BOOT = 300


def outputs(df: pd.DataFrame, verdict: str = "stable") -> dict[str, np.ndarray]:
    """The two outputs per row (module docstring): ``{"stable": 0/1, "mu_ts": log10}``."""
    stable = (~analysis.unstable_mask(df, verdict)).astype(float)
    mu = df["mu_ts"].to_numpy(dtype=float) if "mu_ts" in df else np.full(len(df), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_mu = np.log10(mu)
    ok = np.isfinite(log_mu) & (stable == 1)
    worst = np.nanmax(np.where(np.isfinite(log_mu), log_mu, np.nan)) if np.isfinite(
        log_mu).any() else 0.0
    return {"stable": stable, "mu_ts": np.where(ok, log_mu, worst)}


def _indices(f: dict[str, np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    res = sobol_indices(func=f, n=n)
    return np.atleast_1d(res.first_order), np.atleast_1d(res.total_order)


def sobol(df: pd.DataFrame, spec: CampaignSpec, *, confidence: float = 0.95,
          n_boot: int = N_BOOT, verdict: str = "stable") -> dict[str, Any]:
    """The ``sensitivity`` block (module docstring) of a ``saltelli`` campaign's results."""
    if spec.sampling.method != "saltelli":
        raise ValueError("sampling.method: Sobol' indices need a campaign sampled with "
                         f"'saltelli', got {spec.sampling.method!r}")
    n, d = saltelli_blocks(spec)
    params = [c for p in spec.parameters if p.continuous for c in p.columns]
    head: dict[str, Any] = {"method": "saltelli", "n_base": n, "parameters": params}
    order = df.sort_values("index")
    if len(order) != spec.n_realisations or not np.array_equal(
            order["index"].to_numpy(), np.arange(spec.n_realisations)):
        return {**head, "available": False,
                "reason": f"{len(order)} of the design's {spec.n_realisations} realisations "
                          "are done; the indices need all of them"}
    rng = np.random.default_rng(spec.seed)
    boots = rng.integers(0, n, size=(n_boot, n))
    lo_q, hi_q = 50 * (1 - confidence), 50 * (1 + confidence)
    out = {}
    for name, y in outputs(order, verdict).items():
        blocks = y.reshape(d + 2, n)
        f = {"f_A": blocks[0][None], "f_B": blocks[1][None], "f_AB": blocks[2:][:, None, :]}
        first, total = _indices(f, n)
        samples = np.array([np.concatenate(_indices(
            {k: v[..., b] for k, v in f.items()}, n)) for b in boots])
        lo, hi = np.percentile(samples, [lo_q, hi_q], axis=0)
        out[name] = {
            "variance": float(np.var(np.concatenate([blocks[0], blocks[1]]))),
            "indices": {p: {"first": first[j], "first_ci": [lo[j], hi[j]],
                            "total": total[j], "total_ci": [lo[d + j], hi[d + j]]}
                        for j, p in enumerate(params)},
        }
    return analysis.jsonable({**head, "available": True, "n_boot": n_boot,
                              "confidence": confidence, "outputs": out})
