"""The FastAPI application of the campaign service: ``create_app(settings)``.

The lifespan owns the store (SQLite + Parquet under ``data_dir``), the dask client (an embedded
``LocalCluster``, or ``settings.scheduler``) and the campaign runner, which on start resumes what
a crashed process left running. Every route is under ``/api/v1``. Errors are JSON
``{"detail": ...}`` with no stack trace: unknown ids 404, state conflicts 409, validation 422
(``detail`` lists ``loc`` and ``msg``), anything unexpected 500 (logged here, with its trace).

For uvicorn: ``uvicorn --factory service.api.app:create_app`` (settings from ``GSC_*``).
"""

from __future__ import annotations

import contextlib
import logging
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from campaigns.orchestrate import ClusterSettings, QueueFullError, connect
from campaigns.runner import CampaignRunner
from campaigns.spec import CampaignSpec
from service.api import (
    routes_campaigns,
    routes_dashboard,
    routes_events,
    routes_misc,
    routes_refine,
    routes_results,
    routes_tunings,
)
from service.api.auth import KeyRing
from service.api.deps import BusyError, ResimPool, Services
from service.api.event_hub import EventHub
from service.api.middleware import BodyLimit, ErrorGuard, install_access_log_redaction
from service.api.schemas import API_PREFIX
from service.api.settings import ServiceSettings
from service.version import version
from storage import (
    CampaignBusyError,
    DatabaseUnavailable,
    IdempotencyConflict,
    InvalidCampaignIdError,
    InvalidTransition,
    NotFound,
    ResultsError,
    Store,
)

logger = logging.getLogger("gsc.service")
MAX_ID_ECHO = 80


def _open(settings: ServiceSettings, stack: contextlib.ExitStack) -> Services:
    store = stack.enter_context(Store.open(settings.data_dir))
    routes_tunings.recover(store)  # tunings a stopped process left running
    cluster = ClusterSettings(scheduler=settings.scheduler,
                              workers=None if settings.scheduler else settings.workers)
    client = stack.enter_context(connect(cluster))
    runner = CampaignRunner(store, client, max_concurrent=settings.max_concurrent,
                            no_workers_s=settings.no_workers_s)
    runner.start()
    stack.callback(runner.stop)  # first out: detach the running campaigns
    resim = ResimPool(settings.resim_workers, settings.max_resim_per_key)
    stack.callback(resim.close)
    def simulated(campaign_id: str) -> int | None:
        live = runner.live(campaign_id)
        return None if live is None else live.simulated

    hub = EventHub(store, poll_s=settings.events_poll_s, max_streams=settings.max_streams,
                   max_streams_per_key=settings.max_streams_per_key, live=simulated)
    svc = Services(settings=settings, store=store, client=client, runner=runner, events=hub,
                   resim=resim)
    stack.callback(svc.stopping.set)  # first out: the tunings' threads stop waiting
    return svc


@asynccontextmanager
async def lifespan(app: FastAPI):
    settings: ServiceSettings = app.state.settings
    stack = contextlib.ExitStack()
    try:
        app.state.services = await run_in_threadpool(_open, settings, stack)
        logger.info("gsc service: data in %s, scheduler %s, %d API key(s)",
                    settings.data_dir, app.state.services.client.scheduler.address,
                    len(settings.keys()))
        yield
    finally:
        if app.state.services is not None:
            await app.state.services.events.close()
        app.state.services = None
        await run_in_threadpool(stack.close)


def _problem(status: int, detail) -> JSONResponse:
    return JSONResponse({"detail": detail}, status_code=status)


def _install_handlers(app: FastAPI) -> None:
    @app.exception_handler(NotFound)
    @app.exception_handler(InvalidCampaignIdError)
    async def not_found(request: Request, exc: Exception):
        text = str(exc)
        if isinstance(exc, InvalidCampaignIdError):
            text = "no campaign with this id"
        return _problem(404, text[:MAX_ID_ECHO * 2])

    @app.exception_handler(CampaignBusyError)
    @app.exception_handler(InvalidTransition)
    @app.exception_handler(IdempotencyConflict)
    async def conflict(request: Request, exc: Exception):
        return _problem(409, str(exc))

    @app.exception_handler(DatabaseUnavailable)
    async def database_unavailable(request: Request, exc: Exception):
        return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": "30"})

    @app.exception_handler(BusyError)
    async def busy(request: Request, exc: Exception):
        return JSONResponse({"detail": str(exc)}, status_code=429, headers={"Retry-After": "5"})

    @app.exception_handler(QueueFullError)
    async def queue_full(request: Request, exc: Exception):
        return JSONResponse({"detail": str(exc)}, status_code=429, headers={"Retry-After": "30"})

    @app.exception_handler(ResultsError)
    async def results_error(request: Request, exc: Exception):
        return _problem(422, str(exc))

    # anything else: middleware.ErrorGuard (500 with Connection: close, logged once, cut short)


def _openapi(app: FastAPI):
    def build() -> dict:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, routes=app.routes,
                                 description=app.description)
            spec = CampaignSpec.model_json_schema(ref_template="#/components/schemas/{model}")
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            components.update(spec.pop("$defs", {}))
            components["CampaignSpec"] = spec
            app.openapi_schema = schema
        return app.openapi_schema

    return build


UPLOAD_OVERHEAD_BYTES = 64 * 1024  # multipart boundaries and part headers


def body_limits(settings: ServiceSettings):
    """``(method, path) -> (bytes, setting)`` for the routes whose body is limited."""
    table = {("POST", f"{API_PREFIX}/campaigns"): (settings.max_spec_bytes, "max_spec_bytes"),
             ("POST", f"{API_PREFIX}/cases"): (settings.max_upload_bytes + UPLOAD_OVERHEAD_BYTES,
                                              "max_upload_bytes")}

    def limits(method: str, path: str) -> tuple[int, str] | None:
        return table.get((method, path.rstrip("/") or "/"))

    return limits


def create_app(settings: ServiceSettings | None = None) -> FastAPI:
    """The service app for ``settings`` (default: from the ``GSC_*`` environment)."""
    settings = settings or ServiceSettings()
    app = FastAPI(title="gsc-tuner campaign service", version=version(), lifespan=lifespan,
                  description="Monte Carlo campaigns over GSC converter parameters on a dask "
                              "cluster. Mutating endpoints need an API key with the write role.")
    app.state.settings = settings
    app.state.keys = KeyRing(settings.keys())
    app.state.services = None
    for module in (routes_campaigns, routes_events, routes_results, routes_misc,
                   routes_dashboard, routes_refine, routes_tunings):
        app.include_router(module.router, prefix=API_PREFIX)
    routes_dashboard.mount_dashboard(app)
    _install_handlers(app)
    app.add_middleware(BodyLimit, limits=body_limits(settings))
    app.add_middleware(ErrorGuard)  # added last: the outermost of the two
    install_access_log_redaction()
    app.openapi = _openapi(app)
    return app
