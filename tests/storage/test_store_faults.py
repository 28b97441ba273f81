"""The store under faults: a database that refuses writes raises ``DatabaseUnavailable`` and
is reported by ``write_status`` until a write succeeds; ``reopen_campaign`` (resume through
the queue) keeps the done chunks and runs the failed ones again; ``Store.open`` on a folder
that cannot be made names it in one line."""

from __future__ import annotations

import sqlite3

import pandas as pd
import pytest

from storage import DatabaseUnavailable, InvalidTransition, Store
from storage.db import create_schema, make_engine


def _campaign(store: Store, total: int = 6, chunk_size: int = 2):
    return store.create_campaign(name="c", spec_json="{}", spec_hash="h", code_version="v",
                                 total=total, chunk_size=chunk_size)


def _record(store: Store, rec, index: int) -> None:
    rows = list(rec.chunk_range(index))
    store.write_chunk(rec.id, index, pd.DataFrame({"index": rows, "x": [1.0] * len(rows)}))
    store.record_chunk(rec.id, index, rows=len(rows), stable=len(rows), unstable=0, failed=0,
                       wall_s=0.1)


def test_a_locked_database_is_unavailable_and_reported_until_a_write_succeeds(tmp_path):
    path = tmp_path / "campaigns.sqlite"
    engine = make_engine(path, busy_timeout_s=0.1)
    create_schema(engine)
    store = Store(engine, tmp_path)
    rec = _campaign(store)
    assert store.write_status().ok
    blocker = sqlite3.connect(path, isolation_level=None)
    blocker.execute("BEGIN EXCLUSIVE")  # another process holds the write lock
    try:
        with pytest.raises(DatabaseUnavailable, match="refused a write: OperationalError: "
                                                      "database is locked"):
            store.set_state(rec.id, "running")
        status = store.write_status()
        assert not status.ok and "database is locked" in status.detail
    finally:
        blocker.execute("ROLLBACK")
        blocker.close()
    assert store.set_state(rec.id, "running").state == "running"
    assert store.write_status().ok
    store.close()


def test_reopen_keeps_done_chunks_and_runs_the_failed_ones_again(tmp_path):
    with Store.open(tmp_path) as store:
        rec = _campaign(store)
        store.set_state(rec.id, "running")
        _record(store, rec, 0)
        store.record_chunk_failure(rec.id, 1, "boom", attempts=2)
        store.mark_chunk_running(rec.id, 2)
        failed = store.set_state(rec.id, "failed", error="the run failed")
        assert store.pending_chunks(rec.id) == [2]  # chunk 1 was given up on
        reopened = store.reopen_campaign(rec.id)
        assert reopened.state == "queued" and reopened.error is None
        assert reopened.finished_at is None and reopened.wall_s == failed.wall_s
        assert (reopened.done, reopened.chunks_done, reopened.chunks_failed) == (2, 1, 0)
        chunks = {c.index: c for c in store.get_chunks(rec.id)}
        assert chunks[0].state == "done" and chunks[1].state == "pending"
        assert chunks[1].attempts == 2 and chunks[1].error is None  # the history is kept
        assert store.pending_chunks(rec.id) == [1, 2]
        assert len(store.read_results(rec.id)) == 2
        for state in ("queued", "running"):
            if state == "running":
                store.set_state(rec.id, "running")
            with pytest.raises(InvalidTransition, match="only a failed or cancelled"):
                store.reopen_campaign(rec.id)
        store.request_cancel(rec.id)
        store.set_state(rec.id, "cancelled")
        assert store.reopen_campaign(rec.id).state == "queued"


def test_open_of_a_folder_that_cannot_be_made_names_it(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(DatabaseUnavailable) as info:
        Store.open(blocker / "data")
    assert str(blocker / "data") in str(info.value) and "\n" not in str(info.value)
