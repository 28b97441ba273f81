"""A campaign runner for a long-lived process (the REST service): several campaigns at once on
one dask client, a concurrency limit, the rest queued in submission order.

The database is the source of truth; the runner keeps nothing that a restart would need:

- :meth:`CampaignRunner.start` first takes over the campaigns that a dead process left
  ``running`` (they resume: only their missing chunks run) and settles those it left
  ``cancelling`` as ``cancelled``; then it starts ``queued`` campaigns, oldest first, while
  fewer than ``max_concurrent`` run (``0`` runs nothing: campaigns wait in the queue).
- Each campaign runs in a thread of its own through :func:`campaigns.orchestrate.run_campaign`;
  dask's priorities give the campaigns running at once turns on the cluster.
- Cancel goes through the database (:meth:`storage.Store.request_cancel`): a queued campaign
  becomes ``cancelled`` at once and is never started, a running one stops within
  :data:`campaigns.orchestrate.STATE_POLL_S` and keeps its finished chunks.
- :meth:`CampaignRunner.stop` detaches the running campaigns (left ``running``, resumed by the
  next start) instead of cancelling them.
- Every run ends in a recorded state: a run that raises (the database refused a write, the
  disk is full) is recorded ``failed`` with the error; when the database refuses that write
  too, the failure is kept here (:meth:`CampaignRunner.unsettled`) and written as soon as the
  database takes writes again, and no queued campaign is started meanwhile. A run thread that
  ended with its campaign still ``running`` or ``cancelling`` is settled (``failed`` or
  ``cancelled``). ``no_workers_s``: a :class:`campaigns.watchdog.Watchdog` per run (no
  progress and no worker for that long: restart the embedded cluster, else fail the run).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

from distributed import Client

from campaigns.orchestrate import Progress, run_campaign
from campaigns.watchdog import Watchdog
from storage import Store
from storage.repository import (
    ACTIVE_STATES,
    MAX_LIMIT,
    InvalidTransition,
    NotFound,
    StorageError,
)

logger = logging.getLogger(__name__)

IDLE_POLL_S = 1.0  # s between looks at the queue when nothing wakes the runner


@dataclass(frozen=True)
class LiveProgress:
    """The latest progress of a campaign this runner runs: ``rate`` in realisations/s over this
    run, ``eta_s`` in s (``None`` before the first report), ``simulated``: realisations
    simulated so far, the chunks in flight included (see :class:`campaigns.loop.Progress`)."""

    rate: float | None
    eta_s: float | None
    updated: float  # time.time()
    simulated: int | None = None


class CampaignRunner:
    """Runs the campaigns of ``store`` on ``client``, at most ``max_concurrent`` at once."""

    def __init__(self, store: Store, client: Client, *, max_concurrent: int = 2,
                 no_workers_s: float | None = None):
        if isinstance(max_concurrent, bool) or not isinstance(max_concurrent, int) \
                or max_concurrent < 0:
            raise ValueError(f"max_concurrent must be an int >= 0, not {max_concurrent!r}")
        if no_workers_s is not None and not no_workers_s > 0:
            raise ValueError(f"no_workers_s must be > 0 (or None), not {no_workers_s!r}")
        self.store = store
        self.client = client
        self.max_concurrent = max_concurrent
        self.no_workers_s = no_workers_s
        self._unsettled: dict[str, str] = {}  # campaign id -> failure not yet recorded
        self._threads: dict[str, threading.Thread] = {}
        self._live: dict[str, LiveProgress] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._dispatcher: threading.Thread | None = None
        self._orphans: list[str] = []

    # ------------------------------------------------------------------ public
    def start(self) -> None:
        """Take over what a dead process left behind, then run the queue (in a thread)."""
        if self._dispatcher is not None:
            raise RuntimeError("runner already started")
        self._orphans = self._recover()
        self._dispatcher = threading.Thread(target=self._loop, name="campaign-runner",
                                            daemon=True)
        self._dispatcher.start()

    def notify(self) -> None:
        """A campaign was queued: look at the queue now."""
        self._wake.set()

    def running(self) -> list[str]:
        """Ids of the campaigns this runner is running now."""
        with self._lock:
            return [cid for cid, t in self._threads.items() if t.is_alive()]

    def has_unsettled(self) -> bool:
        """Whether a failure waits for the database to take writes."""
        with self._lock:
            return bool(self._unsettled)

    def unsettled(self, campaign_id: str) -> str | None:
        """The error of a failed run whose ``failed`` state the database has not taken yet."""
        with self._lock:
            return self._unsettled.get(campaign_id)

    def live(self, campaign_id: str) -> LiveProgress | None:
        """The latest progress of a campaign running here, else ``None``."""
        with self._lock:
            return self._live.get(campaign_id) if campaign_id in self._threads else None

    def stop(self, timeout: float = 30.0) -> None:
        """Detach every running campaign (left ``running`` for the next start) and end the
        threads."""
        self._stop.set()
        self._wake.set()
        if self._dispatcher is not None:
            self._dispatcher.join(timeout)
        deadline = time.monotonic() + timeout
        with self._lock:
            threads = list(self._threads.values())
        for t in threads:
            t.join(max(0.0, deadline - time.monotonic()))

    # ------------------------------------------------------------------ internals
    def _recover(self) -> list[str]:
        rows, _ = self.store.list_campaigns(state=["running", "cancelling"], limit=MAX_LIMIT)
        orphans = []
        for rec in reversed(rows):  # oldest first
            if rec.state == "cancelling":
                logger.info("campaign %s was left cancelling: now cancelled", rec.id)
                self.store.set_state(rec.id, "cancelled")
            else:
                logger.info("campaign %s was left running: resuming its missing chunks", rec.id)
                orphans.append(rec.id)
        return orphans

    def _next_queued(self, n: int, busy: set[str]) -> list[tuple[str, str]]:
        """Up to ``n`` ``(id, state it is claimed from)``: orphans first, then the queue."""
        picked = [(cid, "running") for cid in self._orphans if cid not in busy][:n]
        self._orphans = [cid for cid in self._orphans if cid not in dict(picked)]
        if len(picked) < n:
            rows, _ = self.store.list_campaigns(state="queued", limit=MAX_LIMIT)
            picked += [(r.id, "queued") for r in reversed(rows) if r.id not in busy][
                : n - len(picked)]
        return picked

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._dispatch()
            except Exception:  # the database may be briefly unavailable: try again later
                logger.exception("campaign runner: dispatch failed")
            self._wake.wait(IDLE_POLL_S)
            self._wake.clear()

    def _dispatch(self) -> None:
        with self._lock:
            ended = [c for c, t in self._threads.items() if not t.is_alive()]
            for cid in ended:
                del self._threads[cid]
                self._live.pop(cid, None)
            busy = set(self._threads)
        if not self._stop.is_set():
            for cid in ended:
                self._settle_ended(cid)
        self._settle_unsettled()
        if self._unsettled or not self.store.write_status().ok:
            return  # the database does not take writes: start nothing now
        free = self.max_concurrent - len(busy)
        if free <= 0:
            return
        for cid, state in self._next_queued(free, busy):
            if self._stop.is_set():
                return
            thread = threading.Thread(target=self._run, args=(cid, state),
                                      name=f"campaign-{cid[:8]}", daemon=True)
            with self._lock:
                self._threads[cid] = thread
            thread.start()

    def _settle_ended(self, campaign_id: str) -> None:
        """A run thread ended: its campaign must not be left active."""
        try:
            rec = self.store.get_campaign(campaign_id)
            if rec.state == "cancelling":
                self.store.set_state(campaign_id, "cancelled")
            elif rec.state == "running" and campaign_id not in self._unsettled:
                self.store.set_state(campaign_id, "failed",
                                     error="the run ended without recording a final state")
        except NotFound:
            pass
        except StorageError as exc:
            logger.error("campaign %s: cannot settle its state (%s)", campaign_id, exc)

    def _settle_unsettled(self) -> None:
        with self._lock:
            pending = dict(self._unsettled)
        for cid, error in pending.items():
            try:
                rec = self.store.get_campaign(cid)
                if rec.state in ACTIVE_STATES:
                    self.store.set_state(cid, "failed", error=error)
                    logger.info("campaign %s: failure recorded (%s)", cid, error)
            except NotFound:
                pass
            except StorageError:
                continue  # still refused: next time
            with self._lock:
                self._unsettled.pop(cid, None)

    def _run(self, campaign_id: str, claim_from: str) -> None:
        def progress(p: Progress) -> None:
            with self._lock:
                self._live[campaign_id] = LiveProgress(p.rate, p.eta_s, time.time(),
                                                       p.simulated)

        watchdog = None if self.no_workers_s is None else Watchdog(self.client,
                                                                   self.no_workers_s)
        try:
            rec = run_campaign(self.store, campaign_id, self.client, progress=progress,
                               stop=self._stop, only_from=(claim_from,), watchdog=watchdog)
            logger.info("campaign %s: %s", campaign_id, rec.state)
        except NotFound:  # deleted while it waited
            logger.info("campaign %s is gone", campaign_id)
        except InvalidTransition as exc:  # cancelled (or taken) while it waited
            logger.info("campaign %s not started: %s", campaign_id, exc)
        except Exception as exc:
            if self._stop.is_set():
                return  # shutting down: left as it is, resumed by the next start
            error = f"run failed: {type(exc).__name__}: {str(exc)[:1000]}"
            logger.error("campaign %s: %s", campaign_id, error[:300])
            try:
                rec = self.store.get_campaign(campaign_id)
                if rec.state in ACTIVE_STATES:
                    self.store.set_state(campaign_id, "failed", error=error)
            except NotFound:
                pass
            except StorageError as again:  # the database refuses writes: record it later
                logger.error("campaign %s: cannot record the failure now (%s); will retry",
                             campaign_id, again)
                with self._lock:
                    self._unsettled[campaign_id] = error
        finally:
            self._wake.set()  # a slot is free
