"""What the routes share: the settings, the store, the dask client, the runner and a cache of
the expensive products (summary, report), all owned by the app's lifespan; and the dependency
aliases every route declares (``ServicesDep``, ``ReadAccess``, ``WriteAccess``)."""

from __future__ import annotations

import asyncio
import threading
from collections import Counter, OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Annotated, Any

from distributed import Client
from fastapi import Depends, HTTPException, Request
from starlette.concurrency import run_in_threadpool

from campaigns.runner import CampaignRunner
from service.api.auth import read_access, write_access
from service.api.event_hub import EventHub
from service.api.schemas import CampaignOut, campaign_out
from service.api.settings import ServiceSettings
from storage import Store
from storage.repository import CampaignRecord


class ProductCache:
    """Small LRU of computed products, keyed by what they depend on (the campaign's id, state
    and chunk counts, and the options); deleting a campaign forgets its entries."""

    def __init__(self, size: int = 64):
        self._items: OrderedDict[tuple, Any] = OrderedDict()
        self._size = size
        self._lock = threading.Lock()
        self._building: dict[tuple, threading.Lock] = {}

    def peek(self, key: tuple) -> Any | None:
        """The cached value of ``key``, else ``None`` (nothing is built)."""
        with self._lock:
            return self._items.get(key)

    def get(self, key: tuple, build: Callable[[], Any]) -> Any:
        """The cached value of ``key``, else ``build()`` (once, even when asked concurrently)."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
            lock = self._building.setdefault(key, threading.Lock())
        with lock:
            with self._lock:
                if key in self._items:
                    return self._items[key]
            value = build()
            with self._lock:
                self._items[key] = value
                self._building.pop(key, None)
                while len(self._items) > self._size:
                    self._items.popitem(last=False)
            return value

    def forget(self, campaign_id: str) -> None:
        with self._lock:
            for key in [k for k in self._items if k and k[0] == campaign_id]:
                del self._items[key]


class ResimPool:
    """Re-simulations on a few threads of their own (not the server's thread pool), at most
    ``per_key`` in flight per client and ``4 * workers`` in all; beyond: :class:`BusyError`."""

    def __init__(self, workers: int, per_key: int):
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="resim")
        self.per_key = per_key
        self.max_in_flight = 4 * workers
        self._in_flight: Counter[str] = Counter()
        self._lock = threading.Lock()

    async def run(self, who: str, fn: Callable[[], Any]) -> Any:
        with self._lock:
            total = sum(self._in_flight.values())
            if self._in_flight[who] >= self.per_key:
                raise BusyError(f"this key has {self._in_flight[who]} re-simulations in flight "
                                f"(the limit is {self.per_key}, max_resim_per_key)")
            if total >= self.max_in_flight:
                raise BusyError(f"{total} re-simulations are in flight on this server (the "
                                f"limit is {self.max_in_flight})")
            self._in_flight[who] += 1
        try:
            return await asyncio.get_running_loop().run_in_executor(self._pool, fn)
        finally:
            with self._lock:
                self._in_flight[who] -= 1
                if self._in_flight[who] <= 0:
                    del self._in_flight[who]

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


class BusyError(Exception):
    """A request refused for now (429): too much of its kind in flight."""


@dataclass
class Services:
    settings: ServiceSettings
    store: Store
    client: Client
    runner: CampaignRunner
    events: EventHub
    resim: ResimPool
    cache: ProductCache = field(default_factory=ProductCache)
    stopping: threading.Event = field(default_factory=threading.Event)  # set at shutdown

    def out(self, rec: CampaignRecord, *, with_spec: bool = False) -> CampaignOut:
        """``rec`` as the API shows it, with this runner's live progress."""
        return campaign_out(rec, self.runner.live(rec.id), with_spec=with_spec,
                            unsettled=self.runner.unsettled(rec.id))

    @staticmethod
    async def in_thread(fn: Callable, *args: Any, **kwargs: Any) -> Any:
        """Run blocking work (database, Parquet, analysis) off the event loop."""
        return await run_in_threadpool(fn, *args, **kwargs)


def services(request: Request) -> Services:
    svc = getattr(request.app.state, "services", None)
    if svc is None:
        raise HTTPException(503, "the service is starting or stopping")
    return svc


#: What a route declares to get the app's :class:`Services` (503 while starting or stopping).
ServicesDep = Annotated[Services, Depends(services)]
#: A route that reads: the caller's role (``None`` for an anonymous read where reads are open).
ReadAccess = Annotated[str | None, Depends(read_access)]
#: A route that writes: the caller's role (always ``"write"``; 401/403 otherwise).
WriteAccess = Annotated[str | None, Depends(write_access)]


def check_page(limit: int, settings: ServiceSettings) -> None:
    """422 naming ``limit`` when it exceeds ``max_page_size``."""
    if limit > settings.max_page_size:
        raise HTTPException(422, [{"loc": ["query", "limit"], "type": "less_than_equal",
                                   "msg": f"limit {limit} is more than this server's page size "
                                          f"limit of {settings.max_page_size}"}])
