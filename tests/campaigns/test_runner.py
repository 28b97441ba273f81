"""campaigns.runner on an embedded LocalCluster and a real store: the concurrency limit, the
queue in submission order, cancel through the database, fair share, detach and resume."""

from __future__ import annotations

import time

import pytest

from campaigns.orchestrate import ClusterSettings, connect, submit_campaign
from campaigns.runner import CampaignRunner
from campaigns.spec import spec_from_preset
from storage import Store

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
FAST = {"simulation": {"t_end": 1.5, "dt": 0.02}, "criteria": {"window_s": 0.5},
        "contingency": [{"type": "load_step", "time": 0.5}]}
ENDED = ("completed", "failed", "cancelled")


def spec(n: int, chunk: int, seed: int):
    return spec_from_preset("vsm", n_realisations=n, chunk_size=chunk, seed=seed, **FAST)


@pytest.fixture(scope="module")
def client():
    with connect(ClusterSettings(workers=2)) as c:
        yield c


@pytest.fixture
def store(tmp_path):
    with Store.open(tmp_path / "data") as s:
        yield s


def wait(store, ids, states=ENDED, timeout=120.0):
    deadline = time.monotonic() + timeout
    while True:
        recs = [store.get_campaign(i) for i in ids]
        if all(r.state in states for r in recs):
            return recs
        assert time.monotonic() < deadline, [(r.id, r.state) for r in recs]
        time.sleep(0.05)


def test_one_at_a_time_in_submission_order_and_a_queued_cancel(store, client):
    ids = [submit_campaign(store, spec(64, 32, seed), code_version="t").id for seed in (1, 2, 3)]
    store.request_cancel(ids[1])  # cancelled while queued: never starts
    runner = CampaignRunner(store, client, max_concurrent=1)
    runner.start()
    try:
        first, second, third = wait(store, ids)
    finally:
        runner.stop()
    assert (first.state, second.state, third.state) == ("completed", "cancelled", "completed")
    assert second.started_at is None and second.done == 0
    assert first.finished_at <= third.started_at  # never two at once, oldest first


def test_two_at_once_share_the_cluster(store, client):
    a = submit_campaign(store, spec(800, 25, 4), code_version="t").id
    runner = CampaignRunner(store, client, max_concurrent=2)
    runner.start()
    try:
        deadline = time.monotonic() + 60
        while store.get_campaign(a).done == 0:  # a's 32 chunks are all submitted
            assert time.monotonic() < deadline
            time.sleep(0.05)
        b = submit_campaign(store, spec(200, 25, 5), code_version="t").id
        runner.notify()
        ra, rb = wait(store, [a, b])
    finally:
        runner.stop()
    assert ra.state == rb.state == "completed"
    assert rb.started_at < ra.finished_at  # ran at the same time
    first_b = min(c.finished_at for c in store.get_chunks(b))
    a_after = sum(c.finished_at > first_b for c in store.get_chunks(a))
    assert a_after >= 5  # b took turns with a instead of queueing behind all of a's chunks


def test_cancel_through_the_database_while_running(store, client):
    cid = submit_campaign(store, spec(3000, 50, 6), code_version="t").id
    runner = CampaignRunner(store, client, max_concurrent=1)
    runner.start()
    try:
        deadline = time.monotonic() + 60
        while store.get_campaign(cid).done == 0:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        store.request_cancel(cid)
        t0 = time.monotonic()
        (rec,) = wait(store, [cid], timeout=30)
    finally:
        runner.stop()
    assert rec.state == "cancelled" and 0 < rec.done < 3000
    assert time.monotonic() - t0 < 10
    assert len(store.read_results(cid)) == rec.done


def test_stop_detaches_and_a_new_runner_resumes(store, client):
    cid = submit_campaign(store, spec(1500, 50, 7), code_version="t").id
    runner = CampaignRunner(store, client, max_concurrent=1)
    runner.start()
    deadline = time.monotonic() + 60
    while store.get_campaign(cid).done == 0:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    runner.stop()
    rec = store.get_campaign(cid)
    assert rec.state == "running" and rec.done < 1500  # left for the next start
    done = {c.index: c.finished_at for c in store.get_chunks(cid) if c.state == "done"}
    again = CampaignRunner(store, client, max_concurrent=1)
    again.start()
    try:
        (rec,) = wait(store, [cid])
    finally:
        again.stop()
    assert rec.state == "completed" and rec.done == 1500
    after = {c.index: c.finished_at for c in store.get_chunks(cid)}
    assert all(after[i] == t for i, t in done.items())  # done chunks were not run again
    df = store.read_results(cid)
    assert len(df) == 1500 and df["index"].is_unique


def test_a_cancelling_orphan_is_settled_not_resumed(store, client):
    cid = submit_campaign(store, spec(64, 32, 8), code_version="t").id
    store.set_state(cid, "running")
    store.request_cancel(cid)  # a dead process left it cancelling
    runner = CampaignRunner(store, client, max_concurrent=1)
    runner.start()
    runner.stop()
    assert store.get_campaign(cid).state == "cancelled"


def test_zero_concurrency_runs_nothing(store, client):
    cid = submit_campaign(store, spec(32, 32, 9), code_version="t").id
    runner = CampaignRunner(store, client, max_concurrent=0)
    runner.start()
    runner.notify()
    time.sleep(1.0)
    runner.stop()
    assert store.get_campaign(cid).state == "queued"
    with pytest.raises(ValueError, match="max_concurrent"):
        CampaignRunner(store, client, max_concurrent=-1)
