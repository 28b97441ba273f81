"""A watchdog for a campaign run: no chunk finished and no dask worker for ``no_workers_s``.

:func:`campaigns.orchestrate.run_campaign` asks :meth:`Watchdog.check` while it waits for
chunks. When the cluster has had no worker and the run no progress for ``no_workers_s``
seconds, the watchdog acts once: it restarts a cluster this process owns (an embedded
``LocalCluster``: scaled to zero and back to its size) and gives it ``no_workers_s`` again; a
cluster it does not own (a scheduler address), or one that stays empty after the restart, ends
the run: :meth:`Watchdog.check` returns the reason, which the run records as the campaign's
error (state ``failed``; resume it once workers are back).
"""

from __future__ import annotations

import logging
import os
import time

from distributed import Client

logger = logging.getLogger(__name__)

POLL_S = 1.0  # s between looks at the cluster
RESTART_TIMEOUT_S = 60.0  # s to wait for the first worker of a restarted cluster


def worker_count(client: Client) -> int:
    """Workers the scheduler knows now (0 when it does not answer)."""
    try:
        return len(client.scheduler_info(n_workers=-1).get("workers", {}))
    except Exception:
        return 0


def owns_cluster(client: Client) -> bool:
    """Whether ``client`` drives a cluster object of this process (embedded ``LocalCluster``)."""
    return getattr(client, "cluster", None) is not None


def restart_cluster(client: Client, n_workers: int) -> bool:
    """Scale the cluster this process owns to 0 and back to ``n_workers``; ``True`` once a
    worker is back within :data:`RESTART_TIMEOUT_S`."""
    cluster = getattr(client, "cluster", None)
    if cluster is None:
        return False
    try:
        cluster.scale(0)
        cluster.scale(n_workers)
        client.wait_for_workers(1, timeout=RESTART_TIMEOUT_S)
        return True
    except Exception:
        logger.exception("restarting the embedded dask cluster failed")
        return False


class Watchdog:
    """No progress and no workers for ``no_workers_s`` s: restart an owned cluster once,
    else give the reason to fail the run."""

    def __init__(self, client: Client, no_workers_s: float, *, restart: bool | None = None,
                 poll_s: float = POLL_S):
        if not no_workers_s > 0:
            raise ValueError(f"no_workers_s must be > 0, not {no_workers_s!r}")
        self.client = client
        self.no_workers_s = float(no_workers_s)
        self.restart = owns_cluster(client) if restart is None else restart
        self.poll_s = poll_s
        self.restarts = 0
        self._size = max(worker_count(client), 1) if self.restart else 0
        self._progress_at = time.monotonic()
        self._empty_since: float | None = None
        self._next = 0.0
        self._restarted = False

    def progress(self) -> None:
        """A chunk finished."""
        self._progress_at = time.monotonic()
        self._restarted = False

    def check(self) -> str | None:
        """``None`` while the run may go on; else why it must stop."""
        now = time.monotonic()
        if now < self._next:
            return None
        self._next = now + self.poll_s
        n = worker_count(self.client)
        if n > 0:
            self._empty_since = None
            self._size = max(self._size, n)
            return None
        if self._empty_since is None:
            self._empty_since = now
        idle = now - max(self._empty_since, self._progress_at)
        if idle < self.no_workers_s:
            return None
        if self.restart and not self._restarted:
            self._restarted = True
            self.restarts += 1
            size = self._size or os.cpu_count() or 1
            logger.warning("no dask workers for %.0f s: restarting the embedded cluster "
                           "(%d workers)", idle, size)
            restart_cluster(self.client, size)
            self._empty_since = time.monotonic()
            return None
        what = "even after a restart of the embedded cluster" if self._restarted else \
            "(the cluster is not this service's to restart)"
        return (f"no dask workers and no progress for {idle:.0f} s {what}; resume the "
                "campaign once workers are back")
