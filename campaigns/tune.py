"""Tuning: minimise ``mu_ts`` subject to the stability criteria over a spec's parameter ranges
with Optuna, one batch of realisations per generation.

Each generation asks the study for ``batch`` trials (TPE, multivariate, with the constant
liar so that a batch spreads out; seeded by the spec's seed), turns them into one campaign
whose ``sampling.points`` are the trials' values (so it is stored, deterministic, resumable and
reported like any campaign, linked by ``origin: {campaign: TUNING_ID, kind: "tune", round: g}``)
and runs it with ``run_generation`` (on the caller's dask cluster and storage), then tells the
study each realisation's result:

- objective ``log10(mu_ts)`` of a stable realisation; ``PENALTY`` for an unstable one (or one
  without a finite ``mu_ts``);
- constraint ``unstable`` (``Trial.set_constraint``, feasible when <= 0): ``-1`` stable,
  ``+1`` unstable, so TPE models the stable region apart from the objective.

The load-step sign stays random per realisation, as in the spec: the best configuration is the
best *realisation*, sign included.
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Callable
from typing import Any

import numpy as np
import optuna
import pandas as pd

from campaigns import analysis
from campaigns.spec import CampaignSpec
from storage import Store
from storage.repository import CampaignRecord

__all__ = ["PENALTY", "default_batch", "generation_spec", "tune"]

PENALTY = 10.0  # objective of an unstable realisation (log10 mu_ts of stable ones is ~ -4..2)
TOP_N = 5


def default_batch(budget: int) -> int:
    """Realisations per generation: a tenth of the budget, between 8 and 256."""
    return int(min(256, max(8, budget // 10)))


def _columns(spec: CampaignSpec) -> list[tuple[str, float, float, bool]]:
    cols = [(c, p.low, p.high, p.distribution == "log_uniform")
            for p in spec.parameters if p.continuous for c in p.columns]
    if not cols:
        raise ValueError("parameters: tuning needs at least one log_uniform or uniform parameter")
    return cols


def generation_spec(spec: CampaignSpec, tuning_id: str, round_: int,
                    points: dict[str, list[float]]) -> CampaignSpec:
    """The campaign of generation ``round_``: ``spec`` with ``sampling.points``, as many
    realisations as points, a seed per generation and the ``tune`` origin."""
    n = len(next(iter(points.values())))
    data = spec.model_dump(mode="json")
    data.update({"name": f"{spec.name} tune {tuning_id[:8]} g{round_ + 1}", "n_realisations": n,
                 "seed": spec.seed + round_,
                 # a few chunks per generation, so that every worker takes part
                 "chunk_size": min(spec.chunk_size, max(8, math.ceil(n / 4))),
                 "sampling": {"method": "random", "points": points},
                 "origin": {"campaign": tuning_id, "kind": "tune", "round": round_}})
    return CampaignSpec.model_validate(data)


def _objective(row: pd.Series, stable: bool) -> float:
    mu = float(row["mu_ts"]) if pd.notna(row.get("mu_ts")) else math.nan
    if stable and math.isfinite(mu) and mu > 0:
        return math.log10(mu)
    return PENALTY


def tune(
    store: Store,
    spec: CampaignSpec,
    budget: int,
    run_generation: Callable[[CampaignSpec], CampaignRecord],
    *,
    batch: int | None = None,
    tuning_id: str | None = None,
    on_generation: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run a tuning of ``budget`` realisations; ``run_generation(spec)`` stores and runs one
    generation's campaign to its end and returns its record. Returns the tuning's summary::

        {"id", "name", "budget", "batch", "sampler": "tpe", "evaluated", "stable",
         "generations": [{"round", "campaign", "n", "stable", "best_mu_ts", "best_so_far"}],
         "best": [{"rank", "campaign", "index", COLUMN: value, ..., "mu_ts", "sign"}, ...]}
    """
    if budget < 1:
        raise ValueError(f"budget: must be >= 1, got {budget}")
    batch = default_batch(budget) if batch is None else batch
    if batch < 1:
        raise ValueError(f"batch: must be >= 1, got {batch}")
    cols = _columns(spec)
    tuning_id = tuning_id or uuid.uuid4().hex
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=spec.seed, multivariate=True, constant_liar=True,
                                         n_startup_trials=min(batch, budget))
    study = optuna.create_study(direction="minimize", sampler=sampler)
    generations, rows = [], []
    best_so_far = math.inf
    done, round_ = 0, 0
    while done < budget:
        size = min(batch, budget - done)
        trials = [study.ask() for _ in range(size)]
        points = {c: [t.suggest_float(c, lo, hi, log=log) for t in trials]
                  for c, lo, hi, log in cols}
        rec = run_generation(generation_spec(spec, tuning_id, round_, points))
        df = store.read_results(rec.id).sort_values("index") if rec.done else pd.DataFrame()
        stable = ~analysis.unstable_mask(df) if len(df) else np.zeros(0, bool)
        by_index = dict(zip(df["index"].tolist() if len(df) else [], range(len(df)),
                            strict=True))
        for i, trial in enumerate(trials):
            j = by_index.get(i)
            if j is None:  # a chunk that failed: the trial is lost, not scored
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
                continue
            trial.set_constraint("unstable", -1.0 if stable[j] else 1.0)
            study.tell(trial, _objective(df.iloc[j], bool(stable[j])))
        if len(df):
            part = df.assign(campaign=rec.id)
            rows.append(part)
            mu = part.loc[stable, "mu_ts"].to_numpy(dtype=float)
            gen_best = float(np.nanmin(mu)) if mu.size and np.isfinite(mu).any() else None
        else:
            gen_best = None
        if gen_best is not None:
            best_so_far = min(best_so_far, gen_best)
        info = {"round": round_, "campaign": rec.id, "n": size, "done": rec.done,
                "stable": int(stable.sum()), "best_mu_ts": gen_best,
                "best_so_far": best_so_far if math.isfinite(best_so_far) else None}
        generations.append(info)
        if on_generation is not None:
            on_generation(info)
        done += size
        round_ += 1
    table = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    top = (analysis.top_configurations(table, TOP_N) if len(table) else table)
    keep = ["rank", "campaign", "index", *[c for c, *_ in cols], "sign", "mu_ts"]
    best = top[[k for k in keep if k in top]].to_dict("records") if len(top) else []
    return analysis.jsonable({
        "id": tuning_id, "name": spec.name, "budget": budget, "batch": batch, "sampler": "tpe",
        "evaluated": len(table),
        "stable": int((~analysis.unstable_mask(table)).sum()) if len(table) else 0,
        "generations": generations, "best": best,
    })
