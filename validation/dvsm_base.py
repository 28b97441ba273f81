"""Generate the dVSM base the study ships (``campaigns/study/data/dvsm_base.json``).

Runs the shipped ``dvsm`` preset campaign (WSCC 9-bus, dual VSM, six parameters log-uniform
over [0.01, 100], the paper's +-0.5 pu load step) through the ordinary campaign path (spec ->
store -> dask -> Parquet), takes its top configuration (rank 1: the stable realisation with
the lowest ``mu_ts``) exactly as ``gsc.base_from`` resolves it, and stores the matrices with
their provenance (preset, realisations, seed, spec hash, code version, git commit, counts).
``gsc study run`` uses that file when no ``--dvsm-from CAMPAIGN_ID`` is given.

    PYTHONPATH=. python validation/dvsm_base.py [--n 20000] [--seed 1] [--workers 2]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import subprocess
import tempfile
from pathlib import Path

from campaigns.analysis import top_configurations
from campaigns.orchestrate import (
    ClusterSettings,
    connect,
    run_campaign,
    store_resolver,
    submit_campaign,
)
from campaigns.spec import BaseFrom, spec_from_preset, spec_hash
from storage import Store

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "campaigns" / "study" / "data" / "dvsm_base.json"


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=None, help="realisations (default: the preset's)")
    ap.add_argument("--seed", type=int, default=None, help="seed (default: the preset's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    from service.version import version

    overrides = {k: v for k, v in (("n_realisations", args.n), ("seed", args.seed)) if v}
    spec = spec_from_preset("dvsm", **overrides)
    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(Path(tmp))
        rec = submit_campaign(store, spec, code_version=version())
        with connect(ClusterSettings(workers=args.workers)) as client:
            rec = run_campaign(store, rec.id, client)
        if rec.state != "completed":
            raise SystemExit(f"campaign {rec.id} ended {rec.state}: {rec.error}")
        df = store.read_results(rec.id)
        top = top_configurations(df, n=1)
        if top.empty:
            raise SystemExit(f"campaign {rec.id}: no stable realisation with a finite mu_ts")
        M, D, K, dual = store_resolver(store)(BaseFrom(campaign=rec.id, rank=1))
    best = top.iloc[0]
    out = {
        "source": "top configuration (rank 1, lowest mu_ts among the stable realisations) of "
                  "the shipped dvsm preset campaign on WSCC 9-bus",
        "generated_by": "validation/dvsm_base.py",
        "generated_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "preset": "dvsm",
        "n_realisations": spec.n_realisations,
        "seed": spec.seed,
        "spec_hash": spec_hash(spec),
        "code_version": version(),
        "git_commit": _commit(),
        "stable": int(rec.stable),
        "done": int(rec.done),
        "index": int(best["index"]),
        "mu_ts": float(best["mu_ts"]),
        "M": [[float(x) for x in r] for r in M[0]] if M.ndim == 3 else M.tolist(),
        "D": [[float(x) for x in r] for r in D[0]] if D.ndim == 3 else D.tolist(),
        "K": [[float(x) for x in r] for r in K[0]] if K.ndim == 3 else K.tolist(),
        "dual": bool(dual[0]) if hasattr(dual, "__len__") else bool(dual),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
