"""Tuning against plain Monte Carlo on the VSM preset, at equal budget: the best stable mu_ts
that ``campaigns.tune`` (Optuna TPE, one batch per generation) finds with ``--budget``
realisations, and with a tenth of it, against the best of a plain Monte Carlo campaign of
``--budget`` realisations (the preset's log-uniform draws). Real dask cluster and storage.

    PYTHONPATH=. python bench/bench_tune.py --budget 2000 --workers 2
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from campaigns.analysis import top_configurations
from campaigns.orchestrate import ClusterSettings, connect, run_campaign, submit_campaign
from campaigns.spec import spec_from_preset
from campaigns.tune import tune
from storage import Store


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--batch", type=int, default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--preset", default="vsm")
    args = ap.parse_args()
    spec = spec_from_preset(args.preset, n_realisations=args.budget, seed=args.seed,
                            chunk_size=min(500, args.budget))
    with tempfile.TemporaryDirectory() as tmp, Store.open(Path(tmp)) as store, \
            connect(ClusterSettings(workers=args.workers)) as client:

        def run(s):
            return run_campaign(store, submit_campaign(store, s, code_version="bench").id,
                                client)

        t0 = time.perf_counter()
        mc = run(spec)
        mc_best = float(top_configurations(store.read_results(mc.id), 1)["mu_ts"].iloc[0]) \
            if mc.stable else float("nan")
        t_mc = time.perf_counter() - t0
        out = {}
        for budget in (args.budget, args.budget // 10):
            t0 = time.perf_counter()
            res = tune(store, spec, budget, run, batch=args.batch)
            best = res["best"][0]["mu_ts"] if res["best"] else float("nan")
            out[budget] = (best, res["stable"], time.perf_counter() - t0, res["batch"])
    print(f"preset {args.preset}, seed {args.seed}, {args.workers} workers")
    print(f"plain Monte Carlo, {args.budget} realisations: best stable mu_ts {mc_best:.4g} "
          f"({mc.stable} stable), {t_mc:.1f} s")
    for budget, (best, stable, wall, batch) in out.items():
        print(f"tuning (TPE, batch {batch}), {budget} realisations: best stable mu_ts "
              f"{best:.4g} ({stable} stable), {wall:.1f} s; MC best / tuning best = "
              f"{mc_best / best:.1f}x")


if __name__ == "__main__":
    main()
