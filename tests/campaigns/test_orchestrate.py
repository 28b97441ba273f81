"""campaigns.orchestrate on an embedded LocalCluster: run, determinism, cancel/resume, failures.

Real components throughout: a dask LocalCluster of worker processes, SQLite and Parquet files
under ``tmp_path``. The campaigns are small (64 realisations, t_end = 3 s) to run in seconds.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import campaigns.chunk as chunk
from campaigns.chunk import run_chunk
from campaigns.orchestrate import ClusterSettings, connect, run_campaign, submit_campaign
from campaigns.spec import spec_from_preset
from storage import Store

N = 64
SHORT = {"t_end": 3.0}  # s: keeps the tests fast
LOOSE = {"eps_rho": 1e-3, "eps_omega": 1e-3}  # some settle within 3 s: stable rows occur
VERDICT = [
    "stable",
    "paper_stable",
    "failure_reason",
    "eig_stable",
    "eig_fast_ok",
    "sim_ok",
    "cf_settled",
    "limits_ok",
    "simulated",
]
NUMBERS = [
    "max_real_eig",
    "fastest_decay",
    "fastest_oscillation",
    "mu_t_rho",
    "mu_t_omega",
    "mu_s_omega",
    "mu_s_v",
    "mu_ts",
    "final_frequency",
    "frequency_nadir",
    "max_rocof_hz_s",
    "min_voltage",
]
# compared bitwise (the numeric and bool columns of assert_same_verdicts)
EXACT = [
    "index",
    "sign",
    "stable",
    "paper_stable",
    "eig_stable",
    "eig_fast_ok",
    "simulated",
]
FAIL_LOG_ENV = "GSC_TEST_FAIL_LOG"  # where failing_run_chunk notes each failed attempt
FAILING_START = 16  # failing_run_chunk raises for the chunk that starts at this index

# the scheduler's HTTP server (not the dashboard) wants port 8787; any free port does
pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")


def make_spec(chunk_size: int = 16, n: int = N):
    return spec_from_preset(
        "vsm", n_realisations=n, seed=3, chunk_size=chunk_size, simulation=SHORT, criteria=LOOSE
    )


def failing_run_chunk(spec, context, indices, **kwargs):
    """run_chunk, except that the chunk starting at FAILING_START raises (every attempt).

    Module level, so the workers import it by reference; the log file's path comes from the
    environment the workers were started with."""
    if int(indices[0]) == FAILING_START:
        with open(os.environ[FAIL_LOG_ENV], "a") as f:
            f.write(f"{os.getpid()}\n")
        raise RuntimeError(f"injected failure of chunk at {FAILING_START}")
    return run_chunk(spec, context, indices, **kwargs)


@pytest.fixture(scope="module")
def fail_log(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("faillog") / "attempts.txt"


@pytest.fixture(scope="module")
def client(fail_log):
    """One embedded 2-worker cluster for the module (the env var is set before it starts, so
    the worker processes inherit it)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(FAIL_LOG_ENV, str(fail_log))
        with connect(ClusterSettings(workers=2)) as c:
            c.wait_for_workers(2)
            yield c


def stored_reports(seen: list, start: tuple[int, int] = (0, 0)) -> list:
    """The progress reports sent when a chunk landed (stored or failed): the others report
    the chunks in flight and leave ``done`` and ``chunks_failed`` as they were."""
    out, last = [], start
    for p in seen:
        if (p.done, p.chunks_failed) != last:
            out.append(p)
            last = (p.done, p.chunks_failed)
    return out


def run(tmp_path: Path, name: str, spec, client, **kwargs):
    store = Store.open(tmp_path / name)
    rec = submit_campaign(store, spec, code_version="test")
    return store, run_campaign(store, rec.id, client, **kwargs)


def sorted_table(df: pd.DataFrame) -> pd.DataFrame:
    return df.sort_values("index", kind="stable").reset_index(drop=True)


def assert_same_verdicts(a: pd.DataFrame, b: pd.DataFrame, draw_columns) -> None:
    """Verdict, sign and draw columns identical (bitwise for the numeric and bool ones)."""
    a, b = sorted_table(a), sorted_table(b)
    np.testing.assert_array_equal(a["index"], b["index"])
    for col in [*EXACT, *draw_columns]:
        x, y = a[col].to_numpy(), b[col].to_numpy()
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), col
    pd.testing.assert_frame_equal(a[VERDICT], b[VERDICT], check_exact=True)


@pytest.fixture(scope="module")
def reference(client, tmp_path_factory):
    """The uninterrupted 2-worker, chunk-16 run of make_spec(): (record, table, progress)."""
    seen = []
    store, rec = run(
        tmp_path_factory.mktemp("ref"), "ref", make_spec(16), client, progress=seen.append
    )
    return rec, store.read_results(rec.id), seen


def test_campaign_runs_to_completed(reference):
    rec, df, seen = reference
    assert rec.state == "completed" and rec.error is None
    assert len(df) == N and df["index"].is_unique and set(df["index"]) == set(range(N))
    assert (rec.done, rec.chunks_done, rec.chunks_failed) == (N, 4, 0)
    failed = int((df["sim_ok"] == False).sum())  # noqa: E712 (nullable: NA is not failed)
    stable = int(df["stable"].sum())
    assert (rec.stable, rec.failed, rec.unstable) == (stable, failed, N - stable - failed)
    assert rec.stable > 0 and rec.unstable > 0  # LOOSE criteria: both verdicts occur
    # one progress report per chunk, done increasing to the total; between them, the chunks in
    # flight move ``simulated``
    assert [p.simulated for p in seen] == sorted(p.simulated for p in seen)
    assert all(p.done <= p.simulated <= N for p in seen)
    seen = stored_reports(seen)
    assert len(seen) == 4
    dones = [p.done for p in seen]
    assert dones == sorted(dones) and len(set(dones)) == 4 and dones[-1] == N
    assert all(p.total == N and p.chunks_failed == 0 and p.rate > 0 for p in seen)
    assert seen[-1].eta_s == 0 and (seen[-1].stable, seen[-1].failed) == (rec.stable, rec.failed)


def test_cancel_keeps_finished_chunks_and_resume_completes(reference, client, tmp_path):
    _, ref, _ = reference
    cancel = threading.Event()
    store, rec = run(
        tmp_path, "cancel", make_spec(16), client, progress=lambda p: p.done and cancel.set(),
        cancel=cancel
    )
    assert rec.state == "cancelled"
    assert (rec.chunks_done, rec.done) == (1, 16)  # the loop stops after the first chunk
    assert len(store.pending_chunks(rec.id)) == 3
    partial = store.read_results(rec.id)
    assert len(partial) == 16 and partial["index"].is_unique

    seen = []
    rec = run_campaign(store, rec.id, client, progress=seen.append)  # resume
    assert rec.state == "completed" and (rec.done, rec.chunks_done) == (N, 4)
    # only the missing chunks ran
    assert [p.done for p in stored_reports(seen, start=(16, 0))] == [32, 48, 64]
    df = store.read_results(rec.id)
    assert len(df) == N and df["index"].is_unique
    assert_same_verdicts(ref, df, make_spec().draw_columns)
    a, b = sorted_table(ref), sorted_table(df)
    for col in NUMBERS:
        np.testing.assert_allclose(a[col], b[col], rtol=1e-9, atol=0, equal_nan=True, err_msg=col)


def test_cancel_requested_through_the_database(client, tmp_path):
    """Another process's ``request_cancel`` (state ``cancelling``) stops the run too."""
    store = Store.open(tmp_path / "db-cancel")
    rec = submit_campaign(store, make_spec(16), code_version="test")
    rec = run_campaign(store, rec.id, client,
                       progress=lambda p: p.done and store.request_cancel(rec.id))
    assert rec.state == "cancelled" and (rec.chunks_done, rec.done) == (1, 16)
    assert len(store.read_results(rec.id)) == 16


def test_chunk_that_raises_is_retried_then_recorded_failed(client, fail_log, tmp_path, monkeypatch):
    monkeypatch.setattr(chunk, "run_chunk", failing_run_chunk)  # what orchestrate submits
    seen = []
    store, rec = run(tmp_path, "fail", make_spec(16), client, progress=seen.append)
    assert rec.state == "completed"
    assert (rec.chunks_done, rec.chunks_failed, rec.done) == (3, 1, N - 16)
    chunks = {c.index: c for c in store.get_chunks(rec.id)}
    bad = chunks[FAILING_START // 16]
    assert bad.state == "failed" and bad.attempts == 2
    assert "injected failure" in bad.error
    assert all(c.state == "done" for i, c in chunks.items() if i != bad.index)
    assert len(fail_log.read_text().splitlines()) == 2  # first try and dask's one retry
    df = store.read_results(rec.id)
    assert len(df) == N - 16 and not df["index"].between(16, 31).any()
    assert seen[-1].chunks_failed == 1 and len(stored_reports(seen)) == 4
    # given up on: a resume has nothing left to run
    assert store.pending_chunks(rec.id) == []


def test_table_does_not_depend_on_chunk_size_or_workers(reference, client, tmp_path):
    """The last test on the shared cluster: it shrinks it to one worker."""
    _, ref, _ = reference
    spec = make_spec(48)  # two chunks of 48 and 16 realisations
    store, rec = run(tmp_path, "c48", spec, client)
    assert rec.state == "completed" and rec.n_chunks == 2
    assert_same_verdicts(ref, store.read_results(rec.id), spec.draw_columns)

    client.cluster.scale(1)  # the LocalCluster closes one of its two workers
    wait_for(lambda: len(client.scheduler_info()["workers"]) == 1)
    store1, rec1 = run(tmp_path, "w1", make_spec(16), client)
    assert rec1.state == "completed" and rec1.n_chunks == 4
    assert len(client.scheduler_info()["workers"]) == 1
    assert_same_verdicts(ref, store1.read_results(rec1.id), spec.draw_columns)


def wait_for(condition, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError("condition not met in time")
        time.sleep(0.1)


def test_campaign_survives_losing_its_only_worker(tmp_path):
    """The only worker dies (SIGKILL; its nanny restarts it): the scattered context is gone
    with it, yet the campaign should still finish."""
    with connect(ClusterSettings(workers=1)) as one:
        killed = []

        def kill_worker(progress) -> None:
            if not killed:
                killed.extend(one.run(os.getpid).values())
                os.kill(killed[0], signal.SIGKILL)

        _, rec = run(tmp_path, "lost", make_spec(8), one, progress=kill_worker)
    assert killed
    assert rec.state == "completed" and (rec.done, rec.chunks_failed) == (N, 0)
