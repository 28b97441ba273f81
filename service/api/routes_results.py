"""``/campaigns/{id}/results``, ``/summary`` and ``/report``: what a campaign produced so far
(its done chunks)."""

from __future__ import annotations

import io
import math
import threading
from collections.abc import Iterator
from typing import Annotated, Literal

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import HTMLResponse, StreamingResponse

from campaigns.analysis import jsonable
from campaigns.products import campaign_report, campaign_summary
from campaigns.stored import campaign_facts
from service.api.deps import ReadAccess, ServicesDep, check_page
from service.api.schemas import Problem, ResultsPage
from storage import Store
from storage.links import linked_states
from storage.repository import CampaignRecord

router = APIRouter(tags=["results"])
ERRORS = {404: {"model": Problem, "description": "no such campaign"}}
NO_ROWS = {409: {"model": Problem, "description": "no finished chunk yet"}}
RANGE_HELP = ("NAME:LOW:HIGH keeps rows with LOW <= NAME <= HIGH (either bound may be empty); "
              "NAME is a sampled parameter column (e.g. M22, M22@bus3), a sign column or mu_ts; "
              "repeatable")
VERDICTS = {"stable": ("stable", True), "unstable": ("stable", False), "failed": ("sim_ok", False)}
_REPORT_LOCK = threading.Lock()  # one report rendered at a time (matplotlib, CPU)


def _bad_query(name: str, msg: str) -> HTTPException:
    return HTTPException(422, [{"loc": ["query", name], "msg": msg, "type": "value_error"}])


def _filter(store: Store, rec: CampaignRecord, verdict: str | None, ranges: list[str]):
    allowed = campaign_facts(store, rec).filter_columns  # stored: the case is not opened
    expr = None

    def both(e):
        return e if expr is None else expr & e

    if verdict is not None:
        col, value = VERDICTS[verdict]
        expr = both(ds.field(col) == value)
    for text in ranges:
        parts = text.rsplit(":", 2)
        if len(parts) != 3:
            raise _bad_query("range", f"{text!r}: expected NAME:LOW:HIGH")
        name, low, high = parts
        if name not in allowed:
            raise _bad_query("range", f"{name!r} is not a parameter column of this campaign "
                                      f"(one of {', '.join(allowed)})")
        for bound, op in ((low, "low"), (high, "high")):
            if not bound:
                continue
            try:
                value = float(bound)
            except ValueError:
                raise _bad_query("range", f"{text!r}: {op} {bound!r} is not a number") from None
            if not math.isfinite(value):
                raise _bad_query("range", f"{text!r}: {op} must be finite")
            field = ds.field(name)
            expr = both(field >= value if op == "low" else field <= value)
    return expr


@router.get(
    "/campaigns/{campaign_id}/results",
    response_model=ResultsPage,
    responses={**ERRORS, 200: {"content": {"text/csv": {}, "application/vnd.apache.parquet": {}},
                               "description": "a page of rows (JSON), or the table as a file"}},
    summary="result rows (paginated JSON), or the whole table as CSV or Parquet",
)
def results(
    campaign_id: str,
    _: ReadAccess,
    svc: ServicesDep,
    verdict: Annotated[Literal["stable", "unstable", "failed"] | None, Query()] = None,
    range: Annotated[list[str] | None, Query(description=RANGE_HELP, max_length=50)] = None,
    format: Annotated[Literal["json", "csv", "parquet"], Query()] = "json",
    offset: Annotated[int, Query(ge=0, le=2**31)] = 0,
    limit: Annotated[int, Query(ge=1)] = 100,
):
    rec = svc.store.get_campaign(campaign_id)
    check_page(limit, svc.settings)
    expr = _filter(svc.store, rec, verdict, range or [])
    if format in ("csv", "parquet"):  # streamed, a few chunk files at a time
        tables = svc.store.iter_results(rec.id, filters=expr)
        body, media = (_csv(tables), "text/csv") if format == "csv" else \
            (_parquet(tables), "application/vnd.apache.parquet")
        return StreamingResponse(body, media_type=media, headers={
            "Content-Disposition": f'attachment; filename="campaign-{rec.id}.{format}"'})
    df = svc.store.read_results(rec.id, filters=expr)
    page = df.iloc[offset: offset + limit]
    return ResultsPage(items=jsonable(page.to_dict("records")), total=len(df), offset=offset,
                       limit=limit, columns=[str(c) for c in df.columns])


def _csv(tables: Iterator[pa.Table]) -> Iterator[str]:
    """CSV text, the header with the first batch (as ``DataFrame.to_csv(index=False)``)."""
    first = True
    for table in tables:
        yield table.to_pandas().to_csv(index=False, header=first)
        first = False
    if first:  # no file at all
        yield pd.DataFrame().to_csv(index=False)


class _Sink(io.RawIOBase):
    """A write-only stream whose bytes are taken away as they come (Parquet's writer only
    appends)."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._written = 0

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:
        self._parts.append(bytes(b))
        self._written += len(b)
        return len(b)

    def tell(self) -> int:
        return self._written

    def take(self) -> bytes:
        out, self._parts = b"".join(self._parts), []
        return out


def _parquet(tables: Iterator[pa.Table]) -> Iterator[bytes]:
    """One Parquet file, a row group per batch, its bytes sent as each batch is written."""
    sink, writer = _Sink(), None
    for table in tables:
        if writer is None:
            writer = pq.ParquetWriter(sink, table.schema)
        writer.write_table(table)
        yield sink.take()
    if writer is None:  # no file at all: an empty table
        pq.write_table(pa.Table.from_pandas(pd.DataFrame(), preserve_index=False), sink)
    else:
        writer.close()
    yield sink.take()


def _key(rec: CampaignRecord, *extra, linked: tuple = ()) -> tuple:
    return (rec.id, rec.state, rec.chunks_done, rec.chunks_failed, linked, *extra)


def _has_rows(rec: CampaignRecord) -> None:
    if not rec.done:
        raise HTTPException(409, f"campaign {rec.id} has no finished chunk yet ({rec.state})")


@router.get("/campaigns/{campaign_id}/summary", responses={**ERRORS, **NO_ROWS},
            summary="unstable rates per bin, top configurations, recommended ranges (JSON)")
def summary(
    campaign_id: str,
    _: ReadAccess,
    svc: ServicesDep,
    bins: Annotated[int, Query(ge=1, le=200)] = 20,
    top_n: Annotated[int, Query(ge=1, le=100)] = 5,
    threshold: Annotated[float, Query(ge=0.0, le=1.0)] = 0.05,
) -> dict:
    rec = svc.store.get_campaign(campaign_id)
    _has_rows(rec)
    return svc.cache.get(_key(rec, "summary", bins, top_n, threshold,
                              linked=linked_states(svc.store, rec.id)), lambda: campaign_summary(
        svc.store, rec, bins=bins, top_n=top_n, threshold=threshold))


@router.get("/campaigns/{campaign_id}/report", response_class=HTMLResponse,
            responses={**ERRORS, **NO_ROWS}, summary="the self-contained HTML report")
def report(
    campaign_id: str,
    _: ReadAccess,
    svc: ServicesDep,
) -> HTMLResponse:
    rec = svc.store.get_campaign(campaign_id)
    _has_rows(rec)

    def build() -> str:
        with _REPORT_LOCK:
            return campaign_report(svc.store, rec)

    return HTMLResponse(svc.cache.get(_key(rec, "report", linked=linked_states(
        svc.store, rec.id, same_name=rec.name)), build))
