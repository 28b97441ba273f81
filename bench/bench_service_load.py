"""Benchmark: latency of the campaign service under concurrent reads while a campaign runs.

Starts ``gsc serve`` as a subprocess (an embedded ``LocalCluster`` of ``--workers`` processes,
SQLite and Parquet in a temporary folder, one API key), submits a ``vsm`` campaign of ``--n``
realisations (chunks of ``--chunk-size``, t_f = ``--t-end`` s), waits until it is running with
some chunks done, then fires ``--rounds`` bursts of ``--concurrency`` simultaneous requests,
half ``GET /campaigns/{id}`` (status) and half ``GET /campaigns/{id}/summary``, over separate
connections (httpx, asyncio). A warm-up burst of the same size comes first and is not counted.

Prints, per kind and overall: the number of requests, how many got 200, and the latency
percentiles p50 / p90 / p99 / max in ms (wall time from send to full body), plus the campaign's
progress before and after the load (it must keep running) and its realisations/s.

    python bench/bench_service_load.py [--concurrency 50] [--rounds 4] [--workers 2]
                                       [--n 20000] [--chunk-size 200] [--t-end 5] [--port 18701]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KEY = "bench-key-0123456789abcdef"
AUTH = {"Authorization": f"Bearer {KEY}"}


def start_service(port: int, data: Path, workers: int, log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1", "--port",
             str(port), "--data-dir", str(data), "--workers", str(workers), "--api-key", KEY],
            stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, env=env, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"service exited:\n{log.read_text()}")
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=2).status_code == 200:
                return proc
        time.sleep(0.3)
    raise TimeoutError(f"service not healthy:\n{log.read_text()}")


async def one(client: httpx.AsyncClient, url: str) -> tuple[float, int]:
    t0 = time.perf_counter()
    r = await client.get(url, headers=AUTH)
    await r.aread()
    return time.perf_counter() - t0, r.status_code


async def burst(base: str, cid: str, n: int) -> list[tuple[str, float, int]]:
    """``n`` simultaneous requests, each on its own connection."""
    kinds = ["status" if i % 2 == 0 else "summary" for i in range(n)]
    urls = {"status": f"{base}/campaigns/{cid}", "summary": f"{base}/campaigns/{cid}/summary"}
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=0)
    async with httpx.AsyncClient(timeout=120, limits=limits) as client:
        out = await asyncio.gather(*(one(client, urls[k]) for k in kinds))
    return [(k, dt, code) for k, (dt, code) in zip(kinds, out, strict=True)]


def report(rows: list[tuple[str, float, int]]) -> None:
    print(f"{'kind':8s} {'n':>5s} {'200':>5s} {'p50 ms':>8s} {'p90 ms':>8s} {'p99 ms':>8s} "
          f"{'max ms':>8s}")
    for kind in ("status", "summary", "all"):
        sel = [r for r in rows if kind == "all" or r[0] == kind]
        ms = np.array([r[1] for r in sel]) * 1000
        ok = sum(r[2] == 200 for r in sel)
        p50, p90, p99 = np.percentile(ms, [50, 90, 99])
        print(f"{kind:8s} {len(sel):5d} {ok:5d} {p50:8.1f} {p90:8.1f} {p99:8.1f} {ms.max():8.1f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--concurrency", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--chunk-size", type=int, default=200)
    ap.add_argument("--t-end", type=float, default=5.0)
    ap.add_argument("--port", type=int, default=18701)
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="gsc-bench-service-"))
    base = f"http://127.0.0.1:{args.port}/api/v1"
    t0 = time.perf_counter()
    proc = start_service(args.port, tmp / "data", args.workers, tmp / "service.log")
    print(f"service up in {time.perf_counter() - t0:.1f} s ({args.workers} workers)")
    try:
        body = {"preset": "vsm", "name": "load-bench", "n_realisations": args.n,
                "chunk_size": args.chunk_size, "seed": 1, "simulation": {"t_end": args.t_end}}
        cid = httpx.post(f"{base}/campaigns", json=body, headers=AUTH, timeout=30).json()["id"]
        while True:
            state = httpx.get(f"{base}/campaigns/{cid}", headers=AUTH, timeout=30).json()
            if state["counts"]["done"] >= 2 * args.chunk_size or state["state"] not in (
                    "queued", "running"):
                break
            time.sleep(0.2)
        print(f"campaign {cid}: {state['state']}, {state['counts']['done']}/{args.n} done "
              "before the load")
        asyncio.run(burst(base, cid, args.concurrency))  # warm-up, not counted
        rows: list = []
        t1 = time.perf_counter()
        for _ in range(args.rounds):
            rows += asyncio.run(burst(base, cid, args.concurrency))
        wall = time.perf_counter() - t1
        after = httpx.get(f"{base}/campaigns/{cid}", headers=AUTH, timeout=30).json()
        print(f"{args.rounds} bursts of {args.concurrency} concurrent requests in {wall:.1f} s "
              f"({len(rows) / wall:.0f} requests/s)")
        report(rows)
        print(f"campaign after the load: {after['state']}, {after['counts']['done']}/{args.n} "
              f"done, {after['realisations_per_s'] or 0:.0f} realisations/s")
        failed = sum(r[2] != 200 for r in rows)
        httpx.post(f"{base}/campaigns/{cid}/cancel", headers=AUTH, timeout=30)
        return 1 if failed else 0
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
