"""One reader of the database per followed campaign, for every event stream that follows it.

A :class:`Feed` holds what the streams of one campaign send: the latest campaign record and the
progress events (one per finished chunk, in finish order, already rendered). Its poller reads
the campaign's row every ``poll_s`` (one row, whatever the number of chunks or streams) and
reads its chunks again only when the row says that a chunk finished; then it wakes the streams.
So a stream costs nothing per poll, and the database work per campaign does not grow with the
number of streams. The poller ends when the last stream leaves or the campaign ends.

Streams are capped (:class:`StreamLimitError`, a 429): ``max_streams`` in all and
``max_streams_per_key`` per API key (per client address for open reads without a key).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from starlette.concurrency import run_in_threadpool

from storage import Store
from storage.repository import CampaignRecord, ChunkRecord, NotFound, StorageError

logger = logging.getLogger(__name__)
ENDED = ("completed", "failed", "cancelled")


def sse(event: str, data: dict, event_id: int | None = None) -> str:
    head = f"id: {event_id}\n" if event_id is not None else ""
    return f"{head}event: {event}\ndata: {json.dumps(data, default=str)}\n\n"


def progress_events(chunks: list[ChunkRecord]) -> list[str]:
    """The ``progress`` events of the finished chunks, by finish time (``seq`` from 1)."""
    finished = sorted((c for c in chunks if c.state in ("done", "failed") and c.finished_at),
                      key=lambda c: (c.finished_at, c.index))
    out = []
    done = stable = unstable = failed = 0
    for seq, c in enumerate(finished, start=1):
        if c.state == "done":
            done, stable = done + c.rows, stable + c.stable
            unstable, failed = unstable + c.unstable + c.failed, failed + c.failed
        out.append(sse("progress", {
            "seq": seq, "chunk": c.index, "chunk_state": c.state, "rows": c.rows,
            "done": done, "stable": stable, "unstable": unstable, "failed": failed,
            "chunks_finished": seq}, seq))
    return out


class StreamLimitError(Exception):
    """Too many event streams open (in all, or for one key); the message says which limit."""


@dataclass
class Feed:
    """What the streams of one campaign share; ``version`` grows with every change."""

    campaign_id: str
    record: CampaignRecord | None = None
    deleted: bool = False
    events: list[str] = field(default_factory=list)
    version: int = 0
    simulated: int | None = None  # the runner's live count (chunks in flight included)
    streams: int = 0
    changed: asyncio.Condition = field(default_factory=asyncio.Condition)
    task: asyncio.Task | None = None

    @property
    def ended(self) -> bool:
        return self.deleted or (self.record is not None and self.record.state in ENDED)


class EventHub:
    """The feeds of the campaigns that event streams follow, and the stream counts."""

    def __init__(self, store: Store, *, poll_s: float, max_streams: int,
                 max_streams_per_key: int,
                 live: Callable[[str], int | None] | None = None):
        """``live(campaign_id)``: realisations simulated so far by a campaign this process
        runs (``None`` otherwise); a change of it is a change of the feed."""
        self.store = store
        self.live = live
        self.poll_s = poll_s
        self.max_streams = max_streams
        self.max_streams_per_key = max_streams_per_key
        self._feeds: dict[str, Feed] = {}
        self._per_key: Counter[str] = Counter()
        self._total = 0

    # ------------------------------------------------------------------ slots
    def acquire(self, who: str) -> Callable[[], None]:
        """Count one more stream for ``who``; returns the function that gives the slot back
        (call it once). :class:`StreamLimitError` beyond a limit."""
        if self._total >= self.max_streams:
            raise StreamLimitError(f"{self._total} event streams are open on this server (the "
                                   f"limit is {self.max_streams}, max_streams); poll "
                                   "GET /campaigns/{id} or try again later")
        if self._per_key[who] >= self.max_streams_per_key:
            raise StreamLimitError(f"this key has {self._per_key[who]} event streams open (the "
                                   f"limit is {self.max_streams_per_key}, "
                                   "max_streams_per_key)")
        self._total += 1
        self._per_key[who] += 1
        released = False

        def release() -> None:
            nonlocal released
            if not released:
                released = True
                self._total -= 1
                self._per_key[who] -= 1
                if self._per_key[who] <= 0:
                    del self._per_key[who]

        return release

    @property
    def open_streams(self) -> int:
        return self._total

    # ------------------------------------------------------------------ feeds
    async def join(self, campaign_id: str) -> Feed:
        """The campaign's feed (its poller started if need be), with its first reading done."""
        feed = self._feeds.get(campaign_id)
        if feed is None or (feed.task is not None and feed.task.done()):  # new, or ended
            feed = self._feeds[campaign_id] = Feed(campaign_id)
            feed.task = asyncio.create_task(self._poll(feed), name=f"events-{campaign_id[:8]}")
        feed.streams += 1
        try:
            async with feed.changed:
                await feed.changed.wait_for(lambda: feed.version > 0 or feed.task.done())
        except BaseException:  # cancelled while waiting (the client left): not a subscriber
            self.leave(feed)
            raise
        return feed

    def leave(self, feed: Feed) -> None:
        feed.streams -= 1
        if feed.streams <= 0 and self._feeds.get(feed.campaign_id) is feed:
            del self._feeds[feed.campaign_id]
            if feed.task is not None:
                feed.task.cancel()

    async def _poll(self, feed: Feed) -> None:
        chunk_key = None
        try:
            while True:
                try:
                    rec = await run_in_threadpool(self.store.get_campaign, feed.campaign_id)
                    key = (rec.chunks_done, rec.chunks_failed, rec.n_chunks)
                    if key != chunk_key:
                        chunks = await run_in_threadpool(self.store.get_chunks, feed.campaign_id)
                        feed.events = progress_events(chunks)
                        chunk_key = key
                    simulated = self.live(feed.campaign_id) if self.live else None
                    changed = (feed.record != rec or feed.version == 0
                               or simulated != feed.simulated)
                    feed.record, feed.simulated = rec, simulated
                except NotFound:
                    feed.deleted, changed = True, True
                except StorageError as exc:  # the database is busy or gone for a moment
                    logger.warning("event feed of %s: %s", feed.campaign_id, exc)
                    if feed.version == 0:
                        return  # nothing read yet: the streams end, their clients retry
                    changed = False
                if changed:
                    async with feed.changed:
                        feed.version += 1
                        feed.changed.notify_all()
                if feed.ended:
                    return
                await asyncio.sleep(self.poll_s)
        finally:
            async with feed.changed:
                feed.changed.notify_all()

    async def close(self) -> None:
        for feed in list(self._feeds.values()):
            if feed.task is not None:
                feed.task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await feed.task
        self._feeds.clear()
