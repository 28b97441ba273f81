"""The parts of a campaign run (campaigns.loop), each alone: the result sink on a real store
(SQLite + Parquet), the cancel check, the progress reporter, the submitter and the workers'
progress events on a real one-worker LocalCluster, the workers' sys.path; and the progress of a
one-chunk campaign end to end."""

from __future__ import annotations

import os
import sys
import threading
import time

import numpy as np
import pandas as pd
import pytest
from distributed import LocalCluster

from campaigns.chunk import prepare, run_chunk
from campaigns.chunk_progress import PROGRESS_TOPIC, ChunkProgress
from campaigns.loop import (
    MAX_RESUBMITS,
    TASK_RETRIES,
    Aborted,
    CancelCheck,
    ChunkSubmitter,
    Detached,
    ProgressReporter,
    ResultSink,
    fetch_result,
    subscribe_progress,
    unsubscribe_progress,
)
from campaigns.orchestrate import ClusterSettings, connect, run_campaign, submit_campaign
from campaigns.spec import spec_from_preset
from storage import Store

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
FAST = {"simulation": {"t_end": 1.5, "dt": 0.02}, "criteria": {"window_s": 0.5},
        "contingency": [{"type": "load_step", "time": 0.5}]}


def small_spec(n: int = 8, chunk: int = 4, **kw):
    return spec_from_preset("vsm", n_realisations=n, chunk_size=chunk, seed=5, **{**FAST, **kw})


@pytest.fixture(scope="module")
def client():
    with connect(ClusterSettings(workers=1)) as c:
        c.wait_for_workers(1)
        yield c


@pytest.fixture
def store(tmp_path):
    with Store.open(tmp_path / "data") as s:
        yield s


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


# ---------------------------------------------------------------- the result sink
def test_result_sink_writes_parquet_then_the_record(store):
    spec = small_spec()
    rec = submit_campaign(store, spec, code_version="test")
    store.set_state(rec.id, "running")
    store.mark_chunk_running(rec.id, 0)
    df = run_chunk(spec, prepare(spec), list(rec.chunk_range(0)))
    sink = ResultSink(store, rec.id)
    after = sink.chunk_done(0, df)
    stored = store.read_results(rec.id)
    assert len(stored) == 4 and sorted(stored["index"]) == [0, 1, 2, 3]
    stable = int(df["stable"].sum())
    failed = int((df["sim_ok"] == False).sum())  # noqa: E712
    assert (after.done, after.stable, after.failed, after.unstable) == (
        4, stable, failed, 4 - stable - failed)
    assert after.chunks_done == 1 and sink.rows == 4
    chunk0 = store.get_chunks(rec.id)[0]
    assert chunk0.state == "done" and chunk0.wall_s == pytest.approx(float(df["wall_time_s"].sum()))
    store.mark_chunk_running(rec.id, 1)
    after = sink.chunk_failed(1, "RuntimeError('boom')")
    chunk = {c.index: c for c in store.get_chunks(rec.id)}[1]
    assert chunk.state == "failed" and chunk.attempts == TASK_RETRIES + 1
    assert "boom" in chunk.error and after.chunks_failed == 1 and sink.rows == 4


# ---------------------------------------------------------------- the cancel check
def test_cancel_check_reads_the_event_and_the_database(store):
    rec = submit_campaign(store, small_spec(), code_version="test")
    store.set_state(rec.id, "running")
    event = threading.Event()
    clock = Clock()
    check = CancelCheck(store, rec.id, event, poll_s=0.5, clock=clock)
    assert not check.requested() and not check.due()
    event.set()
    assert check.requested()
    event.clear()
    store.request_cancel(rec.id)  # another process asks through the database
    assert not check.due()  # read at most every poll_s
    clock.t += 0.6
    assert check.due()
    assert check.requested()


# ---------------------------------------------------------------- the progress reporter
def test_progress_reporter_counts_stored_and_in_flight_realisations(store):
    spec = small_spec(n=8, chunk=4)
    rec = submit_campaign(store, spec, code_version="test")
    seen, clock = [], Clock()
    rep = ProgressReporter(seen.append, rec, clock=clock, min_interval_s=0.5)
    rep.flush()
    assert seen == []  # nothing changed
    rep.running(0, 2)
    rep.running(1, 3)
    rep.running(1, 1)  # a late, smaller count is ignored
    clock.t += 1.0
    rep.flush()
    assert len(seen) == 1
    p = seen[0]
    assert (p.done, p.simulated, p.total) == (0, 5, 8)
    assert p.rate == pytest.approx(5.0) and p.eta_s == pytest.approx(3 / 5.0)
    rep.running(0, 3)
    clock.t += 0.1
    rep.flush()  # newer than min_interval_s: not yet
    assert len(seen) == 1
    clock.t += 0.5
    rep.flush()
    assert seen[-1].simulated == 6
    # chunk 0 lands: its record replaces its in-flight count
    store.set_state(rec.id, "running")
    store.mark_chunk_running(rec.id, 0)
    df = run_chunk(spec, prepare(spec), list(rec.chunk_range(0)))
    after = ResultSink(store, rec.id).chunk_done(0, df)
    rep.stored(0, after)
    p = seen[-1]
    assert (p.done, p.simulated, p.stable) == (4, 7, after.stable)
    rep.ended(1)  # lost: no longer in flight
    assert rep.current().simulated == 4


def test_progress_reporter_without_callback_only_counts(store):
    rec = submit_campaign(store, small_spec(), code_version="test")
    rep = ProgressReporter(None, rec)
    rep.running(0, 4)
    rep.flush()
    assert rep.current().simulated == 4


# ---------------------------------------------------------------- the workers' side
def task_echo(spec, shared, indices, **kwargs):
    """A stand-in for run_chunk: what it was called with."""
    return {"indices": list(indices), "shared": shared, "kwargs": sorted(kwargs),
            "on_progress": kwargs.get("on_progress")}


def task_sleep(spec, shared, indices, **kwargs):
    # long enough to be running when the tests cancel it or stop waiting for it (at once);
    # a cancelled task still holds the only worker thread until it returns
    time.sleep(3)


def test_submitter_keys_priorities_resubmits_and_cancel(client, store):
    spec = small_spec(n=12, chunk=4)
    rec = submit_campaign(store, spec, code_version="test")
    shared = client.submit(lambda: "context", pure=False)
    sub = ChunkSubmitter(client, task_echo, spec, shared, rec, "run1", progress_run="run-x")
    fut = sub.submit(1, priority=-1)
    out = fut.result(timeout=60)
    assert out["indices"] == [4, 5, 6, 7] and out["shared"] == "context"
    assert out["kwargs"] == ["on_progress"] and isinstance(out["on_progress"], ChunkProgress)
    assert (out["on_progress"].run, out["on_progress"].index) == ("run-x", 1)
    assert fut.key == f"chunk-{rec.id[:8]}-1-run1-0" and sub.pop(fut) == 1
    keys = []
    for _ in range(MAX_RESUBMITS):
        again = sub.resubmit(1)
        keys.append(again.key)
        assert sub.pop(again) == 1
    assert keys == [f"chunk-{rec.id[:8]}-1-run1-{k}" for k in range(1, MAX_RESUBMITS + 1)]
    assert sub.resubmit(1) is None  # given up
    plain = ChunkSubmitter(client, task_echo, spec, shared, rec, "run2")
    assert plain.submit(0).result(timeout=60)["kwargs"] == []  # no run tag: no progress
    slow = ChunkSubmitter(client, task_sleep, spec, shared, rec, "run3")
    f = slow.submit(2)
    slow.cancel_all()
    deadline = time.monotonic() + 30
    while f.status != "cancelled":
        assert time.monotonic() < deadline, f.status
        time.sleep(0.05)


def test_fetch_result_asks_stop_and_the_watchdog(client, store):
    spec = small_spec()
    rec = submit_campaign(store, spec, code_version="test")
    sub = ChunkSubmitter(client, task_sleep, spec, None, rec, "run4")
    fut = sub.submit(0)
    stop = threading.Event()
    stop.set()
    with pytest.raises(Detached):
        fetch_result(fut, stop)

    class Reason:  # the watchdog's interface: check() -> reason or None
        def check(self):
            return "no workers for 1 s"

    with pytest.raises(Aborted, match="no workers"):
        fetch_result(fut, None, Reason())
    sub.cancel_all()
    assert fetch_result(client.submit(lambda: 42, pure=False)) == 42


def send_progress(run: str, values: list[float], interval: float) -> None:
    report = ChunkProgress(run, 3, min_interval_s=interval)
    for v in values:
        report(v)


def events_of(client, run: str) -> list[dict]:
    return [m for _, m in client.get_events(PROGRESS_TOPIC) if m.get("run") == run]


def test_chunk_progress_publishes_dask_events(client):
    client.submit(send_progress, "r-all", [0.5, 1.7, 1.9, 3.2], 0.0, pure=False).result()
    msgs = [{k: m[k] for k in ("chunk", "simulated")} for m in events_of(client, "r-all")]
    # whole realisations only, each count once
    assert msgs == [{"chunk": 3, "simulated": 0}, {"chunk": 3, "simulated": 1},
                    {"chunk": 3, "simulated": 3}]
    client.submit(send_progress, "r-slow", [1, 2, 3], 60.0, pure=False).result()
    assert [m["simulated"] for m in events_of(client, "r-slow")] == [1]
    send_progress("r-here", [1, 2], 0.0)  # outside a worker: nobody listens, no error


def test_subscribed_reporters_get_their_runs_events(client, store):
    rec = submit_campaign(store, small_spec(), code_version="test")
    mine, other = ProgressReporter(None, rec), ProgressReporter(None, rec)
    subscribe_progress(client, "r-mine", mine)
    subscribe_progress(client, "r-other", other)  # one subscription serves both
    client.submit(send_progress, "r-mine", [2, 5], 0.0, pure=False).result()
    deadline = time.monotonic() + 30
    while mine.current().simulated < 5:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert other.current().simulated == 0
    unsubscribe_progress(client, "r-mine")
    client.submit(send_progress, "r-mine", [7], 0.0, pure=False).result()
    client.submit(send_progress, "r-other", [1], 0.0, pure=False).result()
    while other.current().simulated < 1:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert mine.current().simulated == 5  # no longer fed
    unsubscribe_progress(client, "r-other")


def test_run_chunk_reports_while_it_runs_and_results_do_not_change():
    spec = small_spec(n=16, chunk=16)
    ctx = prepare(spec)
    seen: list[float] = []
    with_progress = run_chunk(spec, ctx, range(16), on_progress=seen.append)
    plain = run_chunk(spec, ctx, range(16))
    cols = [c for c in plain.columns if c != "wall_time_s"]
    pd.testing.assert_frame_equal(with_progress[cols], plain[cols], check_exact=True)
    assert seen[0] == 0.0 and seen[-1] == pytest.approx(16.0)
    assert np.all(np.diff(seen) >= -1e-12)  # never backwards
    assert len(set(np.floor(seen))) > 8  # moves through the run, not only at its end


def test_scratch_folder_is_off_the_workers_path(client, tmp_path):
    def look(dask_worker):
        scratch = dask_worker.local_directory
        probe = os.path.join(scratch, "gsc_scratch_probe")
        os.makedirs(probe, exist_ok=True)
        with open(os.path.join(probe, "__init__.py"), "w") as f:
            f.write("")
        try:
            import gsc_scratch_probe  # noqa: F401
            importable = True
        except ImportError:
            importable = False
        return {"on_path": scratch in sys.path, "importable": importable,
                "spill": os.path.isdir(os.path.join(scratch, "storage"))}

    for info in client.run(look).values():
        assert info["spill"]  # dask's spill folder named storage is there ...
        assert not info["on_path"] and not info["importable"]  # ... and never imported
    # a cluster reached by address (and a worker that joins later) gets it too
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                           dashboard_address=None, host="127.0.0.1")
    try:
        with connect(ClusterSettings(scheduler=cluster.scheduler_address)) as remote:
            cluster.scale(2)
            remote.wait_for_workers(2, timeout=60)
            infos = list(remote.run(look).values())
            assert len(infos) == 2
            assert all(not i["on_path"] and not i["importable"] for i in infos)
    finally:
        cluster.close()


# ---------------------------------------------------------------- end to end
def test_one_chunk_campaign_progress_moves_before_it_ends(client, store):
    n = 384
    # no eigen screening: every realisation integrates (screened ones count whole at once), and
    # a chunk long enough (384 x 20 s, about 2 s on an idle core, more under load) that several
    # throttled progress events (one per 0.25 s, reports one per 0.5 s) land while it runs
    spec = spec_from_preset("vsm", n_realisations=n, chunk_size=n, seed=2,
                            simulation={"t_end": 20.0, "screen_eigen": False},
                            criteria={"window_s": 0.5})
    rec = submit_campaign(store, spec, code_version="test")
    seen = []
    end = run_campaign(store, rec.id, client, progress=seen.append)
    assert end.state == "completed" and end.done == n and end.n_chunks == 1
    before = [p.simulated for p in seen if p.done == 0]
    assert len(set(before)) > 2, [p.simulated for p in seen]
    assert before == sorted(before) and all(0 <= v < n for v in before)
    assert seen[-1].done == seen[-1].simulated == n and seen[-1].eta_s == 0
    assert all(p.eta_s is None or p.eta_s >= 0 for p in seen)
