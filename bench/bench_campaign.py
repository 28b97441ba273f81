"""Benchmark: a whole campaign end to end through the real stack (issue: campaigns + storage).

Runs a shipped preset campaign (default ``vsm``: WSCC 9-bus, M22, D22, D11, K11 log-uniform in
[0.01, 100], the paper's +-0.5 pu P+Q step at bus 5 at t = 1 s, t_f = 20 s, h = 0.01 s, eigen
screening on) on an embedded dask ``LocalCluster`` of ``--workers`` processes, with SQLite and
Parquet in a temporary folder, exactly as ``gsc campaign run`` does: ``connect`` ->
``submit_campaign`` -> ``run_campaign`` (one task per chunk, results written by this process).

Prints:

- the cluster's startup time (``LocalCluster`` + ``Client`` until every worker is up) and
  shutdown time;
- the campaign's wall time (``run_campaign``: grid preparation, scatter, every chunk, every
  Parquet file and SQLite record) and the end-to-end wall time (startup + campaign +
  shutdown), with realisations/s for both;
- the simulator-only time: the sum of the chunks' wall times (measured inside the tasks) over
  the number of workers, i.e. the wall time a perfect scheduler would need, and its share of
  the campaign's wall time; the time this process spent writing Parquet files and SQLite records;
- as a same-run baseline, realisations/s of one in-process ``run_chunk`` of the same chunk size
  (the first chunk's realisations, after a 4-realisation warm-up), and the ratio
  cluster / in-process for the campaign and end to end (ideal: ``--workers``);
- a check that the stored table has exactly ``--n`` distinct realisations and that the first
  chunk's verdicts equal the in-process run's.

    python bench/bench_campaign.py [--preset vsm] [--n 20000] [--workers 2] [--chunk-size 256]
                                   [--t-end 20] [--seed 1] [--keep DIR] [--progress] [--no-screen]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per process (inherited by the workers)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

from campaigns.chunk import prepare, run_chunk
from campaigns.orchestrate import ClusterSettings, connect, run_campaign, submit_campaign
from campaigns.spec import preset_spec_names, spec_from_preset
from storage import Store


class TimedStore:
    """Wraps the ``Store`` methods ``run_campaign`` writes through, to time them."""

    WRITES = ("write_chunk", "record_chunk", "record_chunk_failure")

    def __init__(self, store: Store):
        self.store = store
        self.seconds = 0.0

    def __enter__(self):
        for name in self.WRITES:
            orig = getattr(self.store, name)
            setattr(self.store, name, self._wrap(orig))
        return self

    def _wrap(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
        return timed

    def __exit__(self, *exc):
        for name in self.WRITES:
            self.store.__dict__.pop(name, None)


def _progress(p) -> None:
    sys.stderr.write(f"\r  {p.done}/{p.total}  {p.rate:7.1f} realisations/s  ETA "
                     f"{p.eta_s or 0:6.0f} s" + ("\n" if p.done == p.total else ""))
    sys.stderr.flush()


def in_process(spec, chunk_size: int):
    """One ``run_chunk`` of the first ``chunk_size`` realisations in this process, after an
    untimed warm-up chunk of 4 realisations (first-call costs: lazy imports, caches)."""
    context = prepare(spec)
    n = min(chunk_size, spec.n_realisations)
    run_chunk(spec, context, list(range(n - min(4, n), n)))
    t0 = time.perf_counter()
    df = run_chunk(spec, context, list(range(n)))
    return df, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="vsm", choices=preset_spec_names())
    ap.add_argument("--n", type=int, default=20000, help="realisations (default 20000)")
    ap.add_argument("--workers", type=int, default=2, help="embedded cluster size (default 2)")
    ap.add_argument("--chunk-size", type=int, default=None,
                    help="realisations per task (default: the preset's, 1000)")
    ap.add_argument("--t-end", type=float, default=None,
                    help="simulated time in s (default: the preset's, 20)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--keep", metavar="DIR", default=None,
                    help="keep the data directory here instead of a deleted temporary one")
    ap.add_argument("--progress", action="store_true",
                    help="a progress line on stderr after each chunk")
    ap.add_argument("--no-screen", action="store_true",
                    help="simulate every realisation (the presets skip the time domain of those "
                         "failing criterion 2 or 3 at the operating point)")
    args = ap.parse_args()

    overrides = {"n_realisations": args.n, "seed": args.seed}
    if args.chunk_size is not None:
        overrides["chunk_size"] = args.chunk_size
    simulation = {}
    if args.t_end is not None:
        simulation["t_end"] = args.t_end
    if args.no_screen:
        simulation["screen_eigen"] = False
    if simulation:
        overrides["simulation"] = simulation
    spec = spec_from_preset(args.preset, **overrides)
    K = args.workers
    print(f"campaign {args.preset}: {spec.n_realisations} realisations, chunks of "
          f"{spec.chunk_size}, t_end {spec.simulation.t_end} s, dt {spec.simulation.dt} s, "
          f"screen_eigen {spec.simulation.screen_eigen}; {K} workers on {os.cpu_count()} cores")

    base_df, base_wall = in_process(spec, spec.chunk_size)
    base_rate = len(base_df) / base_wall
    print(f"in-process run_chunk of {len(base_df)}: {base_wall:8.2f} s  "
          f"{base_rate:8.1f} realisations/s  ({base_df['simulated'].mean():.1%} simulated)")

    data = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    try:
        store = Store.open(data)
        t_begin = time.perf_counter()
        with connect(ClusterSettings(workers=K)) as client:
            client.wait_for_workers(K)
            t_up = time.perf_counter()
            rec = submit_campaign(store, spec, code_version="bench")
            with TimedStore(store) as timed:
                rec = run_campaign(store, rec.id, client,
                                   progress=_progress if args.progress else None)
            t_run = time.perf_counter()
        t_end = time.perf_counter()

        startup, run, shutdown, total = t_up - t_begin, t_run - t_up, t_end - t_run, t_end - t_begin
        chunks = store.get_chunks(rec.id)
        sim_sum = sum(c.wall_s or 0.0 for c in chunks)
        sim_per_worker = sim_sum / K
        df = store.read_results(rec.id)
        n = rec.done
        print(f"state {rec.state}: {n}/{rec.total} realisations, {rec.stable} stable, "
              f"{rec.unstable} unstable, {rec.failed} numerical failures, "
              f"{rec.chunks_failed} failed chunks")
        print(f"cluster startup:          {startup:8.2f} s")
        print(f"campaign (run_campaign):  {run:8.2f} s  {n / run:8.1f} realisations/s")
        print(f"cluster shutdown:         {shutdown:8.2f} s")
        print(f"end to end:               {total:8.2f} s  {n / total:8.1f} realisations/s")
        print(f"simulator only:           {sim_per_worker:8.2f} s  (sum of {len(chunks)} chunk "
              f"wall times {sim_sum:.2f} s / {K} workers; {sim_per_worker / run:.1%} of the "
              "campaign's wall time)")
        print(f"storage writes (Parquet + SQLite, this process): {timed.seconds:6.2f} s")
        print(f"ratio cluster / in-process: {n / run / base_rate:.2f}x campaign, "
              f"{n / total / base_rate:.2f}x end to end (ideal {K}x)")
        distinct = df["index"].nunique() if len(df) else 0
        first = df[df["index"] < len(base_df)].reset_index(drop=True)
        same = (len(first) == len(base_df)
                and np.array_equal(first["stable"].to_numpy(), base_df["stable"].to_numpy()))
        print(f"check: {len(df)} rows, {distinct} distinct indices (expected "
              f"{spec.n_realisations}); first chunk verdicts equal the in-process run: {same}")
        store.close()
    finally:
        if not args.keep:
            shutil.rmtree(data, ignore_errors=True)


if __name__ == "__main__":
    main()
