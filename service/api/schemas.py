"""Response bodies of the REST API (pydantic), and their construction from storage records."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

from campaigns.runner import LiveProgress
from storage.repository import CampaignRecord

State = Literal["queued", "running", "completed", "failed", "cancelling", "cancelled"]
API_PREFIX = "/api/v1"


class Counts(BaseModel):
    total: int = Field(description="realisations asked for")
    done: int = Field(description="realisations in finished chunks")
    stable: int
    unstable: int = Field(description="realisations not stable, numerical failures included "
                                      "(done = stable + unstable)")
    failed: int = Field(description="realisations whose simulation failed numerically "
                                    "(counted in unstable too)")
    simulated: int = Field(description="realisations simulated so far, the chunks still "
                                       "running included (estimated from the share of t_end "
                                       "they integrated; equal to done when none runs)")


class ChunkCounts(BaseModel):
    total: int
    done: int
    failed: int = Field(description="chunks whose task failed (not in counts.done)")


class Links(BaseModel):
    self: str
    events: str
    results: str
    summary: str
    report: str
    cancel: str
    resume: str


class CampaignOut(BaseModel):
    id: str
    name: str
    state: State
    counts: Counts
    chunks: ChunkCounts
    progress: float = Field(description="counts.simulated / counts.total, in [0, 1]")
    realisations_per_s: float | None = Field(
        description="while running: over this run; after it: over the runs' wall time")
    eta_s: float | None = Field(description="seconds left (running campaigns)")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    wall_s: float = Field(description="summed wall time of the runs that ended, s")
    error: str | None
    spec_hash: str
    code_version: str
    links: Links
    spec: dict[str, Any] | None = Field(None, description="the spec (GET /campaigns/{id})")


class CampaignPage(BaseModel):
    items: list[CampaignOut]
    total: int
    offset: int
    limit: int


class ResultsPage(BaseModel):
    items: list[dict[str, Any]]
    total: int = Field(description="rows matching the filters")
    offset: int
    limit: int
    columns: list[str]


class CaseOut(BaseModel):
    id: str = Field(description="built-in name or upload id; use it as grid.case in a spec")
    name: str
    source: Literal["builtin", "uploaded"]
    format: str
    buses: int
    generators: int
    branches: int
    loads: int
    filename: str | None = None
    size: int | None = None
    created_at: str | None = None


class CaseList(BaseModel):
    items: list[CaseOut]
    formats: list[str] = Field(description="file suffixes this server can read")


class PresetOut(BaseModel):
    name: str
    spec: dict[str, Any]


class PresetList(BaseModel):
    items: list[PresetOut]


class Check(BaseModel):
    ok: bool
    detail: str | None = None


class SchedulerCheck(Check):
    address: str | None = None
    workers: int | None = None


class DatabaseCheck(Check):
    writable: bool | None = Field(None, description="the data directory takes writes")


class Health(BaseModel):
    status: Literal["ok", "degraded", "unavailable"] = Field(
        description="ok; degraded (200): the database does not take writes, no dask worker, "
                    "or a failure not yet stored; unavailable (503): the database cannot be "
                    "read or the scheduler does not answer")
    problems: list[str] = Field(default_factory=list, description="why not ok")
    database: DatabaseCheck
    scheduler: SchedulerCheck
    running: int = Field(description="campaigns running in this process (ids need a key)")


class Problem(BaseModel):
    detail: Any


def _finite(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None


def campaign_out(rec: CampaignRecord, live: LiveProgress | None, *,
                 with_spec: bool = False, unsettled: str | None = None) -> CampaignOut:
    """The campaign as the API shows it. ``unsettled``: the error of a run that failed while
    the database refused writes (the stored state is still active): shown as ``failed``."""
    base = f"{API_PREFIX}/campaigns/{rec.id}"
    rate = eta = None
    simulated = rec.done
    state, error = rec.state, rec.error
    if unsettled is not None and rec.state in ("running", "cancelling"):
        state = "failed"
        error = f"{unsettled} (not stored yet: the database refuses writes)"
    elif rec.state in ("running", "cancelling"):
        if live is not None:
            rate, eta = _finite(live.rate), _finite(live.eta_s)
            if live.simulated is not None:
                simulated = min(rec.total, max(rec.done, live.simulated))
        elif rec.started_at is not None and rec.done:
            elapsed = (datetime.now(UTC) - rec.started_at).total_seconds()
            rate = rec.done / elapsed if elapsed > 0 else None
    elif rec.wall_s > 0 and rec.done:
        rate = rec.done / rec.wall_s
    return CampaignOut(
        id=rec.id, name=rec.name, state=state,
        counts=Counts(total=rec.total, done=rec.done, stable=rec.stable,
                      unstable=rec.unstable + rec.failed, failed=rec.failed,
                      simulated=simulated),
        chunks=ChunkCounts(total=rec.n_chunks, done=rec.chunks_done, failed=rec.chunks_failed),
        progress=simulated / rec.total if rec.total else 1.0, realisations_per_s=rate,
        eta_s=eta,
        created_at=rec.created_at, started_at=rec.started_at, finished_at=rec.finished_at,
        wall_s=rec.wall_s, error=error, spec_hash=rec.spec_hash,
        code_version=rec.code_version,
        links=Links(self=base, events=f"{base}/events", results=f"{base}/results",
                    summary=f"{base}/summary", report=f"{base}/report", cancel=f"{base}/cancel",
                    resume=f"{base}/resume"),
        spec=json.loads(rec.spec_json) if with_spec else None,
    )
