"""The run watchdog on a real embedded cluster: no worker and no progress for ``no_workers_s``
restarts a cluster this process owns (once), or gives the reason to fail the run."""

from __future__ import annotations

import time

import pytest
from distributed import Client, LocalCluster

from campaigns.watchdog import Watchdog, owns_cluster, worker_count

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")


@pytest.fixture(scope="module")
def client():
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                           dashboard_address=None, host="127.0.0.1")
    with Client(cluster) as c:
        yield c
    cluster.close()


def _until(condition, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        assert time.monotonic() < deadline, "not within the time"
        time.sleep(0.1)


def test_no_workers_restarts_an_owned_cluster_then_fails(client):
    assert owns_cluster(client) and worker_count(client) == 1
    dog = Watchdog(client, 0.5, poll_s=0.05)
    assert dog.restart and dog.check() is None
    client.cluster.scale(0)  # every worker gone
    _until(lambda: worker_count(client) == 0)
    _until(lambda: dog.check() is None and dog.restarts == 1)  # acted: scaled back
    _until(lambda: worker_count(client) == 1)
    client.cluster.scale(0)  # lost again, with no chunk finished since the restart
    _until(lambda: worker_count(client) == 0)
    reason = _until(dog.check, 30)
    assert "no dask workers and no progress for" in reason and "after a restart" in reason
    assert dog.restarts == 1
    client.cluster.scale(1)
    _until(lambda: worker_count(client) == 1)


def test_an_external_cluster_is_not_restarted(client):
    dog = Watchdog(client, 0.3, restart=False, poll_s=0.05)
    assert dog.check() is None  # one worker
    client.cluster.scale(0)
    _until(lambda: worker_count(client) == 0)
    reason = _until(dog.check, 10)
    assert "no dask workers and no progress for" in reason and "not this service's" in reason
    assert dog.restarts == 0
    client.cluster.scale(1)
    _until(lambda: worker_count(client) == 1)
    dog.progress()
    assert dog.check() is None
