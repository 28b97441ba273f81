"""storage.repository.Store: campaign and chunk lifecycle on a real SQLite file and Parquet."""

from __future__ import annotations

import itertools
import subprocess
import sys
import textwrap
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from storage import (
    CAMPAIGN_STATES,
    TRANSITIONS,
    CampaignBusyError,
    CampaignRecord,
    InvalidCampaignIdError,
    InvalidTransition,
    NotFound,
    Store,
)
from storage import repository as repo

ROOT = Path(__file__).resolve().parents[2]
SPEC = '{\n  "grid": "wscc9",   "n": 10,\n  "note": "verbatim, ünïcode"\n}\n'


@pytest.fixture
def store(tmp_path):
    with Store.open(tmp_path / "data") as s:
        yield s


@pytest.fixture
def clock(monkeypatch):
    """A controllable UTC clock for the repository's timestamps."""
    now = [datetime(2025, 1, 1, 12, 0, tzinfo=UTC)]
    monkeypatch.setattr(repo, "_now", lambda: now[0])

    def advance(seconds: float) -> datetime:
        now[0] += timedelta(seconds=seconds)
        return now[0]

    return advance


def new(store: Store, *, name: str = "vsm", total: int = 10, chunk_size: int = 4):
    return store.create_campaign(
        name=name,
        spec_json=SPEC,
        spec_hash="sha256:abc",
        code_version="0.1.0",
        total=total,
        chunk_size=chunk_size,
    )


def record(store: Store, c: CampaignRecord, index: int, *, unstable: int = 1, failed: int = 0):
    n = len(c.chunk_range(index))
    return store.record_chunk(
        c.id,
        index,
        rows=n,
        stable=n - unstable - failed,
        unstable=unstable,
        failed=failed,
        wall_s=0.25,
    )


def results_df(c: CampaignRecord, index: int) -> pd.DataFrame:
    idx = np.array(c.chunk_range(index))
    return pd.DataFrame(
        {
            "index": idx,
            "K11": idx * 0.5,
            "stable": pd.array([None if i == 0 else bool(i % 2) for i in idx], dtype="boolean"),
        }
    )


def force_state(store: Store, cid: str, state: str) -> None:
    with store.engine.begin() as conn:
        conn.exec_driver_sql("UPDATE campaigns SET state = ? WHERE id = ?", (state, cid))


# --- creation and reading -------------------------------------------------------------------


def test_create_campaign(store):
    c = new(store, total=10, chunk_size=4)
    assert c.state == "queued"
    assert len(c.id) == 32 and int(c.id, 16) >= 0
    assert c.spec_json == SPEC  # verbatim
    assert (c.total, c.chunk_size, c.n_chunks) == (10, 4, 3)
    assert (c.done, c.stable, c.unstable, c.failed, c.chunks_done, c.chunks_failed) == (0,) * 6
    assert c.created_at.tzinfo is UTC
    assert c.started_at is c.finished_at is c.error is None
    chunks = store.get_chunks(c.id)
    assert [(k.index, k.state, k.attempts) for k in chunks] == [(i, "pending", 0) for i in range(3)]
    assert store.pending_chunks(c.id) == [0, 1, 2]
    assert [c.chunk_range(i) for i in range(3)] == [range(0, 4), range(4, 8), range(8, 10)]
    assert store.get_campaign(c.id) == c


@pytest.mark.parametrize(("total", "chunk_size", "n_chunks"), [(1, 1, 1), (8, 4, 2), (9, 4, 3)])
def test_n_chunks_is_ceil(store, total, chunk_size, n_chunks):
    assert new(store, total=total, chunk_size=chunk_size).n_chunks == n_chunks


@pytest.mark.parametrize(
    ("field", "value"),
    [("total", 0), ("total", -5), ("chunk_size", 0), ("total", 2.5), ("name", ""), ("name", None)],
)
def test_create_rejects_bad_values(store, field, value):
    kwargs = dict(name="x", spec_json="{}", spec_hash="h", code_version="v", total=4, chunk_size=2)
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        store.create_campaign(**kwargs)
    assert store.list_campaigns()[1] == 0


def test_not_found_names_the_id(store):
    missing = "ab" * 16
    with pytest.raises(NotFound, match=missing):
        store.get_campaign(missing)
    with pytest.raises(NotFound, match=missing):
        store.set_state(missing, "running")
    c = new(store)
    with pytest.raises(NotFound, match="no chunk 3"):
        store.record_chunk(c.id, 3, rows=1, stable=1, unstable=0, failed=0, wall_s=0)
    with pytest.raises(NotFound, match="no chunk -1"):
        store.mark_chunk_running(c.id, -1)


@pytest.mark.parametrize("bad", ["../" + "a" * 30, "a/b", "/etc/passwd", "..", "ABC", ""])
def test_ids_with_path_characters_are_rejected(store, bad):
    for call in (
        lambda: store.get_campaign(bad),
        lambda: store.delete_campaign(bad),
        lambda: store.read_results(bad),
        lambda: store.pending_chunks(bad),
        lambda: store.set_state(bad, "running"),
    ):
        with pytest.raises(InvalidCampaignIdError):
            call()


def test_store_reopens_with_its_data(tmp_path):
    with Store.open(tmp_path) as s:
        c = new(s)
        s.set_state(c.id, "running")
        record(s, c, 0)
    with Store.open(tmp_path) as s:
        again = s.get_campaign(c.id)
        assert (again.state, again.done, again.chunks_done) == ("running", 4, 1)


# --- lifecycle --------------------------------------------------------------------------------


def test_full_lifecycle(store, clock):
    c = new(store, total=10, chunk_size=4)
    t_start = clock(5)
    c = store.set_state(c.id, "running")
    assert c.state == "running" and c.started_at == t_start and c.finished_at is None
    for i in store.pending_chunks(c.id):
        k = store.mark_chunk_running(c.id, i)
        assert k.state == "running" and k.started_at is not None
        store.write_chunk(c.id, i, results_df(c, i))
        clock(1)
        c = record(store, c, i, unstable=1, failed=1 if i == 2 else 0)
    assert store.pending_chunks(c.id) == []
    assert (c.done, c.stable, c.unstable, c.failed) == (10, 6, 3, 1)
    assert (c.chunks_done, c.chunks_failed, c.progress) == (3, 0, 1.0)
    t_end = clock(2)
    c = store.set_state(c.id, "completed")
    assert c.finished_at == t_end
    assert c.wall_s == pytest.approx(5.0)
    chunks = store.get_chunks(c.id)
    assert all(k.state == "done" and k.wall_s == 0.25 for k in chunks)
    assert [k.rows for k in chunks] == [4, 4, 2]
    df = store.read_results(c.id)
    assert list(df["index"]) == list(range(10))
    assert df["stable"].dtype == "boolean"
    out = store.data_dir / "export.csv"
    assert store.export(c.id, out) == 10


def test_counts_come_from_recorded_chunks(store):
    c = new(store, total=20, chunk_size=5)
    store.set_state(c.id, "running")
    record(store, c, 3, unstable=2, failed=1)
    c = record(store, c, 1, unstable=0)
    assert (c.done, c.stable, c.unstable, c.failed, c.chunks_done) == (10, 7, 2, 1, 2)
    assert c.progress == 0.5
    with store.engine.connect() as conn:
        sums = conn.exec_driver_sql(
            "SELECT sum(rows), sum(stable), sum(unstable), sum(failed) FROM chunks "
            "WHERE campaign_id = ? AND state = 'done'",
            (c.id,),
        ).one()
    assert tuple(sums) == (c.done, c.stable, c.unstable, c.failed)
    assert store.pending_chunks(c.id) == [0, 2]


def test_record_is_idempotent(store):
    c = new(store)
    store.set_state(c.id, "running")
    first = record(store, c, 0, unstable=1)
    chunk = store.get_chunk(c.id, 0)
    again = store.record_chunk(c.id, 0, rows=4, stable=0, unstable=4, failed=0, wall_s=9.0)
    assert again == first
    assert store.get_chunk(c.id, 0) == chunk
    assert store.record_chunk_failure(c.id, 0, "late failure", attempts=1) == first
    assert store.get_chunk(c.id, 0) == chunk
    with pytest.raises(InvalidTransition, match=r"'done'.*'running'"):
        store.mark_chunk_running(c.id, 0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rows": 3, "stable": 3, "unstable": 0, "failed": 0}, "has 4 rows"),
        ({"rows": 4, "stable": 1, "unstable": 1, "failed": 1}, "rows = 4"),
        ({"rows": 4, "stable": 5, "unstable": -1, "failed": 0}, "unstable"),
    ],
)
def test_record_rejects_inconsistent_counts(store, kwargs, match):
    c = new(store)
    with pytest.raises(ValueError, match=match):
        store.record_chunk(c.id, 0, wall_s=0.1, **kwargs)
    assert store.get_chunk(c.id, 0).state == "pending"
    assert store.get_campaign(c.id).done == 0


def test_chunk_failures_and_retries(store):
    c = new(store, total=12, chunk_size=4)
    store.set_state(c.id, "running")
    store.mark_chunk_running(c.id, 1)
    c = store.record_chunk_failure(c.id, 1, "ZeroDivisionError: boom", attempts=1)
    k = store.get_chunk(c.id, 1)
    assert (k.state, k.attempts, k.error) == ("failed", 1, "ZeroDivisionError: boom")
    assert c.chunks_failed == 1 and c.done == 0
    assert store.pending_chunks(c.id) == [0, 1, 2]  # one failure: retried
    store.record_chunk_failure(c.id, 1, "again", attempts=1)
    assert store.get_chunk(c.id, 1).attempts == 2
    assert store.pending_chunks(c.id) == [0, 2]  # failed twice: given up
    assert store.pending_chunks(c.id, max_attempts=3) == [0, 1, 2]
    store.record_chunk_failure(c.id, 2, "dask retry exhausted", attempts=2)
    assert store.pending_chunks(c.id) == [0]
    # A given-up chunk can still be run by a caller allowing more attempts, and then succeeds.
    store.mark_chunk_running(c.id, 1)
    c = record(store, c, 1)
    assert (c.chunks_done, c.chunks_failed, c.done) == (1, 1, 4)
    assert store.get_chunk(c.id, 1).error is None
    record(store, c, 0)
    c = store.set_state(c.id, "completed")  # chunk 2 failed: finished, given up on
    assert (c.state, c.done, c.chunks_failed) == ("completed", 8, 1)


def test_completed_needs_every_chunk_finished(store):
    c = new(store)
    store.set_state(c.id, "running")
    record(store, c, 0)
    store.mark_chunk_running(c.id, 1)
    with pytest.raises(InvalidTransition, match="2 chunk"):
        store.set_state(c.id, "completed")
    assert store.get_campaign(c.id).state == "running"


ILLEGAL = [
    (a, b) for a, b in itertools.product(CAMPAIGN_STATES, repeat=2) if b not in TRANSITIONS[a]
]


@pytest.mark.parametrize(("current", "target"), ILLEGAL)
def test_illegal_transitions_are_rejected(store, current, target):
    c = new(store)
    force_state(store, c.id, current)
    with pytest.raises(InvalidTransition) as info:
        store.set_state(c.id, target)
    assert repr(current) in str(info.value) and repr(target) in str(info.value)
    assert store.get_campaign(c.id).state == current


def test_completed_is_final(store):
    c = new(store, total=2, chunk_size=2)
    store.set_state(c.id, "running")
    record(store, c, 0)
    store.set_state(c.id, "completed")
    for target in CAMPAIGN_STATES:
        with pytest.raises(InvalidTransition, match="final"):
            store.set_state(c.id, target)
    with pytest.raises(InvalidTransition, match="'completed'"):
        store.request_cancel(c.id)


def test_unknown_state_is_rejected(store):
    c = new(store)
    with pytest.raises(ValueError, match="paused"):
        store.set_state(c.id, "paused")


def test_failed_state_keeps_error_and_resume_clears_it(store):
    c = new(store)
    store.set_state(c.id, "running")
    c = store.set_state(c.id, "failed", error="worker pool lost")
    assert (c.state, c.error) == ("failed", "worker pool lost")
    assert c.finished_at is not None
    c = store.set_state(c.id, "running")
    assert (c.state, c.error, c.finished_at) == ("running", None, None)


def test_cancel_and_resume(store, clock):
    c = new(store, total=12, chunk_size=4)
    first_start = clock(0)
    store.set_state(c.id, "running")
    record(store, c, 0)
    clock(10)
    c = store.request_cancel(c.id)
    assert c.state == "cancelling"
    assert store.request_cancel(c.id) == c  # idempotent
    record(store, c, 1)  # a chunk in flight still lands (finished chunks are kept)
    c = store.set_state(c.id, "cancelled")
    assert c.wall_s == pytest.approx(10.0)
    assert store.request_cancel(c.id).state == "cancelled"
    assert store.pending_chunks(c.id) == [2]
    clock(100)  # resume later: only the missing chunk runs
    c = store.set_state(c.id, "running")
    assert c.started_at == first_start and c.finished_at is None
    record(store, c, 2)
    clock(3)
    c = store.set_state(c.id, "completed")
    assert c.done == 12
    assert c.wall_s == pytest.approx(13.0)  # the idle gap is not counted


def test_cancel_a_queued_campaign(store):
    c = new(store)
    c = store.request_cancel(c.id)
    assert c.state == "cancelled" and c.finished_at is not None


def test_takeover_of_a_campaign_left_running(store):
    c = new(store)
    store.set_state(c.id, "running")
    store.mark_chunk_running(c.id, 1)  # the old orchestrator died with chunk 1 in flight
    record(store, c, 0)
    c = store.set_state(c.id, "running")  # a new orchestrator takes over
    assert store.pending_chunks(c.id) == [1, 2]


# --- delete -----------------------------------------------------------------------------------


def test_delete_refused_while_running(store):
    c = new(store)
    store.set_state(c.id, "running")
    store.write_chunk(c.id, 0, results_df(c, 0))
    record(store, c, 0)
    for state in ("running", "cancelling"):
        if state == "cancelling":
            store.request_cancel(c.id)
        with pytest.raises(CampaignBusyError, match=f"{c.id} is {state}"):
            store.delete_campaign(c.id)
        assert store.get_campaign(c.id).state == state
        assert len(store.read_results(c.id)) == 4
    store.set_state(c.id, "cancelled")
    store.delete_campaign(c.id)
    with pytest.raises(NotFound):
        store.get_campaign(c.id)
    assert not (store.data_dir / "results" / c.id).exists()
    with store.engine.connect() as conn:
        n = conn.exec_driver_sql("SELECT count(*) FROM chunks WHERE campaign_id = ?", (c.id,))
        assert n.scalar_one() == 0  # cascade


def test_delete_leaves_other_campaigns(store):
    a, b = new(store, name="a"), new(store, name="b")
    for c in (a, b):
        store.write_chunk(c.id, 0, results_df(c, 0))
        record(store, c, 0)
    store.delete_campaign(a.id)
    assert store.get_campaign(b.id).done == 4
    assert len(store.read_results(b.id)) == 4
    assert len(store.get_chunks(b.id)) == 3


# --- results through the store ------------------------------------------------------------------


def test_results_only_from_recorded_chunks(store):
    c = new(store)
    store.set_state(c.id, "running")
    store.write_chunk(c.id, 0, results_df(c, 0))
    record(store, c, 0)
    store.write_chunk(c.id, 1, results_df(c, 1))  # written, then the process died: not recorded
    assert list(store.read_results(c.id)["index"]) == [0, 1, 2, 3]
    assert len(store.read_results(c.id, done_only=False)) == 8
    assert list(store.read_results(c.id, columns=["K11"]).columns) == ["K11"]
    assert store.export(c.id, store.data_dir / "out.parquet", "parquet") == 4


def test_write_chunk_checks_the_realisation_indexes(store):
    c = new(store)
    bad = results_df(c, 0)
    bad["index"] = [0, 1, 2, 2]
    with pytest.raises(ValueError, match=r"0\.\.3"):
        store.write_chunk(c.id, 0, bad)
    with pytest.raises(ValueError, match=r"realisations 8\.\.9"):
        store.write_chunk(c.id, 2, results_df(c, 0))
    with pytest.raises(NotFound, match="no chunk 3"):
        store.write_chunk(c.id, 3, results_df(c, 0))


# --- listing ----------------------------------------------------------------------------------


def test_list_filters_and_pagination(store):
    made = [new(store, name=f"vsm-{i:02d}") for i in range(7)]
    made += [new(store, name="dVSM 100%"), new(store, name="coupled_x")]
    store.set_state(made[0].id, "running")
    store.set_state(made[1].id, "running")
    store.request_cancel(made[2].id)
    rows, count = store.list_campaigns()
    assert count == 9
    assert [r.id for r in rows] == [c.id for c in reversed(made)]  # newest first
    rows, count = store.list_campaigns(state="running")
    assert count == 2 and {r.id for r in rows} == {made[0].id, made[1].id}
    rows, count = store.list_campaigns(state=["running", "cancelled"])
    assert count == 3
    rows, count = store.list_campaigns(name="VSM")
    assert count == 8  # case-insensitive substring: vsm-00..06 and dVSM
    rows, count = store.list_campaigns(name="100%")
    assert [r.name for r in rows] == ["dVSM 100%"]  # % is literal
    rows, count = store.list_campaigns(name="dV_")
    assert count == 0  # _ is literal
    rows, count = store.list_campaigns(name="vsm-", state="queued")
    assert count == 4
    pages = [store.list_campaigns(offset=o, limit=4) for o in (0, 4, 8)]
    assert [len(p[0]) for p in pages] == [4, 4, 1]
    assert all(p[1] == 9 for p in pages)
    assert [r.id for p in pages for r in p[0]] == [c.id for c in reversed(made)]
    assert store.list_campaigns(offset=50) == ([], 9)


@pytest.mark.parametrize(
    "kwargs", [{"limit": 0}, {"limit": 5000}, {"offset": -1}, {"state": "paused"}]
)
def test_list_rejects_bad_arguments(store, kwargs):
    with pytest.raises(ValueError):
        store.list_campaigns(**kwargs)


# --- crash safety -----------------------------------------------------------------------------


def test_committed_records_survive_a_crash_mid_transaction(tmp_path):
    data = tmp_path / "data"
    with Store.open(data) as s:
        c = new(s, total=20, chunk_size=4)
        s.set_state(c.id, "running")
    script = textwrap.dedent(
        f"""
        import os, sys
        sys.path.insert(0, {str(ROOT)!r})
        from sqlalchemy import event
        from storage import Store

        store = Store.open({str(data)!r})
        cid = {c.id!r}
        for i in range(3):
            store.record_chunk(cid, i, rows=4, stable=3, unstable=1, failed=0, wall_s=0.1)

        @event.listens_for(store.engine, "after_cursor_execute")
        def crash(conn, cursor, statement, *args):
            # chunk 3 is already updated in this transaction; die before COMMIT
            if statement.lstrip().upper().startswith("UPDATE CAMPAIGNS"):
                print("IN-FLIGHT", flush=True)
                os._exit(1)

        store.record_chunk(cid, 3, rows=4, stable=4, unstable=0, failed=0, wall_s=0.1)
        print("NOT REACHED", flush=True)
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert proc.returncode == 1, proc.stderr
    assert "IN-FLIGHT" in proc.stdout and "NOT REACHED" not in proc.stdout
    with Store.open(data) as s:
        with s.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA integrity_check").scalar_one() == "ok"
        got = s.get_campaign(c.id)
        assert (got.state, got.done, got.stable, got.unstable, got.chunks_done) == (
            "running",
            12,
            9,
            3,
            3,
        )
        assert [k.state for k in s.get_chunks(c.id)] == ["done"] * 3 + ["pending"] * 2
        assert s.pending_chunks(c.id) == [3, 4]
        # Resume: the lost record is simply made again.
        s.set_state(c.id, "running")
        s.record_chunk(c.id, 3, rows=4, stable=4, unstable=0, failed=0, wall_s=0.1)
        assert s.get_campaign(c.id).done == 16
