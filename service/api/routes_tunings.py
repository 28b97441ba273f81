"""``/tunings``: minimise mu_ts subject to the stability criteria (campaigns.tune: Optuna, one
batch of realisations per generation). Each generation is queued as a campaign and run by the
service's own runner, on its dask cluster and storage, like any submission (linked by
``origin: {campaign: TUNING_ID, kind: "tune"}``). The tuning runs in a thread of this process;
its record (state, generations as they end, result) is in the SQLite store
(:class:`storage.TuningStore`), so ``GET /tunings`` and ``GET /tunings/{id}`` answer after a
restart too. A tuning that was running when the service stopped is ``failed`` with an error
saying so when the service starts again (:func:`recover`); its generations are kept.
"""

from __future__ import annotations

import json
import logging
import threading
import uuid
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response, status
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from campaigns.orchestrate import submit_campaign
from campaigns.spec import CampaignSpec
from campaigns.tune import tune
from service.api.auth import client_identity
from service.api.deps import ReadAccess, Services, ServicesDep, WriteAccess, check_page
from service.api.schemas import API_PREFIX, Problem
from service.api.submit import BodyError, build_spec
from service.version import version
from storage import Store, TuningRecord, TuningStore

logger = logging.getLogger(__name__)
router = APIRouter(tags=["tunings"])

POLL_S = 0.2  # s between looks at a generation's campaign
ENDED = ("completed", "failed", "cancelled")


class TuningIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    spec: dict[str, Any] = Field(description="a campaign spec, or {\"preset\": NAME, ...}: "
                                             "its parameter ranges are searched")
    budget: int = Field(ge=1, le=100_000, description="realisations to spend")
    batch: int | None = Field(None, ge=1, le=10_000, description="realisations per generation")


class TuningOut(BaseModel):
    id: str
    state: str = Field(description="running, completed or failed")
    budget: int
    generations: list[dict[str, Any]]
    result: dict[str, Any] | None = Field(description="campaigns.tune's summary when completed")
    error: str | None = None


class TuningList(BaseModel):
    items: list[TuningOut]
    count: int = Field(description="tunings in this page")


def _out(rec: TuningRecord) -> TuningOut:
    return TuningOut(id=rec.id, state=rec.state, budget=rec.budget,
                     generations=rec.generations, result=rec.result, error=rec.error)


def recover(store: Store) -> list[str]:
    """At start: the tunings a stopped process left ``running`` are ``failed`` (their thread
    is gone); their ids."""
    ids = TuningStore(store).fail_interrupted()
    for tid in ids:
        logger.info("tuning %s was left running: now failed (interrupted)", tid)
    return ids


class _Stopping(Exception):  # noqa: N818
    """The service stops: the tuning is left ``running`` (:func:`recover` at the next start)."""


def _run_generation(svc: Services, spec: CampaignSpec):
    rec = submit_campaign(svc.store, spec, code_version=version())
    svc.runner.notify()
    while (rec := svc.store.get_campaign(rec.id)).state not in ENDED:
        if svc.stopping.wait(POLL_S):
            raise _Stopping
    return rec


def _worker(svc: Services, tuning_id: str, spec: CampaignSpec, body: TuningIn) -> None:
    tunings = TuningStore(svc.store)
    try:
        result = tune(svc.store, spec, body.budget, lambda s: _run_generation(svc, s),
                      batch=body.batch, tuning_id=tuning_id,
                      on_generation=lambda g: tunings.add_generation(tuning_id, g))
        tunings.finish(tuning_id, result=result)
    except _Stopping:
        logger.info("tuning %s left running: the service stops", tuning_id)
    except Exception as exc:  # reported through GET /tunings/{id}
        try:
            tunings.finish(tuning_id, error=f"{type(exc).__name__}: {exc}")
        except Exception:  # the database refuses: the next start marks it interrupted
            logger.exception("tuning %s: cannot record its failure", tuning_id)


@router.post("/tunings", status_code=status.HTTP_202_ACCEPTED, response_model=TuningOut,
             responses={422: {"model": Problem}},
             summary="start a tuning: minimise mu_ts subject to the stability criteria over "
                     "the spec's ranges (Optuna, batches on the cluster)")
async def start(
    body: TuningIn,
    request: Request,
    response: Response,
    _: WriteAccess,
    svc: ServicesDep,
) -> TuningOut:
    try:
        spec = await svc.in_thread(build_spec, body.spec, svc.store, svc.settings)
    except BodyError as exc:
        detail = exc.detail
        if isinstance(detail, list):  # name the field inside the body
            detail = [{**d, "loc": ["body", "spec", *d.get("loc", [])[1:]]} for d in detail]
        return JSONResponse({"detail": detail}, status_code=exc.status)
    tuning_id = uuid.uuid4().hex
    rec = await svc.in_thread(TuningStore(svc.store).create, tuning_id=tuning_id,
                              budget=body.budget, spec_json=json.dumps(spec.model_dump(
                                  mode="json"), sort_keys=True),
                              submitter=client_identity(request))
    threading.Thread(target=_worker, args=(svc, tuning_id, spec, body), daemon=True,
                     name=f"tuning-{tuning_id[:8]}").start()
    response.headers["Location"] = f"{API_PREFIX}/tunings/{tuning_id}"
    return _out(rec)


@router.get("/tunings", response_model=TuningList, summary="tunings, newest first")
async def index(
    _: ReadAccess,
    svc: ServicesDep,
    limit: Annotated[int, Query(ge=1)] = 50,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> TuningList:
    check_page(limit, svc.settings)
    rows = await svc.in_thread(TuningStore(svc.store).list, limit=limit, offset=offset)
    return TuningList(items=[_out(r) for r in rows], count=len(rows))


@router.get("/tunings/{tuning_id}", response_model=TuningOut,
            responses={404: {"model": Problem}}, summary="a tuning's generations and result")
async def show(
    tuning_id: str,
    _: ReadAccess,
    svc: ServicesDep,
) -> TuningOut:
    return _out(await svc.in_thread(TuningStore(svc.store).get, tuning_id))
