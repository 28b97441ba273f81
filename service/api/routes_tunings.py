"""``/tunings``: minimise mu_ts subject to the stability criteria (campaigns.tune: Optuna, one
batch of realisations per generation). Each generation is queued as a campaign and run by the
service's own runner, on its dask cluster and storage, like any submission; the tuning itself
lives in this process (``GET /tunings/{id}`` while the service runs; its generations stay in
the store, linked by ``origin: {campaign: TUNING_ID, kind: "tune"}``).
"""

from __future__ import annotations

import threading
import time
import uuid
from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response, status
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from campaigns.orchestrate import submit_campaign
from campaigns.spec import CampaignSpec
from campaigns.tune import tune
from service.api.deps import ReadAccess, Services, ServicesDep, WriteAccess
from service.api.schemas import API_PREFIX, Problem
from service.api.submit import BodyError, build_spec
from service.version import version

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


def _registry(request: Request) -> dict[str, dict[str, Any]]:
    if not hasattr(request.app.state, "tunings"):
        request.app.state.tunings = {}
    return request.app.state.tunings


def _run_generation(svc: Services, spec: CampaignSpec):
    rec = submit_campaign(svc.store, spec, code_version=version())
    svc.runner.notify()
    while (rec := svc.store.get_campaign(rec.id)).state not in ENDED:
        time.sleep(POLL_S)
    return rec


def _worker(svc: Services, entry: dict[str, Any], spec: CampaignSpec, body: TuningIn) -> None:
    try:
        entry["result"] = tune(svc.store, spec, body.budget,
                               lambda s: _run_generation(svc, s), batch=body.batch,
                               tuning_id=entry["id"], on_generation=entry["generations"].append)
        entry["state"] = "completed"
    except Exception as exc:  # reported through GET /tunings/{id}
        entry["state"], entry["error"] = "failed", f"{type(exc).__name__}: {exc}"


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
    entry = {"id": uuid.uuid4().hex, "state": "running", "budget": body.budget,
             "generations": [], "result": None, "error": None}
    _registry(request)[entry["id"]] = entry
    threading.Thread(target=_worker, args=(svc, entry, spec, body), daemon=True,
                     name=f"tuning-{entry['id'][:8]}").start()
    response.headers["Location"] = f"{API_PREFIX}/tunings/{entry['id']}"
    return TuningOut(**entry)


@router.get("/tunings/{tuning_id}", response_model=TuningOut,
            responses={404: {"model": Problem}}, summary="a tuning's generations and result")
def show(
    tuning_id: str,
    request: Request,
    _: ReadAccess,
) -> TuningOut:
    entry = _registry(request).get(tuning_id)
    if entry is None:
        raise HTTPException(404, f"no tuning {tuning_id} in this service process")
    return TuningOut(**{**entry, "generations": list(entry["generations"])})
