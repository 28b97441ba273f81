"""The dashboard: its read endpoints (``/campaigns/{id}/points``,
``/campaigns/{id}/realisations/{index}``) and its static pages under ``/dashboard/``.

The pages are plain ES modules, CSS and hand-written SVG charts shipped in the package
(``service/dashboard/``); they load nothing from other hosts. The pages themselves hold no
data and need no key; every request they make goes through the REST API with the key the user
entered (``X-API-Key``), under the API's usual rules.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, FastAPI, HTTPException, Query, Request
from fastapi.responses import RedirectResponse
from fastapi.staticfiles import StaticFiles

from campaigns.views import ViewError, realisation_detail, sample_points
from service.api.auth import client_identity
from service.api.deps import ReadAccess, ServicesDep
from service.api.schemas import Problem

router = APIRouter(tags=["dashboard"])
ASSETS = Path(__file__).resolve().parent.parent / "dashboard"
DASHBOARD_PATH = "/dashboard"
ERRORS = {404: {"model": Problem, "description": "no such campaign or realisation"},
          422: {"model": Problem, "description": "a column the campaign does not have"}}


def _view_error(where: str, exc: ViewError) -> HTTPException:
    return HTTPException(422, [{"loc": [where, exc.field], "msg": str(exc), "type": "value_error"}])


@router.get("/campaigns/{campaign_id}/points", responses=ERRORS,
            summary="a columnar sample of result points (parameters, mu_ts, verdict)")
def points(
    campaign_id: str,
    _: ReadAccess,
    svc: ServicesDep,
    columns: Annotated[list[str] | None, Query(max_length=100,
                                               description="repeatable; default: all")] = None,
    limit: Annotated[int, Query(ge=1, le=50_000)] = 5000,
) -> dict:
    rec = svc.store.get_campaign(campaign_id)
    key = (rec.id, rec.state, rec.chunks_done, rec.chunks_failed, "points",
           tuple(columns or ()), limit)
    try:
        return svc.cache.get(key, lambda: sample_points(svc.store, rec, columns, limit))
    except ViewError as exc:
        raise _view_error("query", exc) from None


@router.get("/campaigns/{campaign_id}/realisations/{index}", responses=ERRORS,
            summary="re-simulate one realisation: trajectories at the converter buses, "
                    "eigenvalues, the T_min bounds")
async def realisation(
    campaign_id: str,
    index: int,
    request: Request,
    _: ReadAccess,
    svc: ServicesDep,
    max_points: Annotated[int, Query(ge=10, le=20_000)] = 2000,
) -> dict:
    rec = await svc.in_thread(svc.store.get_campaign, campaign_id)
    key = (rec.id, "realisation", index, max_points)  # a done row never changes
    cached = svc.cache.peek(key)
    if cached is not None:
        return cached
    try:  # on the bounded re-simulation pool, a few per key (429 beyond)
        return await svc.resim.run(client_identity(request), lambda: svc.cache.get(
            key, lambda: realisation_detail(svc.store, rec, index, max_points)))
    except ViewError as exc:  # no such realisation (yet)
        raise HTTPException(404, str(exc)) from None


def mount_dashboard(app: FastAPI) -> None:
    """Serve the pages at ``/dashboard/`` (``/`` and ``/dashboard`` redirect there)."""

    @app.get("/", include_in_schema=False)
    def root() -> RedirectResponse:
        return RedirectResponse(f"{DASHBOARD_PATH}/")

    app.mount(DASHBOARD_PATH, StaticFiles(directory=ASSETS, html=True), name="dashboard")
