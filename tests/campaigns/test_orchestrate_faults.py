"""run_campaign under faults, on a real one-worker LocalCluster and a real store (no root
needed): a spec whose every chunk fails ends ``failed`` naming the first chunk error, and a
database that refuses a write mid-run ends the run with the error raised, the tasks in
flight cancelled and the stored chunks intact."""

from __future__ import annotations

import sqlite3
import time

import pytest
from distributed import Client, LocalCluster

from campaigns.orchestrate import run_campaign, submit_campaign
from campaigns.spec import spec_from_preset
from storage import DatabaseUnavailable, Store
from storage.db import create_schema, make_engine

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
FAST = {"simulation": {"t_end": 1.5, "dt": 0.02}, "criteria": {"window_s": 0.5},
        "contingency": [{"type": "load_step", "time": 0.5}]}


@pytest.fixture(scope="module")
def client():
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                           dashboard_address=None, host="127.0.0.1")
    with Client(cluster) as c:
        yield c
    cluster.close()


def test_every_chunk_failing_ends_failed_naming_the_first_error(client, tmp_path):
    spec = spec_from_preset("vsm", n_realisations=16, chunk_size=8, seed=1, **FAST,
                            gsc={"M": [[1e308, 1e308], [1e308, 1e308]]})
    with Store.open(tmp_path) as store:
        rec = submit_campaign(store, spec, code_version="test")
        end = run_campaign(store, rec.id, client)
        assert end.state == "failed" and (end.done, end.chunks_failed) == (0, 2)
        first = min((c for c in store.get_chunks(rec.id)), key=lambda c: c.finished_at)
        assert end.error.startswith(f"no chunk succeeded (2 failed); the first, chunk "
                                    f"{first.index}: ")
        assert first.error in end.error
        again = run_campaign(store, store.reopen_campaign(rec.id).id, client)  # resume
        assert again.state == "failed" and again.chunks_failed == 2
        assert all(c.attempts == 4 for c in store.get_chunks(rec.id))


def test_a_write_refused_mid_run_raises_after_cancelling_the_tasks(client, tmp_path):
    spec = spec_from_preset("vsm", n_realisations=80, chunk_size=4, seed=2, **FAST)
    path = tmp_path / "campaigns.sqlite"
    engine = make_engine(path, busy_timeout_s=0.2)
    create_schema(engine)
    store = Store(engine, tmp_path)
    rec = submit_campaign(store, spec, code_version="test")
    blocker = sqlite3.connect(path, isolation_level=None, check_same_thread=False)

    def lock_after_first(p) -> None:  # another process takes the write lock
        if p.done and not blocker.in_transaction:
            blocker.execute("BEGIN EXCLUSIVE")

    try:
        with pytest.raises(DatabaseUnavailable, match="database is locked"):
            run_campaign(store, rec.id, client, progress=lock_after_first)
    finally:
        if blocker.in_transaction:
            blocker.execute("ROLLBACK")
        blocker.close()
    deadline = time.monotonic() + 30
    while client.processing() and any(client.processing().values()):
        assert time.monotonic() < deadline, client.processing()
        time.sleep(0.1)
    after = store.get_campaign(rec.id)
    assert after.state == "running"  # the failure could not be stored: the runner retries it
    done = [c for c in store.get_chunks(rec.id) if c.state == "done"]
    df = store.read_results(rec.id)
    assert len(done) == after.chunks_done >= 1 and len(df) == after.done
    assert df["index"].is_unique
    store.set_state(rec.id, "failed", error="recorded later")
    store.close()
