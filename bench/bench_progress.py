"""Benchmark: what progress per realisation costs (issue 13, "Progress that moves").

The chunks of one campaign run on an embedded ``LocalCluster`` twice per round, in the order
AB, BA, AB, ... (so that a machine getting busier or quieter favours neither arm):

- baseline: ``run_chunk`` tasks without ``on_progress`` (the chunk reports nothing while it
  runs, as before);
- progress: the same tasks with ``on_progress=ChunkProgress(run, index)``, the workers
  publishing dask events, this process subscribed and feeding a ``ProgressReporter`` (what
  ``run_campaign`` does).

Prints realisations/s of both per round, the ratio progress / baseline (1.0: no cost), how many
progress reports arrived while the chunks ran, and checks that both tables are equal; then the
ratio of the best round of each arm (the least disturbed on a shared machine). Then the same
for in-process ``run_chunk`` calls (the observer's cost alone, no events), alternated, best of
each.

    python bench/bench_progress.py [--n 1024] [--chunk-size 256] [--workers 2] [--t-end 10]
                                   [--rounds 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pandas as pd
from distributed import wait

from campaigns.chunk import pass_context, prepare, run_chunk
from campaigns.chunk_progress import ChunkProgress
from campaigns.loop import (
    ChunkSubmitter,
    ProgressReporter,
    subscribe_progress,
    unsubscribe_progress,
)
from campaigns.orchestrate import ClusterSettings, connect, submit_campaign
from campaigns.spec import spec_from_preset
from storage import Store


def run_once(client, spec, context, rec, topic: str | None) -> tuple[float, pd.DataFrame, int]:
    reports: list = []
    reporter = ProgressReporter(reports.append, rec, min_interval_s=0.0)
    shared = client.submit(pass_context, context, pure=False)
    if topic:
        subscribe_progress(client, topic, reporter)
    sub = ChunkSubmitter(client, run_chunk, spec, shared, rec, os.urandom(4).hex(),
                         progress_run=topic)
    t0 = time.perf_counter()
    futs = [sub.submit(i, priority=-i) for i in range(rec.n_chunks)]
    while not all(f.done() for f in futs):
        reporter.flush()
        time.sleep(0.05)
    wait(futs)
    dt = time.perf_counter() - t0
    if topic:
        unsubscribe_progress(client, topic)
    table = pd.concat([f.result() for f in futs], ignore_index=True)
    return dt, table, len(reports)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--chunk-size", type=int, default=256)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    spec = spec_from_preset("vsm", n_realisations=args.n, chunk_size=args.chunk_size, seed=1,
                            simulation={"t_end": args.t_end})
    context = prepare(spec)

    with tempfile.TemporaryDirectory() as tmp, Store.open(tmp) as store, \
            connect(ClusterSettings(workers=args.workers)) as client:
        client.wait_for_workers(args.workers)
        rec = submit_campaign(store, spec, code_version="bench")
        run_once(client, spec, context, rec, None)  # warm-up: workers import and compile
        ratios, base_rates, prog_rates = [], [], []
        for r in range(args.rounds):
            if r % 2 == 0:  # ABBA: neither arm always runs first
                base_s, base, _ = run_once(client, spec, context, rec, None)
                prog_s, prog, n_reports = run_once(client, spec, context, rec, f"bench-{r}")
            else:
                prog_s, prog, n_reports = run_once(client, spec, context, rec, f"bench-{r}")
                base_s, base, _ = run_once(client, spec, context, rec, None)
            cols = [c for c in base.columns if c != "wall_time_s"]
            pd.testing.assert_frame_equal(base[cols], prog[cols], check_exact=True)
            ratio = (args.n / prog_s) / (args.n / base_s)
            ratios.append(ratio)
            base_rates.append(args.n / base_s)
            prog_rates.append(args.n / prog_s)
            print(f"round {r + 1}: baseline {args.n / base_s:7.1f} real/s, with progress "
                  f"{args.n / prog_s:7.1f} real/s, ratio {ratio:.3f}; {n_reports} progress "
                  f"reports during {prog_s:.1f} s ({args.n // args.chunk_size} chunks)")
        print(f"throughput ratio progress/baseline: mean {sum(ratios) / len(ratios):.3f}; "
              f"best of each arm {max(prog_rates):.1f} / {max(base_rates):.1f} real/s = "
              f"{max(prog_rates) / max(base_rates):.3f}")
    idx = list(range(min(args.chunk_size, args.n)))
    steps = round(args.t_end / spec.simulation.dt)
    run_chunk(spec, context, idx[:4])
    plain, observed = [], []
    for _ in range(args.rounds):  # alternated; the fastest of each (least disturbed)
        t0 = time.perf_counter()
        run_chunk(spec, context, idx)
        plain.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        run_chunk(spec, context, idx, on_progress=ChunkProgress("in-process", 0))
        observed.append(time.perf_counter() - t0)
    print(f"in-process chunk of {len(idx)}: best {min(plain):.2f} s plain, {min(observed):.2f} s "
          f"observed, ratio (throughput) {min(plain) / min(observed):.3f}")

    # the cost per time step of the observer and the worker-side reporter (distributed imported)
    import timeit

    import numpy as np

    from simcore.run import ProgressObserver

    report = ChunkProgress("micro", 0)
    report(0.0)  # imports distributed once
    obs = ProgressObserver(args.t_end, report)
    alive = np.ones(len(idx), bool)
    k = 20000
    t = [0.0]

    def step() -> None:
        t[0] += args.t_end / k
        obs.step(t[0], t[0], None, None, None, alive)

    per = timeit.timeit(step, number=k) / k
    print(f"observer + ChunkProgress per time step (B={len(idx)}): {per * 1e6:.2f} us; "
          f"a time step of the chunk above: {min(plain) / steps * 1e6:.0f} us "
          f"({per / (min(plain) / steps):.2%})")


if __name__ == "__main__":
    main()
