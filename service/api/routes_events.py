"""``GET /campaigns/{id}/events``: progress as server-sent events, read from the database.

Events:

- ``state`` (no id): the campaign as ``GET /campaigns/{id}`` shows it, sent first and whenever
  its state or counts change.
- ``progress`` with id ``k`` (1, 2, ...): the ``k``-th chunk that finished (by finish time),
  ``{"seq", "chunk", "chunk_state", "rows", "done", "stable", "unstable", "failed",
  "chunks_finished"}`` (counts: realisations up to and including that chunk). A client that
  reconnects with ``Last-Event-ID: k`` gets the chunks after ``k`` only, so none is lost or
  repeated; the ``state`` events carry no id and do not move the client's last id.
- ``end``: the campaign reached ``completed``, ``failed`` or ``cancelled`` (or was deleted);
  the stream closes.

A comment line (``: keep-alive``) goes out when nothing happened for ``events_heartbeat_s``.
Polling ``GET /campaigns/{id}`` is the fallback for clients without SSE.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Depends, Header, Request
from fastapi.responses import StreamingResponse

from service.api.auth import read_access
from service.api.deps import Services, services
from service.api.schemas import Problem
from storage.repository import NotFound

router = APIRouter(tags=["campaigns"])
ENDED = ("completed", "failed", "cancelled")


def _sse(event: str, data: dict, event_id: int | None = None) -> str:
    head = f"id: {event_id}\n" if event_id is not None else ""
    return f"{head}event: {event}\ndata: {json.dumps(data, default=str)}\n\n"


def _progress_events(chunks, after: int) -> tuple[list[str], int]:
    finished = sorted((c for c in chunks if c.state in ("done", "failed") and c.finished_at),
                      key=lambda c: (c.finished_at, c.index))
    out = []
    done = stable = unstable = failed = 0
    for seq, c in enumerate(finished, start=1):
        if c.state == "done":
            done, stable = done + c.rows, stable + c.stable
            unstable, failed = unstable + c.unstable, failed + c.failed
        if seq > after:
            out.append(_sse("progress", {
                "seq": seq, "chunk": c.index, "chunk_state": c.state, "rows": c.rows,
                "done": done, "stable": stable, "unstable": unstable, "failed": failed,
                "chunks_finished": seq}, seq))
    return out, max(after, len(finished))


async def _stream(svc: Services, campaign_id: str, after: int,
                  request: Request) -> AsyncIterator[str]:
    yield f"retry: {int(svc.settings.events_poll_s * 4000)}\n\n"
    last_state = None
    quiet_since = time.monotonic()
    while True:
        try:
            rec = await svc.in_thread(svc.store.get_campaign, campaign_id)
            chunks = await svc.in_thread(svc.store.get_chunks, campaign_id)
        except NotFound:
            yield _sse("end", {"id": campaign_id, "state": "deleted"})
            return
        events, after = _progress_events(chunks, after)
        snapshot = svc.out(rec).model_dump(mode="json")
        key = (rec.state, rec.done, rec.chunks_done, rec.chunks_failed, rec.error)
        if key != last_state:
            events.append(_sse("state", snapshot))
            last_state = key
        for e in events:
            yield e
        if rec.state in ENDED:
            yield _sse("end", {"id": rec.id, "state": rec.state})
            return
        if events:
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since >= svc.settings.events_heartbeat_s:
            yield ": keep-alive\n\n"
            quiet_since = time.monotonic()
        if await request.is_disconnected():
            return
        await asyncio.sleep(svc.settings.events_poll_s)


@router.get(
    "/campaigns/{campaign_id}/events",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}}, 404: {"model": Problem}},
    summary="progress as server-sent events (resumable with Last-Event-ID)",
)
async def events(
    campaign_id: str,
    request: Request,
    _: Annotated[object, Depends(read_access)],
    svc: Annotated[Services, Depends(services)],
    last_event_id: Annotated[str | None, Header(max_length=20)] = None,
) -> StreamingResponse:
    await svc.in_thread(svc.store.get_campaign, campaign_id)  # 404 before the stream starts
    try:
        after = max(0, int(last_event_id)) if last_event_id else 0
    except ValueError:
        after = 0  # not one of ours: start from the beginning
    return StreamingResponse(_stream(svc, campaign_id, after, request),
                             media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
