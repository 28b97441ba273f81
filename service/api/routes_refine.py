"""``POST /campaigns/{id}/refine``: a linked campaign concentrated where the campaign is stable
or undecided (campaigns.refine), queued and run by the service like any submission."""

from __future__ import annotations

from fastapi import APIRouter, Response, status
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from campaigns.refine_submit import submit_refinement
from service.api.deps import ServicesDep, WriteAccess
from service.api.schemas import API_PREFIX, CampaignOut, Problem, campaign_out
from service.version import version

router = APIRouter(tags=["campaigns"])


class RefineIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    n: int = Field(ge=1, le=1_000_000, description="realisations of the refinement")
    share: float = Field(0.5, gt=0, lt=1, description="share drawn inside the focus box")


@router.post("/campaigns/{campaign_id}/refine", status_code=status.HTTP_202_ACCEPTED,
             response_model=CampaignOut,
             responses={404: {"model": Problem, "description": "no such campaign"},
                        409: {"model": Problem, "description": "cannot be refined"},
                        429: {"model": Problem}},
             summary="queue a linked campaign concentrated where this one is stable or "
                     "undecided (importance weighted; rates in its summary's weighted block)")
async def refine(
    campaign_id: str,
    body: RefineIn,
    response: Response,
    _: WriteAccess,
    svc: ServicesDep,
) -> CampaignOut:
    rec = await svc.in_thread(svc.store.get_campaign, campaign_id)
    try:
        new = await svc.in_thread(submit_refinement, svc.store, rec, body.n, share=body.share,
                                  code_version=version(), max_queued=svc.settings.max_queued)
    except ValueError as exc:
        return JSONResponse({"detail": f"campaign {rec.id}: {exc}"}, status_code=409)
    svc.runner.notify()
    response.headers["Location"] = f"{API_PREFIX}/campaigns/{new.id}"
    return campaign_out(new, svc.runner.live(new.id), with_spec=True)
