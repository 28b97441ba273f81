"""The parts of a campaign run, one job each; :func:`campaigns.orchestrate.run_campaign` joins
them in its loop:

- :class:`ChunkSubmitter`: submits one dask task per chunk (keys, fair-share priorities, dask's
  retries), submits a chunk the cluster lost again (at most :data:`MAX_RESUBMITS` times) and
  cancels what is in flight.
- :class:`ResultSink`: the only writer: a finished chunk's Parquet file first, then its SQLite
  record (a crash loses at most the chunks in flight); or the chunk's failure.
- :class:`ProgressReporter`: :class:`Progress` reports from the stored records and from the
  realisations the chunks in flight have simulated so far (see :mod:`campaigns.chunk_progress`).
- :class:`CancelCheck`: whether a cancel was asked for, by a ``threading.Event`` or by the
  campaign's state ``cancelling`` in the database (read at most every :data:`STATE_POLL_S`).
- :func:`fetch_result`: a finished task's table, asking ``stop`` and the watchdog while dask
  recomputes a result lost with its worker.
- :func:`subscribe_progress`: the chunks' progress events of one run (dask events) fed to its
  reporter.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import pandas as pd
from distributed import Client, Future

from campaigns.chunk_progress import PROGRESS_TOPIC, ChunkProgress
from campaigns.spec import CampaignSpec
from campaigns.watchdog import Watchdog
from storage import Store
from storage.repository import CampaignRecord

logger = logging.getLogger(__name__)

TASK_RETRIES = 1  # a chunk whose task raised twice is recorded as failed
MAX_RESUBMITS = 3  # a chunk lost by the cluster (not raised) is submitted again this often
STATE_POLL_S = 0.5  # s between reads of the campaign's state (cancel) while no chunk lands
RESULT_WAIT_S = 1.0  # s between looks at stop and the watchdog while a result is fetched
PROGRESS_S = 0.5  # s: at most one report of the chunks in flight per this interval


@dataclass(frozen=True)
class Progress:
    """What a progress display needs: sent after each stored chunk and, in between, when the
    chunks in flight have simulated more realisations.

    ``done``, ``stable``, ``unstable``, ``failed``: stored realisations (verdicts known);
    ``simulated``: ``done`` plus the realisations the chunks in flight have simulated so far
    (estimated from the share of ``t_end`` they integrated; a realisation that failed or was
    screened out counts whole). ``rate`` in realisations/s over this run and ``eta_s`` in s
    both count ``simulated``."""

    total: int
    done: int
    stable: int
    unstable: int
    failed: int
    chunks_failed: int
    rate: float  # realisations/s in this run
    eta_s: float | None
    simulated: int | None = None  # None: equal to done

    def __post_init__(self) -> None:
        if self.simulated is None:
            object.__setattr__(self, "simulated", self.done)


class Detached(Exception):  # noqa: N818
    """``stop`` was set while a result was fetched."""


class Aborted(Exception):  # noqa: N818
    """The watchdog ends the run (the message is its reason)."""


def chunk_counts(df: pd.DataFrame) -> dict[str, int]:
    """``rows``, ``stable``, ``failed`` (numerically) and ``unstable`` (the rest) of a chunk."""
    rows = len(df)
    stable = int(df["stable"].sum())
    failed = int((df["sim_ok"] == False).sum())  # noqa: E712 (nullable boolean: NA is not failed)
    return {"rows": rows, "stable": stable, "failed": failed, "unstable": rows - stable - failed}


def cancel_quietly(client: Client, futures: Iterable[Future]) -> None:
    """Cancel ``futures``; a cluster that refuses is logged, not raised."""
    futures = list(futures)
    try:
        client.cancel(futures)
    except Exception:
        logger.warning("cancelling %d task(s) failed", len(futures), exc_info=True)


class ChunkSubmitter:
    """Submits the chunks of campaign ``record`` as tasks ``task(spec, shared, indices)``
    (:func:`campaigns.chunk.run_chunk`; ``shared``: the future of the grid context), each with
    ``retries=TASK_RETRIES``; with ``progress_run``, each task also gets
    ``on_progress=ChunkProgress(progress_run, index)``.

    Task keys ``chunk-<campaign>-<index>-<run_id>-<resubmit>`` are unique per run and try."""

    def __init__(self, client: Client, task: Callable[..., Any], spec: CampaignSpec,
                 shared: Future, record: CampaignRecord, run_id: str, *,
                 progress_run: str | None = None) -> None:
        self.client, self.task, self.spec, self.shared = client, task, spec, shared
        self.record, self.run_id, self.progress_run = record, run_id, progress_run
        self.futures: dict[Future, int] = {}  # in flight -> chunk index
        self._priority: dict[int, int] = {}
        self._resubmits: dict[int, int] = {}

    def submit(self, index: int, priority: int = 0) -> Future:
        """Submit chunk ``index``; dask runs higher priorities first (run_campaign gives each
        campaign's k-th chunk ``-k``: campaigns on one cluster take turns chunk by chunk)."""
        self._priority[index] = priority
        self._resubmits.setdefault(index, 0)
        return self._submit(index)

    def resubmit(self, index: int) -> Future | None:
        """Submit a chunk the cluster lost (cancelled, not raised) again, with its priority;
        ``None`` once it was resubmitted :data:`MAX_RESUBMITS` times."""
        if self._resubmits[index] >= MAX_RESUBMITS:
            return None
        self._resubmits[index] += 1
        return self._submit(index)

    def _submit(self, index: int) -> Future:
        kwargs = {}
        if self.progress_run is not None:
            kwargs["on_progress"] = ChunkProgress(self.progress_run, index)
        cid = self.record.id[:8]
        fut = self.client.submit(
            self.task, self.spec, self.shared, list(self.record.chunk_range(index)), **kwargs,
            key=f"chunk-{cid}-{index}-{self.run_id}-{self._resubmits[index]}",
            retries=TASK_RETRIES, pure=False, priority=self._priority[index])
        self.futures[fut] = index
        return fut

    def pop(self, fut: Future) -> int:
        """The chunk index of a task that ended (no longer in flight)."""
        return self.futures.pop(fut)

    def cancel_all(self) -> None:
        """Cancel every task in flight and the shared context."""
        cancel_quietly(self.client, [*self.futures, self.shared])


class ResultSink:
    """Writes the chunks of campaign ``campaign_id`` to ``store``: Parquet, then SQLite."""

    def __init__(self, store: Store, campaign_id: str) -> None:
        self.store, self.campaign_id = store, campaign_id
        self.rows = 0  # realisations stored by this sink

    def chunk_done(self, index: int, df: pd.DataFrame) -> CampaignRecord:
        """Store chunk ``index``'s table and record its counts and wall time (s)."""
        self.store.write_chunk(self.campaign_id, index, df)
        counts = chunk_counts(df)
        rec = self.store.record_chunk(self.campaign_id, index,
                                      wall_s=float(df["wall_time_s"].sum()), **counts)
        self.rows += counts["rows"]
        return rec

    def chunk_failed(self, index: int, error: str) -> CampaignRecord:
        """Record chunk ``index`` as failed after ``TASK_RETRIES + 1`` attempts."""
        return self.store.record_chunk_failure(self.campaign_id, index, error,
                                               attempts=TASK_RETRIES + 1)


class ProgressReporter:
    """Sends :class:`Progress` to ``callback`` (``None``: nothing is sent, the counts are kept).

    :meth:`stored` after each chunk that landed (always reported); :meth:`running` with the
    realisations a chunk in flight has simulated (any thread); :meth:`flush` reports those when
    they grew, at most every ``min_interval_s``. ``clock``: seconds, monotonic."""

    def __init__(self, callback: Callable[[Progress], None] | None, record: CampaignRecord, *,
                 clock: Callable[[], float] = time.perf_counter,
                 min_interval_s: float = PROGRESS_S) -> None:
        self.callback, self.clock, self.min_interval_s = callback, clock, min_interval_s
        self._t0 = clock()
        self._rec = record
        self._start_done = record.done  # stored before this run
        self._running: dict[int, int] = {}
        self._lock = threading.Lock()
        self._changed = False
        self._last = -float("inf")

    def running(self, index: int, simulated: int) -> None:
        """Chunk ``index`` in flight has simulated ``simulated`` of its realisations."""
        with self._lock:
            if simulated > self._running.get(index, 0):
                self._running[index] = simulated
                self._changed = True

    def ended(self, index: int) -> None:
        """Chunk ``index`` is no longer in flight (failed, lost or dropped)."""
        with self._lock:
            self._running.pop(index, None)

    def stored(self, index: int, record: CampaignRecord) -> None:
        """Chunk ``index`` landed (stored or recorded failed); ``record``: the campaign now."""
        with self._lock:
            self._running.pop(index, None)
            self._rec = record
        self._send()

    def flush(self) -> None:
        """Report the chunks in flight if they simulated more since the last report and the
        last report is ``min_interval_s`` old."""
        with self._lock:
            due = self._changed and self.clock() - self._last >= self.min_interval_s
        if due:
            self._send()

    def current(self) -> Progress:
        """The progress now."""
        with self._lock:
            rec, running = self._rec, sum(self._running.values())
            self._changed = False
        simulated = min(rec.total, rec.done + running)
        rate = (simulated - self._start_done) / max(self.clock() - self._t0, 1e-9)
        left = rec.total - simulated
        return Progress(rec.total, rec.done, rec.stable, rec.unstable, rec.failed,
                        rec.chunks_failed, rate, left / rate if rate > 0 else None, simulated)

    def _send(self) -> None:
        p = self.current()
        self._last = self.clock()
        if self.callback is not None:
            self.callback(p)


class CancelCheck:
    """Whether campaign ``campaign_id`` is to be cancelled: ``cancel`` is set, or its stored
    state is ``cancelling`` (set by another process, e.g. the REST service)."""

    def __init__(self, store: Store, campaign_id: str, cancel: threading.Event | None = None,
                 *, poll_s: float = STATE_POLL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.store, self.campaign_id, self.cancel = store, campaign_id, cancel
        self.poll_s, self.clock = poll_s, clock
        self._next = clock() + poll_s

    def requested(self) -> bool:
        """Asks now (one database read unless ``cancel`` is set)."""
        self.postpone()
        return (self.cancel is not None and self.cancel.is_set()) or self.store.get_campaign(
            self.campaign_id).state == "cancelling"

    def due(self) -> bool:
        """Asks if the last look is ``poll_s`` old, else ``False`` (no read)."""
        if self.clock() < self._next:
            return False
        return self.requested()

    def postpone(self) -> None:
        """The next :meth:`due` reads the database ``poll_s`` from now."""
        self._next = self.clock() + self.poll_s


def fetch_result(fut: Future, stop: threading.Event | None = None,
                 watchdog: Watchdog | None = None) -> Any:
    """The result of a finished task. A result lost with its worker is recomputed by dask:
    wait for it, raising :class:`Detached` once ``stop`` is set and :class:`Aborted` when the
    watchdog gives a reason."""
    while True:
        try:
            return fut.result(timeout=RESULT_WAIT_S)
        except TimeoutError:
            if stop is not None and stop.is_set():
                raise Detached from None
            if watchdog is not None and (reason := watchdog.check()) is not None:
                raise Aborted(reason) from None


_routes: dict[str, ProgressReporter] = {}  # run -> its reporter
_subscribed: set[str] = set()  # ids of the clients subscribed to PROGRESS_TOPIC
_routes_lock = threading.Lock()


def _handle_progress(event) -> None:
    _, msg = event
    try:
        reporter = _routes.get(msg["run"])
        if reporter is not None:
            reporter.running(int(msg["chunk"]), int(msg["simulated"]))
    except (KeyError, TypeError, ValueError):
        logger.debug("malformed progress event %r", msg)


def subscribe_progress(client: Client, run: str, reporter: ProgressReporter) -> None:
    """Feed the progress events of run ``run`` (see :class:`ChunkProgress`) to ``reporter``;
    ``client`` subscribes to :data:`PROGRESS_TOPIC` once, for all its runs."""
    with _routes_lock:
        _routes[run] = reporter
        if client.id in _subscribed:
            return
        _subscribed.add(client.id)
    client.subscribe_topic(PROGRESS_TOPIC, _handle_progress)


def unsubscribe_progress(client: Client, run: str) -> None:
    """Stop feeding run ``run``'s events (the client stays subscribed for its other runs)."""
    with _routes_lock:
        _routes.pop(run, None)
