"""``/cases`` (list, upload), ``/presets`` and ``/health``."""

from __future__ import annotations

import asyncio
import functools
import json
from dataclasses import asdict

from fastapi import APIRouter, HTTPException, Request, Response, status
from fastapi.responses import JSONResponse
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException

from campaigns.cases import (
    CaseFormatError,
    CaseUploadError,
    case_info,
    case_infos,
    readable_formats,
    upload_case,
)
from campaigns.spec import preset_spec_names, spec_from_preset
from service.api.auth import has_valid_key
from service.api.deps import ReadAccess, Services, ServicesDep, WriteAccess
from service.api.schemas import (
    API_PREFIX,
    CaseList,
    CaseOut,
    DatabaseCheck,
    Health,
    PresetList,
    PresetOut,
    Problem,
    SchedulerCheck,
)

router = APIRouter()
HEALTH_TIMEOUT_S = 5.0

UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {"type": "string", "format": "binary",
                                 "description": "the case file (.json; .m, .raw when a loader "
                                                "is installed)"},
                        "dyr": {"type": "string", "format": "binary",
                                "description": "the .dyr file that goes with a .raw"},
                    },
                }
            }
        },
    }
}


@router.get("/cases", response_model=CaseList, tags=["cases"],
            summary="built-in and uploaded cases (their id goes in a spec's grid.case)")
def list_cases(_: ReadAccess, svc: ServicesDep) -> CaseList:
    return CaseList(items=[CaseOut(**asdict(c)) for c in case_infos(svc.store)],
                    formats=readable_formats())


@router.get("/cases/{case_id}", response_model=CaseOut, tags=["cases"],
            responses={404: {"model": Problem}}, summary="one case")
def get_case(case_id: str, _: ReadAccess, svc: ServicesDep) -> CaseOut:
    return CaseOut(**asdict(case_info(svc.store, case_id)))


@router.delete("/cases/{case_id}", status_code=status.HTTP_204_NO_CONTENT, tags=["cases"],
               responses={404: {"model": Problem},
                          409: {"model": Problem, "description": "a campaign uses it"}},
               summary="delete an uploaded case (refused while a stored campaign uses it)")
def delete_case(case_id: str, _: WriteAccess, svc: ServicesDep) -> Response:
    svc.store.delete_case(case_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _too_large(settings, size: int | None = None) -> JSONResponse:
    got = f"{size} bytes" if size is not None else "the upload"
    return JSONResponse({"detail": f"{got} is over this server's limit of "
                                   f"{settings.max_upload_bytes} bytes (max_upload_bytes)"},
                        status_code=413)


def _field_error(name: str, msg: str) -> JSONResponse:
    return JSONResponse({"detail": [{"loc": ["body", name], "msg": msg, "type": "value_error"}]},
                        status_code=422)


@router.post("/cases", status_code=status.HTTP_201_CREATED, response_model=CaseOut,
             tags=["cases"], openapi_extra=UPLOAD_BODY,
             responses={413: {"model": Problem}, 415: {"model": Problem}},
             summary="upload a case file (validated by its loader and a power flow)")
async def post_case(request: Request, response: Response,
                    _: WriteAccess,
                    svc: ServicesDep):
    limit = svc.settings.max_upload_bytes
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit + 64 * 1024:  # form overhead
        return _too_large(svc.settings, int(declared))
    media = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    if media != "multipart/form-data":
        return JSONResponse({"detail": f"content type {media or 'none'!r} is not accepted; send "
                                       "multipart/form-data with a field 'file'"},
                            status_code=415)
    try:
        form = await request.form(max_files=2, max_fields=4, max_part_size=limit)
    except MultiPartException as exc:
        if "size" in str(exc).lower():
            return _too_large(svc.settings)
        return _field_error("file", f"the form cannot be read: {exc}")
    files = {}
    for name in ("file", "dyr"):
        item = form.get(name)
        if item is None:
            continue
        if not isinstance(item, UploadFile):
            return _field_error(name, "expected a file")
        content = await item.read(limit + 1)
        files[name] = (item.filename or "", content)
    if "file" not in files:
        return _field_error("file", "field required: the case file")
    size = sum(len(c) for _, c in files.values())
    if size > limit:
        return _too_large(svc.settings)
    stored = await svc.in_thread(svc.store.total_case_bytes)
    total_limit = svc.settings.max_uploads_total_bytes
    if stored + size > total_limit:
        return JSONResponse({"detail": f"the uploaded cases take {stored} bytes; {size} more "
                                       f"is over this server's limit of {total_limit} bytes "
                                       "(max_uploads_total_bytes): delete some (DELETE "
                                       "/cases/{id})"}, status_code=413)
    try:
        info = await svc.in_thread(upload_case, svc.store, *files["file"], files.get("dyr"))
    except CaseFormatError as exc:
        return JSONResponse({"detail": str(exc)}, status_code=415)
    except CaseUploadError as exc:
        return _field_error("file", str(exc))
    response.headers["Location"] = f"{API_PREFIX}/cases/{info.id}"
    return CaseOut(**asdict(info))


@router.get("/presets", response_model=PresetList, tags=["presets"],
            summary="the shipped campaign specs (submit one with {\"preset\": NAME})")
def presets(_: ReadAccess) -> PresetList:
    return _presets()


@functools.cache
def _presets() -> PresetList:
    """The shipped specs (package data: they do not change while the service runs)."""
    return PresetList(items=[PresetOut(name=n, spec=json.loads(spec_from_preset(n).to_json()))
                             for n in preset_spec_names()])


def _db_check(svc: Services):
    svc.store.list_campaigns(limit=1)
    return svc.store.write_status()


def _scheduler_check(svc: Services) -> int:
    info = svc.client.scheduler_info(n_workers=-1)
    return len(info.get("workers", {}))


@router.get("/health", response_model=Health, tags=["health"],
            responses={503: {"model": Health}},
            summary="the database and the dask scheduler (no key needed)")
async def health(request: Request):
    svc: Services | None = getattr(request.app.state, "services", None)
    if svc is None:
        raise HTTPException(503, "the service is starting or stopping")
    problems: list[str] = []
    db = DatabaseCheck(ok=True)
    try:
        writes = await asyncio.wait_for(svc.in_thread(_db_check, svc), HEALTH_TIMEOUT_S)
        db.writable = writes.ok
        if not writes.ok:
            db.detail = writes.detail
            problems.append(f"the database does not take writes: {writes.detail}")
    except Exception as exc:
        db.ok, db.detail = False, f"{type(exc).__name__}: {exc}"[:300]
    sched = SchedulerCheck(ok=True, address=svc.client.scheduler.address
                           if has_valid_key(request) else None)
    try:
        sched.workers = await asyncio.wait_for(svc.in_thread(_scheduler_check, svc),
                                               HEALTH_TIMEOUT_S)
        if svc.client.status != "running":
            raise RuntimeError(f"dask client is {svc.client.status}")
        if not sched.workers:
            problems.append("the dask cluster has no worker")
    except Exception as exc:
        sched.ok, sched.detail = False, f"{type(exc).__name__}: {exc}"[:300]
    if svc.runner.has_unsettled():
        problems.append("a failed campaign's state is not stored yet")
    ok = db.ok and sched.ok
    status_ = "unavailable" if not ok else "degraded" if problems else "ok"
    body = Health(status=status_, problems=problems, database=db, scheduler=sched,
                  running=len(svc.runner.running()))
    return JSONResponse(body.model_dump(mode="json"), status_code=200 if ok else 503)
