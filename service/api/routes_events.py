"""``GET /campaigns/{id}/events``: progress as server-sent events, read from the database.

Events:

- ``state`` (no id): the campaign as ``GET /campaigns/{id}`` shows it, sent first and whenever
  its state or counts change, ``counts.simulated`` included: it moves while chunks run
  (polled every ``events_poll_s``).
- ``progress`` with id ``k`` (1, 2, ...): the ``k``-th chunk that finished (by finish time),
  ``{"seq", "chunk", "chunk_state", "rows", "done", "stable", "unstable", "failed",
  "chunks_finished"}`` (counts: realisations up to and including that chunk). A client that
  reconnects with ``Last-Event-ID: k`` gets the chunks after ``k`` only, so none is lost or
  repeated; the ``state`` events carry no id and do not move the client's last id.
- ``end``: the campaign reached ``completed``, ``failed`` or ``cancelled`` (or was deleted);
  the stream closes.

A comment line (``: keep-alive``) goes out when nothing happened for ``events_heartbeat_s``.
Polling ``GET /campaigns/{id}`` is the fallback for clients without SSE. The database is read
by one poller per followed campaign, shared by all its streams (:mod:`service.api.event_hub`);
streams beyond ``max_streams`` in all or ``max_streams_per_key`` per key get a 429.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Callable
from typing import Annotated

from fastapi import APIRouter, Header, Request
from fastapi.responses import JSONResponse, StreamingResponse

from service.api.auth import client_identity
from service.api.deps import ReadAccess, Services, ServicesDep
from service.api.event_hub import EventHub, Feed, StreamLimitError, sse
from service.api.schemas import Problem

router = APIRouter(tags=["campaigns"])


class _Stream(StreamingResponse):
    """A streaming response that sets ``gone`` when the client disconnects (read from the ASGI
    channel itself) and gives its slot back however it ends (even unsent)."""

    def __init__(self, body, release: Callable[[], None], gone: asyncio.Event, **kw):
        super().__init__(body, **kw)
        self._release = release
        self._gone = gone

    async def __call__(self, scope, receive, send):
        async def watch() -> None:
            while (await receive())["type"] != "http.disconnect":
                pass
            self._gone.set()

        watcher = asyncio.create_task(watch())
        try:
            await super().__call__(scope, receive, send)
        finally:
            watcher.cancel()
            try:  # a disconnect can leave the body suspended at a yield: close it now (its
                await self.body_iterator.aclose()  # finally leaves the feed), not at GC
            finally:
                self._release()


async def _wait_change(feed: Feed, seen: int, gone: asyncio.Event, timeout: float) -> None:
    """Until the feed changes, the client is gone, or ``timeout`` s passed."""
    async def changed() -> None:
        async with feed.changed:
            await feed.changed.wait_for(
                lambda: feed.version != seen or feed.task is None or feed.task.done())

    waits = [asyncio.create_task(changed()), asyncio.create_task(gone.wait())]
    try:
        await asyncio.wait(waits, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for w in waits:
            w.cancel()


async def _stream(svc: Services, hub: EventHub, campaign_id: str, after: int,
                  gone: asyncio.Event) -> AsyncIterator[str]:
    yield f"retry: {int(svc.settings.events_poll_s * 4000)}\n\n"
    feed = await hub.join(campaign_id)
    try:
        last_state = None
        seen = -1
        quiet_since = time.monotonic()
        while True:
            if feed.version != seen:
                seen = feed.version
                if feed.deleted:
                    yield sse("end", {"id": campaign_id, "state": "deleted"})
                    return
                rec = feed.record
                if rec is None:  # the database could not be read: the client retries
                    return
                events = feed.events[after:]
                after = max(after, len(feed.events))
                key = (rec.state, rec.done, rec.chunks_done, rec.chunks_failed, rec.error,
                       feed.simulated)
                if key != last_state:
                    events.append(sse("state", svc.out(rec).model_dump(mode="json")))
                    last_state = key
                for e in events:
                    yield e
                if feed.ended:
                    yield sse("end", {"id": rec.id, "state": rec.state})
                    return
                if events:
                    quiet_since = time.monotonic()
            elif feed.task is not None and feed.task.done():
                return  # the poller stopped (the database failed): the client retries
            if time.monotonic() - quiet_since >= svc.settings.events_heartbeat_s:
                yield ": keep-alive\n\n"
                quiet_since = time.monotonic()
            if gone.is_set():
                return
            wait = svc.settings.events_heartbeat_s - (time.monotonic() - quiet_since)
            await _wait_change(feed, seen, gone, max(0.05, wait))
    finally:
        hub.leave(feed)


@router.get(
    "/campaigns/{campaign_id}/events",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}}, 404: {"model": Problem},
               429: {"model": Problem}},
    summary="progress as server-sent events (resumable with Last-Event-ID)",
)
async def events(
    campaign_id: str,
    request: Request,
    _: ReadAccess,
    svc: ServicesDep,
    last_event_id: Annotated[str | None, Header(max_length=20)] = None,
) -> StreamingResponse:
    await svc.in_thread(svc.store.get_campaign, campaign_id)  # 404 before the stream starts
    try:
        after = max(0, int(last_event_id)) if last_event_id else 0
    except ValueError:
        after = 0  # not one of ours: start from the beginning
    hub: EventHub = svc.events
    try:
        release = hub.acquire(client_identity(request))
    except StreamLimitError as exc:
        return JSONResponse({"detail": str(exc)}, status_code=429, headers={"Retry-After": "10"})
    gone = asyncio.Event()
    return _Stream(_stream(svc, hub, campaign_id, after, gone), release, gone,
                   media_type="text/event-stream",
                   headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
