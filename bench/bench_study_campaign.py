"""Benchmark: a large-grid Monte Carlo preset (default ``activsg2000_vsm``, 200 realisations)
through the ordinary campaign path (spec -> store -> dask workers -> Parquet) on K workers.

Prints the campaign's wall time, realisations per second, the counts, and the ratio of the
wall time to the serial estimate (the chunks' own wall times summed, divided by K): 1.0 is
perfect scaling, more is dask and start-up overhead (or other processes on the cores).

    PYTHONPATH=. python bench/bench_study_campaign.py [--preset activsg2000_vsm] [--n 200]
        [--workers 2] [--t-end 20] [--no-screen]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from campaigns.orchestrate import ClusterSettings, connect, run_campaign, submit_campaign
from campaigns.spec import spec_from_preset
from storage import Store


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="activsg2000_vsm")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--t-end", type=float, default=None, help="override simulation.t_end")
    ap.add_argument("--no-screen", action="store_true",
                    help="simulate every realisation (simulation.screen_eigen false): the "
                    "time-domain cost even where criterion 2 or 3 already fails")
    args = ap.parse_args()
    over = {"n_realisations": args.n}
    sim = {}
    if args.t_end is not None:
        sim["t_end"] = args.t_end
    if args.no_screen:
        sim["screen_eigen"] = False
    if sim:
        over["simulation"] = sim
    spec = spec_from_preset(args.preset, **over)
    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(Path(tmp))
        rec = submit_campaign(store, spec, code_version="bench")
        t0 = time.perf_counter()
        with connect(ClusterSettings(workers=args.workers)) as client:
            rec = run_campaign(store, rec.id, client)
        wall = time.perf_counter() - t0
        chunks = store.get_chunks(rec.id)
        serial = sum(c.wall_s or 0.0 for c in chunks)
    print(json.dumps({
        "preset": args.preset, "n": args.n, "workers": args.workers,
        "t_end": spec.simulation.t_end, "screen_eigen": spec.simulation.screen_eigen,
        "state": rec.state, "wall_s": wall,
        "realisations_per_s": args.n / wall, "stable": rec.stable, "unstable": rec.unstable,
        "failed": rec.failed, "chunks_failed": rec.chunks_failed,
        "chunk_wall_sum_s": serial,
        "ratio_wall_to_serial_over_workers": wall / (serial / args.workers) if serial else None,
    }, indent=1))


if __name__ == "__main__":
    main()
