"""``/campaigns``: submit, list, show, cancel and delete campaigns."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response, status
from fastapi.responses import JSONResponse

from campaigns.orchestrate import SubmitLimits, submit_campaign, submit_campaign_once
from service.api.auth import client_identity
from service.api.deps import ReadAccess, ServicesDep, WriteAccess, check_page
from service.api.schemas import API_PREFIX, CampaignOut, CampaignPage, Problem, State
from service.api.submit import BodyError, build_spec, parse_body
from service.version import version

router = APIRouter(tags=["campaigns"])

_SPEC_SCHEMA = {
    "oneOf": [
        {"$ref": "#/components/schemas/CampaignSpec"},
        {
            "type": "object",
            "required": ["preset"],
            "properties": {"preset": {"type": "string", "description": "GET /presets"}},
            "additionalProperties": True,
            "description": "a preset spec; every other key overrides that field",
        },
    ]
}
SUBMIT_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {"schema": _SPEC_SCHEMA},
            "application/yaml": {"schema": {"type": "string"}},
        },
    }
}
ERRORS = {404: {"model": Problem, "description": "no such campaign"}}


@router.post(
    "/campaigns", status_code=status.HTTP_202_ACCEPTED, response_model=CampaignOut,
    openapi_extra=SUBMIT_BODY,
    responses={409: {"model": Problem}, 413: {"model": Problem}, 415: {"model": Problem},
               429: {"model": Problem}},
    summary="submit a campaign (a spec, or a preset with overrides)",
)
async def submit(
    request: Request,
    response: Response,
    _: WriteAccess,
    svc: ServicesDep,
    idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
) -> CampaignOut:
    raw = await request.body()
    settings = svc.settings
    try:
        data = parse_body(raw, request.headers.get("content-type"), settings)
        spec = await svc.in_thread(build_spec, data, svc.store, settings)
    except BodyError as exc:
        return JSONResponse({"detail": exc.detail}, status_code=exc.status)
    created = True
    limits = SubmitLimits(client_identity(request), settings.max_queued_per_key,
                          settings.max_submissions_per_hour)
    if idempotency_key:
        rec, created = await svc.in_thread(submit_campaign_once, svc.store, spec,
                                           code_version=version(), key=idempotency_key,
                                           max_queued=settings.max_queued, limits=limits)
    else:
        rec = await svc.in_thread(submit_campaign, svc.store, spec, code_version=version(),
                                  max_queued=settings.max_queued, limits=limits)
    if created:
        svc.runner.notify()
    response.headers["Location"] = f"{API_PREFIX}/campaigns/{rec.id}"
    return svc.out(rec, with_spec=True)


@router.get("/campaigns", response_model=CampaignPage, summary="campaigns, newest first")
def list_campaigns(
    _: ReadAccess,
    svc: ServicesDep,
    state: Annotated[list[State] | None, Query(description="repeatable")] = None,
    name: Annotated[str | None, Query(max_length=200, description="substring")] = None,
    offset: Annotated[int, Query(ge=0, le=2**31)] = 0,
    limit: Annotated[int, Query(ge=1)] = 50,
) -> CampaignPage:
    check_page(limit, svc.settings)
    rows, total = svc.store.list_campaigns(state=state or None, name=name or None,
                                           offset=offset, limit=limit)
    return CampaignPage(items=[svc.out(r) for r in rows],
                        total=total, offset=offset, limit=limit)


@router.get("/campaigns/{campaign_id}", response_model=CampaignOut, responses=ERRORS,
            summary="state, counts, rate, ETA, timestamps and error of one campaign")
def get_campaign(
    campaign_id: str,
    _: ReadAccess,
    svc: ServicesDep,
) -> CampaignOut:
    rec = svc.store.get_campaign(campaign_id)
    return svc.out(rec, with_spec=True)


@router.post("/campaigns/{campaign_id}/cancel", status_code=status.HTTP_202_ACCEPTED,
             response_model=CampaignOut, responses={**ERRORS, 409: {"model": Problem}},
             summary="cancel (finished chunks are kept; the state ends cancelled)")
def cancel(
    campaign_id: str,
    _: WriteAccess,
    svc: ServicesDep,
) -> CampaignOut:
    rec = svc.store.request_cancel(campaign_id)
    return svc.out(rec)


@router.delete("/campaigns/{campaign_id}", status_code=status.HTTP_204_NO_CONTENT,
               responses={**ERRORS, 409: {"model": Problem, "description": "still running"}},
               summary="delete a campaign and its results (refused while it runs)")
def delete(
    campaign_id: str,
    _: WriteAccess,
    svc: ServicesDep,
) -> Response:
    svc.store.delete_campaign(campaign_id)
    svc.cache.forget(campaign_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/campaigns/{campaign_id}/resume", status_code=status.HTTP_202_ACCEPTED,
             response_model=CampaignOut, responses={**ERRORS, 409: {"model": Problem}},
             summary="resume a failed or cancelled campaign (its done chunks are kept)")
def resume(
    campaign_id: str,
    _: WriteAccess,
    svc: ServicesDep,
) -> CampaignOut:
    rec = svc.store.reopen_campaign(campaign_id)
    svc.cache.forget(campaign_id)
    svc.runner.notify()
    return svc.out(rec)
