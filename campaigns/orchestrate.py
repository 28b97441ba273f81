"""Running a campaign on dask.distributed: one task per chunk, results written by this process.

- :func:`connect` gives a ``distributed.Client``: an embedded ``LocalCluster`` (processes, one
  thread each, as many workers as cores) by default, or any scheduler address
  (``ClusterSettings.scheduler`` / the ``GSC_SCHEDULER`` environment variable).
- :func:`run_campaign` computes the grid and operating point once (:func:`campaigns.chunk.prepare`)
  and ships it to the scheduler once (a task whose result the workers fetch once each, and that
  dask recomputes if the workers holding it die), submits one task per missing
  chunk and collects them with ``as_completed``. A task that raises is retried once by dask
  (``retries=1``); a chunk whose task failed twice is recorded with its error and the campaign goes
  on. A lost worker is handled by dask itself (the task is rescheduled; not counted as a try);
  a chunk the cluster cancels is submitted again (``MAX_RESUBMITS``).
- Worker processes import only ``campaigns.chunk`` and what it needs, never ``storage``; and
  dask's scratch folder (holding a ``storage`` folder of its own that would shadow our package)
  is taken off every worker's ``sys.path`` (:mod:`campaigns.worker_setup`, registered by
  :func:`connect`).
- The loop's parts, one job each, are in :mod:`campaigns.loop`: the submitter, the result sink
  (the only writer), the progress reporter (stored chunks, and the realisations the chunks in
  flight simulated so far, published by the workers on a dask event topic) and the cancel
  check.
- Only this process writes: the Parquet file of a chunk first, then its record in SQLite, so a
  crash loses at most the chunks in flight. :func:`run_campaign` on an interrupted campaign
  (resume) runs only the chunks that are not done.
- Cancel is cooperative: ``cancel`` (a ``threading.Event``) or the campaign's state set to
  ``cancelling`` in the database (another process, e.g. the REST service, may set it) stops
  the run within :data:`STATE_POLL_S`, and is checked again after every stored chunk; the
  stored chunks are kept, results that landed together with the one that saw the cancel are
  dropped (a resume runs them again). ``stop`` detaches instead,
  leaving the campaign ``running`` for a resume.
- Fair share: each run's k-th chunk has dask priority ``-k``, so campaigns that run at once
  on one cluster take turns chunk by chunk.
"""

from __future__ import annotations

import logging
import os
import threading
import time
import uuid
from collections.abc import Callable, Collection, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from distributed import Client, LocalCluster, as_completed

from campaigns.analysis import top_configurations
from campaigns.loop import (
    MAX_RESUBMITS,
    STATE_POLL_S,  # noqa: F401 (part of this module's interface)
    TASK_RETRIES,  # noqa: F401 (part of this module's interface)
    Aborted,
    CancelCheck,
    ChunkSubmitter,
    Detached,
    Progress,
    ProgressReporter,
    ResultSink,
    fetch_result,
    subscribe_progress,
    unsubscribe_progress,
)
from campaigns.loop import chunk_counts as _chunk_counts  # noqa: F401 (tests, callers)
from campaigns.sampling import parameter_arrays
from campaigns.spec import CampaignSpec, SpecError, spec_hash
from campaigns.stored import campaign_spec
from campaigns.watchdog import Watchdog
from campaigns.worker_setup import ScratchOffPath
from storage import Store
from storage.repository import CampaignRecord, NotFound, StorageError

logger = logging.getLogger(__name__)

SCHEDULER_ENV = "GSC_SCHEDULER"
WAIT_S = 0.05  # s between looks at the finished tasks




def _chunk():
    """:mod:`campaigns.chunk`, imported when a campaign is prepared or run: it brings in the
    simulator (simcore, numba), which a process that only submits and reads campaigns (the
    REST service at start-up) does not import."""
    from campaigns import chunk

    return chunk


@dataclass(frozen=True)
class ClusterSettings:
    """Where chunks run: ``scheduler`` address, or an embedded cluster of ``workers`` processes."""

    scheduler: str | None = None
    workers: int | None = None  # embedded cluster size; default: os.cpu_count()

    @classmethod
    def from_env(cls, scheduler: str | None = None, workers: int | None = None):
        """Explicit arguments first; ``$GSC_SCHEDULER`` only when neither is given."""
        if scheduler is None and workers is None:
            scheduler = os.environ.get(SCHEDULER_ENV) or None
        return cls(scheduler=scheduler, workers=workers)

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers: must be >= 1, got {self.workers}")


@contextmanager
def connect(settings: ClusterSettings) -> Iterator[Client]:
    """A client for ``settings``; an embedded cluster lives as long as the context. Every
    worker, now or later, gets :class:`campaigns.worker_setup.ScratchOffPath` (its scratch
    folder, which holds a ``storage`` folder of dask's, is never on its ``sys.path``)."""
    if settings.scheduler:
        client = Client(settings.scheduler)
        try:
            client.register_plugin(ScratchOffPath())
            yield client
        finally:
            client.close()
        return
    n = settings.workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, host="127.0.0.1")
    client = Client(cluster)
    try:
        client.register_plugin(ScratchOffPath())
        yield client
    finally:
        client.close()
        cluster.close()


class QueueFullError(RuntimeError):
    """A submission refused because ``max_queued`` campaigns already wait."""


@dataclass(frozen=True)
class SubmitLimits:
    """Per-client limits of a shared service: ``submitter`` (who submits), at most
    ``max_queued_per_key`` of its campaigns queued, at most ``max_per_hour`` submitted in the
    last hour (cancelled ones count too)."""

    submitter: str
    max_queued_per_key: int | None = None
    max_per_hour: int | None = None


def _check_queue(store: Store, max_queued: int | None,
                 limits: SubmitLimits | None = None) -> None:
    if max_queued is not None:
        _, waiting = store.list_campaigns(state="queued", limit=1)
        if waiting >= max_queued:
            raise QueueFullError(f"{waiting} campaigns are queued already (the limit is "
                                 f"{max_queued}); try again when some have run")
    if limits is None:
        return
    if limits.max_queued_per_key is not None:
        mine = store.count_submitted(limits.submitter, state="queued")
        if mine >= limits.max_queued_per_key:
            raise QueueFullError(f"this key has {mine} campaigns queued (the limit is "
                                 f"{limits.max_queued_per_key}, max_queued_per_key); try "
                                 "again when some have run")
    if limits.max_per_hour is not None:
        since = datetime.now(UTC) - timedelta(hours=1)
        recent = store.count_submitted(limits.submitter, since=since)
        if recent >= limits.max_per_hour:
            raise QueueFullError(f"this key submitted {recent} campaigns in the last hour, "
                                 f"cancelled ones included (the limit is "
                                 f"{limits.max_per_hour}, max_submissions_per_hour)")


def _fields(spec: CampaignSpec, code_version: str) -> dict:
    return {"name": spec.name, "spec_json": spec.to_json(), "spec_hash": spec_hash(spec),
            "code_version": code_version, "total": spec.n_realisations,
            "chunk_size": spec.chunk_size}


def submit_campaign(store: Store, spec: CampaignSpec, *, code_version: str,
                    max_queued: int | None = None,
                    limits: SubmitLimits | None = None) -> CampaignRecord:
    """Store ``spec`` verbatim as a new queued campaign with its chunks (:class:`QueueFullError`
    when ``max_queued`` campaigns wait already, or a limit of ``limits`` is reached)."""
    _check_queue(store, max_queued, limits)
    submitter = limits.submitter if limits is not None else None
    return store.create_campaign(**_fields(spec, code_version), submitter=submitter)


def submit_campaign_once(store: Store, spec: CampaignSpec, *, code_version: str, key: str,
                         max_queued: int | None = None,
                         limits: SubmitLimits | None = None) -> tuple[CampaignRecord, bool]:
    """:func:`submit_campaign` with an idempotency ``key``: a key seen before gives the campaign
    it created and ``False``, whatever the queue and the limits
    (:class:`storage.repository.IdempotencyConflict` if it came with another spec)."""
    if not store.has_idempotency_key(key):  # a retry is answered whatever the limits
        _check_queue(store, max_queued, limits)
    submitter = limits.submitter if limits is not None else None
    return store.create_campaign_once(idempotency_key=key, request_hash=spec_hash(spec),
                                      **_fields(spec, code_version), submitter=submitter)


def store_resolver(store: Store):
    """Resolver of ``gsc.base_from: {campaign, rank}``: the ``rank``-th best stable configuration
    (lowest ``mu_ts``) of that stored campaign, as per-device ``(M, D, K, dual)``."""

    def resolve(ref) -> tuple:
        try:
            earlier = store.get_campaign(ref.campaign)
        except (NotFound, ValueError) as exc:
            raise SpecError(f"gsc.base_from.campaign: {exc}") from None
        df = store.read_results(earlier.id)
        top = top_configurations(df, n=ref.rank)
        if len(top) < ref.rank:
            raise SpecError(f"gsc.base_from.rank: campaign {earlier.id} has only {len(top)} "
                            f"stable realisations with a finite mu_ts")
        spec = campaign_spec(store, earlier)
        row = df[df["index"] == int(top.iloc[ref.rank - 1]["index"])]
        context = _chunk().prepare(spec, store_resolver(store))
        M, D, K, dual = parameter_arrays(spec, row, context.n_gsc, context.gsc_buses,
                                         base=context.base)
        return M[0], D[0], K[0], dual[0]

    return resolve


FIRST_ERROR_CHARS = 1000  # of a chunk's error quoted in the campaign's error


def _record_failure(store: Store, campaign_id: str, error: str) -> None:
    """``failed`` with ``error`` if the campaign is still active; a database that refuses the
    write is logged (the runner tries again)."""
    try:
        if store.get_campaign(campaign_id).state in ("running", "cancelling"):
            store.set_state(campaign_id, "failed", error=error)
    except StorageError as exc:
        logger.error("campaign %s: cannot record the failure (%s)", campaign_id, exc)


def _final_state(store: Store, campaign_id: str) -> CampaignRecord:
    """``completed`` when every chunk finished and at least one succeeded; ``failed`` naming
    the chunks that did not finish, or naming the first chunk error when none succeeded."""
    chunks = store.get_chunks(campaign_id)
    unfinished = [c.index for c in chunks if c.state in ("pending", "running")]
    if unfinished:
        return store.set_state(campaign_id, "failed",
                               error=f"{len(unfinished)} chunk(s) did not finish: {unfinished}")
    failed = [c for c in chunks if c.state == "failed"]
    if failed and not any(c.state == "done" for c in chunks):
        first = min(failed, key=lambda c: (c.finished_at is None, c.finished_at, c.index))
        why = (first.error or "no error recorded")[:FIRST_ERROR_CHARS]
        return store.set_state(campaign_id, "failed", error=(
            f"no chunk succeeded ({len(failed)} failed); the first, chunk {first.index}: {why}"))
    return store.set_state(campaign_id, "completed")




class _Run:
    """One run of one campaign: the loop over the tasks as they land, joining the parts of
    :mod:`campaigns.loop` (see :func:`run_campaign`)."""

    def __init__(self, store: Store, submitter: ChunkSubmitter, sink: ResultSink,
                 reporter: ProgressReporter, cancel: CancelCheck,
                 stop: threading.Event | None, watchdog: Watchdog | None) -> None:
        self.store, self.submitter, self.sink = store, submitter, sink
        self.reporter, self.cancel, self.stop, self.watchdog = reporter, cancel, stop, watchdog
        self.campaign_id = sink.campaign_id

    def loop(self, pending: list[int]) -> tuple[str, str | None]:
        """Run the ``pending`` chunks to their end; ``("done" | "cancelled" | "stopped" |
        "aborted", the watchdog's reason)``."""
        for position, index in enumerate(pending):
            self.store.mark_chunk_running(self.campaign_id, index)
            self.submitter.submit(index, priority=-position)  # fair share: k-th chunk at -k
        queue = as_completed(list(self.submitter.futures))
        while not queue.is_empty():
            if self.stop is not None and self.stop.is_set():
                return "stopped", None
            if not queue.has_ready():
                if self.cancel.due():  # a cancel asked for through the database
                    return "cancelled", None
                if self.watchdog is not None and (reason := self.watchdog.check()) is not None:
                    return "aborted", reason
                self.reporter.flush()
                time.sleep(WAIT_S)
                continue
            for fut in queue.next_batch(block=False):
                if not self._land(fut, queue):
                    continue
                if self.cancel.requested():  # after each chunk: the rest is not stored
                    return "cancelled", None
            self.cancel.postpone()
        return "done", None

    def _land(self, fut, queue) -> bool:
        """Store (or record as failed) the chunk of a task that ended; ``False`` when it was
        submitted again instead."""
        index = self.submitter.pop(fut)
        if fut.status == "finished":
            rec = self.sink.chunk_done(index, fetch_result(fut, self.stop, self.watchdog))
        elif fut.status == "error":
            exc = fut.exception()
            logger.warning("chunk %d of %s failed twice: %r", index, self.campaign_id, exc)
            rec = self.sink.chunk_failed(index, repr(exc))
        elif (again := self.submitter.resubmit(index)) is not None:  # lost by the cluster
            logger.warning("chunk %d of %s was %s; resubmitting", index, self.campaign_id,
                           fut.status)
            self.reporter.ended(index)
            queue.add(again)
            return False
        else:
            rec = self.sink.chunk_failed(index, f"task {fut.status} {MAX_RESUBMITS + 1} times")
        fut.release()
        if self.watchdog is not None:
            self.watchdog.progress()
        self.reporter.stored(index, rec)
        return True


def run_campaign(
    store: Store,
    campaign_id: str,
    client: Client,
    *,
    progress: Callable[[Progress], None] | None = None,
    cancel: threading.Event | None = None,
    resolver=None,
    stop: threading.Event | None = None,
    only_from: Collection[str] | None = None,
    watchdog: Watchdog | None = None,
) -> CampaignRecord:
    """Run (or resume) campaign ``campaign_id`` to its end; returns its final record.

    ``progress``: called after each stored chunk and, at most every
    :data:`campaigns.loop.PROGRESS_S`, when the chunks in flight simulated more realisations
    (:class:`Progress`). ``resolver`` answers ``gsc.base_from`` (default:
    :func:`store_resolver` of ``store``). ``cancel`` (or the state ``cancelling`` in the
    database, checked every :data:`STATE_POLL_S`) ends it ``cancelled``; ``stop`` detaches:
    the tasks in flight are cancelled and the campaign is left ``running`` for a later resume
    (a service shutting down). ``only_from``: start only a campaign in one of these states (a
    claim, one transaction; else :class:`storage.repository.InvalidTransition`).
    ``watchdog``: asked while no chunk lands; a reason from it ends the run ``failed`` with
    that reason.

    Every end is recorded: ``completed``; ``failed`` with the error (a chunk not finished, no
    chunk succeeded, the watchdog's reason, or an exception, which is raised again after the
    tasks are cancelled and the failure is recorded, if the database takes it); ``cancelled``;
    or ``running`` when detached by ``stop``."""
    resolver = resolver or store_resolver(store)
    rec = store.get_campaign(campaign_id)
    spec = campaign_spec(store, rec)
    pending = store.pending_chunks(campaign_id)
    if only_from is None and rec.state == "cancelling":  # its orchestrator died cancelling:
        store.set_state(campaign_id, "cancelled")  # settle, then resume
    store.set_state(campaign_id, "running", only_from=only_from)
    if not pending:
        return _final_state(store, campaign_id)
    try:
        context = _chunk().prepare(spec, resolver)
    except Exception as exc:
        store.set_state(campaign_id, "failed", error=f"preparing the grid: {exc}")
        raise
    run_id = uuid.uuid4().hex[:8]
    # the context as a task result rather than scattered data: dask moves it to each worker once
    # and can recompute it if every worker holding it dies (scattered data would be lost)
    shared = client.submit(_chunk().pass_context, context,
                           key=f"context-{campaign_id[:8]}-{run_id}", pure=False)
    topic = f"{campaign_id}-{run_id}"  # tags this run's progress events
    reporter = ProgressReporter(progress, store.get_campaign(campaign_id))
    submitter = ChunkSubmitter(client, _chunk().run_chunk, spec, shared, rec, run_id,
                               progress_run=topic)
    run = _Run(store, submitter, ResultSink(store, campaign_id), reporter,
               CancelCheck(store, campaign_id, cancel), stop, watchdog)
    subscribe_progress(client, topic, reporter)
    try:
        end, reason = run.loop(pending)
    except KeyboardInterrupt:
        end, reason = "cancelled", None
    except Detached:
        end, reason = "stopped", None
    except Aborted as exc:
        end, reason = "aborted", str(exc)
    except Exception as exc:  # storage refused a write, the cluster went away, ...
        submitter.cancel_all()
        logger.error("campaign %s: the run failed: %s: %s", campaign_id, type(exc).__name__,
                     str(exc)[:300], exc_info=not isinstance(exc, StorageError | OSError))
        _record_failure(store, campaign_id, f"run failed: {type(exc).__name__}: "
                                            f"{str(exc)[:FIRST_ERROR_CHARS]}")
        raise
    finally:
        unsubscribe_progress(client, topic)
    return _settle(store, submitter, campaign_id, end, reason)


def _settle(store: Store, submitter: ChunkSubmitter, campaign_id: str, end: str,
            reason: str | None) -> CampaignRecord:
    """Record how the loop ended (see :meth:`_Run.loop`); the tasks left are cancelled."""
    if end != "done":
        submitter.cancel_all()
    if end == "stopped":  # left running: the next run_campaign on it resumes the missing chunks
        logger.info("campaign %s detached with %d chunk(s) in flight", campaign_id,
                    len(submitter.futures))
        return store.get_campaign(campaign_id)
    if end == "cancelled":
        if store.get_campaign(campaign_id).state == "running":
            store.request_cancel(campaign_id)
        return store.set_state(campaign_id, "cancelled")
    if end == "aborted":
        logger.error("campaign %s: %s", campaign_id, reason)
        return store.set_state(campaign_id, "failed", error=reason)
    return _final_state(store, campaign_id)
