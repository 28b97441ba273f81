"""Crash safety: the service (``gsc serve`` as a subprocess) on a real dask scheduler and two
workers (subprocesses on loopback) is SIGKILLed in the middle of a 1,000-realisation campaign
and started again. The campaign completes with exactly 1,000 distinct rows, and the chunks that
were done before the kill were not run again (their records and files are untouched).
"""

from __future__ import annotations

import signal
import time

import httpx
import pytest

from storage import Store
from storage.parquet import chunk_path
from tests.service.procs import free_port, kill_group, start_cluster, start_service

N = 1000
CHUNK = 50
# short, coarse runs (the event at 0.5 s, t_end = 1.5 s, dt = 0.02 s): the test is about
# bookkeeping, not dynamics
FAST = {"simulation": {"t_end": 1.5, "dt": 0.02}, "criteria": {"window_s": 0.5},
        "contingency": [{"type": "load_step", "time": 0.5}]}
KEY = "crash-test-key-0123456789"
AUTH = {"Authorization": f"Bearer {KEY}"}


@pytest.fixture
def procs():
    started: list = []
    yield started
    for proc in reversed(started):
        kill_group(proc)


def test_sigkilled_service_resumes_the_campaign_on_restart(tmp_path, procs):
    address = start_cluster(tmp_path, procs, n_workers=2)
    data = tmp_path / "data"
    port = free_port()
    base = f"http://127.0.0.1:{port}/api/v1"
    service = start_service(tmp_path, procs, port=port, data_dir=data, scheduler=address,
                            api_key=KEY)
    body = {"preset": "vsm", "name": "crash", "n_realisations": N, "chunk_size": CHUNK,
            "seed": 11, **FAST}
    r = httpx.post(f"{base}/campaigns", json=body, headers=AUTH, timeout=30)
    assert r.status_code == 202, r.text
    cid = r.json()["id"]

    deadline = time.monotonic() + 60
    while True:  # kill as soon as some chunks are done
        state = httpx.get(f"{base}/campaigns/{cid}", headers=AUTH, timeout=10).json()
        if state["counts"]["done"] >= CHUNK:
            break
        assert time.monotonic() < deadline, state
        time.sleep(0.02)
    kill_group(service, signal.SIGKILL)
    assert service.returncode == -signal.SIGKILL

    with Store.open(data) as store:
        before = store.get_campaign(cid)
        done_before = {c.index: c for c in store.get_chunks(cid) if c.state == "done"}
        mtimes = {i: chunk_path(data, cid, i).stat().st_mtime_ns for i in done_before}
    assert before.state == "running" and 0 < before.done < N, before  # killed mid-run
    assert len(done_before) == before.chunks_done

    start_service(tmp_path, procs, port=port, data_dir=data, scheduler=address, api_key=KEY)
    deadline = time.monotonic() + 90
    while True:
        state = httpx.get(f"{base}/campaigns/{cid}", headers=AUTH, timeout=10).json()
        if state["state"] not in ("running", "queued"):
            break
        assert time.monotonic() < deadline, state
        time.sleep(0.2)
    assert state["state"] == "completed", state
    assert state["counts"]["done"] == N and state["chunks"]["failed"] == 0

    csv = httpx.get(f"{base}/campaigns/{cid}/results", params={"format": "csv"},
                    headers=AUTH, timeout=30)
    rows = [line.split(",", 1)[0] for line in csv.text.strip().splitlines()[1:]]
    assert len(rows) == N and len(set(rows)) == N and set(map(int, rows)) == set(range(N))
    with Store.open(data) as store:
        after = {c.index: c for c in store.get_chunks(cid)}
    for i, chunk in done_before.items():  # not run again
        assert after[i].finished_at == chunk.finished_at
        assert chunk_path(data, cid, i).stat().st_mtime_ns == mtimes[i]
