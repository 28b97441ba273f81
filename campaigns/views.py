"""What the dashboard draws from a stored campaign: a columnar sample of its result points and
the re-simulation of one realisation (trajectories and eigenvalues).

Both read the done chunks only (``Store.read_results``), like the summary and the report.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyarrow.dataset as ds

from campaigns.analysis import jsonable
from campaigns.orchestrate import store_resolver
from campaigns.resimulate import resimulate
from campaigns.spec import CampaignSpec
from campaigns.stored import campaign_facts, campaign_spec
from storage import Store
from storage.repository import CampaignRecord

#: Columns every point sample carries besides the parameters.
POINT_COLUMNS = ("index", "stable", "failure_reason", "mu_ts")
#: Columns of the stored row shown next to a re-simulation.
STORED_COLUMNS = ("stable", "paper_stable", "failure_reason", "eig_stable", "eig_fast_ok",
                  "cf_settled", "limits_ok", "sim_ok", "simulated", "mu_ts", "max_real_eig",
                  "fastest_decay", "fastest_oscillation")


class ViewError(ValueError):
    """A request the views cannot answer; ``field`` names the parameter at fault."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def parameter_names(spec: CampaignSpec) -> list[str]:
    """The sampled columns of ``spec`` that the analysis shows (tied followers left out)."""
    return list(spec.draw_columns)


def sample_points(store: Store, rec: CampaignRecord, columns: list[str] | None = None,
                  limit: int = 5000) -> dict[str, Any]:
    """At most ``limit`` result rows, columnar: ``{"total", "returned", "parameters",
    "columns": {name: [...]}}``.

    ``columns``: parameter columns and/or ``mu_ts`` (default: every sampled parameter);
    ``index``, ``stable`` and ``failure_reason`` always come along. When the campaign has more
    rows than ``limit``, evenly spaced rows (by index order) are kept, the first and the last
    included, so the sample is deterministic. NaN becomes ``null``."""
    params = list(campaign_facts(store, rec).draw_columns)
    allowed = [*params, "mu_ts"]
    wanted = list(dict.fromkeys(columns or [*params, "mu_ts"]))
    for name in wanted:
        if name not in allowed:
            raise ViewError("columns", f"{name!r} is not a column of this campaign "
                                       f"(one of {', '.join(allowed)})")
    read = list(dict.fromkeys([*POINT_COLUMNS[:3], *wanted]))
    df = store.read_results(rec.id, columns=read) if rec.done else None
    total = 0 if df is None else len(df)
    if df is not None and total > limit:
        keep = np.unique(np.linspace(0, total - 1, limit).round().astype(int))
        df = df.iloc[keep]
    cols = {} if df is None else {c: jsonable(df[c].tolist()) for c in read}
    return {"total": total, "returned": 0 if df is None else len(df),
            "parameters": [p for p in params if p in wanted], "columns": cols}


def _decimate(n: int, max_points: int) -> np.ndarray:
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(int))


def realisation_detail(store: Store, rec: CampaignRecord, index: int,
                       max_points: int = 2000) -> dict[str, Any]:
    """Re-simulate realisation ``index`` of a stored campaign (:func:`resimulate`):
    ``{"index", "configuration", "stored", "t", "omega", "v", "omega_coi", "converters_total",
    "eigenvalues", "t_min", "bounds"}``.

    ``t`` (s), ``omega`` and ``v`` ({unit: [...]}, pu; at most 12 converters, the largest, of
    ``converters_total``) and ``omega_coi`` (the centre-of-inertia frequency, pu) keep at most
    ``max_points`` samples (evenly spaced, first and last kept).
    ``eigenvalues``: ``{"re", "im"}`` in 1/s.
    ``bounds``: the limits of criterion 3, ``-Re(lambda) < 1/t_min`` and
    ``|Im(lambda)| < 2 pi / t_min`` (``re_min = -1/t_min``, ``im_max = 2 pi/t_min``).
    ``stored``: the verdict columns of the stored row. :class:`ViewError` (field ``index``)
    when the index is out of range or no done chunk holds that realisation."""
    spec = campaign_spec(store, rec)
    if not 0 <= index < rec.total:
        raise ViewError("index", f"realisation {index} is out of range 0..{rec.total - 1}")
    row = store.read_results(rec.id, filters=ds.field("index") == index) if rec.done else None
    if row is None or len(row) != 1:
        raise ViewError("index", f"realisation {index} is not in a finished chunk of campaign "
                                 f"{rec.id} (yet)")
    detail = resimulate(spec, row, store_resolver(store))
    keep = _decimate(len(detail["t"]), max_points)

    def pick(values: list[float]) -> list[float]:
        arr = np.asarray(values, dtype=float)[keep]
        return jsonable(arr.tolist())

    t_min = spec.criteria.t_min
    stored = {c: row[c].iloc[0] for c in STORED_COLUMNS if c in row}
    return jsonable({
        "index": index,
        "configuration": detail["configuration"],
        "stored": stored,
        "t": pick(detail["t"]),
        "omega": {str(bus): pick(v) for bus, v in detail["omega"].items()},
        "v": {str(bus): pick(v) for bus, v in detail["v"].items()},
        "omega_coi": pick(detail["omega_coi"]),
        "converters_total": detail["converters_total"],
        "eigenvalues": detail["eigenvalues"],
        "t_min": t_min,
        "bounds": {"re_min": -1.0 / t_min, "im_max": 2 * math.pi / t_min},
    })
