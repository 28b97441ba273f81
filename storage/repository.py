"""Campaigns and their chunks: the one place that reads and writes them.

API shape: a small :class:`Store` that wraps the engine and the data folder (the folder holds the
database file and the Parquet results, so deleting a campaign can delete both). Every method is
one transaction of its own (writes take the write lock up front, ``BEGIN IMMEDIATE``) and returns
frozen dataclasses (:class:`CampaignRecord`, :class:`ChunkRecord`), never ORM objects.

Single writer: the orchestrating process is the only one that writes while a campaign runs;
other processes (``gsc campaign list``) may read at any time (WAL).

Campaign states and the legal transitions (:data:`TRANSITIONS`)::

    queued     -> running | cancelled | failed
    running    -> running (a new orchestrator takes over after a crash) | completed | failed
                  | cancelling | cancelled
    cancelling -> cancelled | completed | failed
    failed     -> running | queued   (resume; queued: :meth:`Store.reopen_campaign`)
    cancelled  -> running | queued   (resume)
    completed  -> (final)

``completed`` also needs every chunk finished (``done``, or ``failed`` and given up on). A
campaign left ``running`` by a dead orchestrator can be resumed (``running -> running``) or
closed (``-> failed``).

Chunks: ``pending -> running -> done | failed``; ``failed -> running`` (retry); ``done`` is final
(recording a done chunk again changes nothing). The campaign's counts (``done``, ``stable``,
``unstable``, ``failed`` realisations, ``chunks_done``, ``chunks_failed``) are recomputed from its
chunk rows in the transaction that records a chunk.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Literal

import pandas as pd
import pyarrow as pa
from sqlalchemy import Engine, case, delete, func, insert, select, text, update
from sqlalchemy import exc as sa_exc
from sqlalchemy.orm import Session

from storage import casefiles, parquet
from storage.db import StorageError, create_schema, make_engine, session_factory
from storage.parquet import Filters, validate_campaign_id
from storage.tables import (
    CAMPAIGN_STATES,
    CHUNK_STATES,
    Campaign,
    Chunk,
    IdempotencyKey,
    SpecFactsRow,
    UploadedCase,
)

DB_FILENAME = "campaigns.sqlite"
MAX_ATTEMPTS = 2  # a chunk that failed this many times is given up on
MAX_LIMIT = 1000
MAX_NAME_LENGTH = 200  # characters of a campaign name

TRANSITIONS: dict[str, frozenset[str]] = {
    "queued": frozenset({"running", "cancelled", "failed"}),
    "running": frozenset({"running", "completed", "failed", "cancelling", "cancelled"}),
    "cancelling": frozenset({"cancelled", "completed", "failed"}),
    "failed": frozenset({"running", "queued"}),
    "cancelled": frozenset({"running", "queued"}),
    "completed": frozenset(),
}
ACTIVE_STATES = frozenset({"running", "cancelling"})
_ENDED_STATES = frozenset({"completed", "failed", "cancelled"})


class NotFound(StorageError, LookupError):  # noqa: N818  (the name the API promises)
    """No campaign (or chunk) with this id; the message names it."""


class InvalidTransition(StorageError):  # noqa: N818
    """A state change that the state machine forbids; the message names both states."""


class CampaignBusyError(StorageError):
    """An operation refused because the campaign is running (or cancelling)."""


class IdempotencyConflict(StorageError):  # noqa: N818
    """An idempotency key used again for a different request."""


class DatabaseUnavailable(StorageError):  # noqa: N818
    """The database cannot be read or written (a read-only file or file system, a full disk,
    a locked or broken file); the message names the operation and SQLite's reason."""


@dataclass(frozen=True)
class WriteStatus:
    """Whether the data directory takes writes: ``ok``, and ``detail`` saying why not."""

    ok: bool
    detail: str | None = None


MIN_FREE_BYTES = 1 << 20  # a data directory with less free space is reported not writable


@dataclass(frozen=True)
class CampaignRecord:
    id: str
    name: str
    spec_json: str
    spec_hash: str
    code_version: str
    state: str
    total: int
    chunk_size: int
    n_chunks: int
    done: int  # realisations in done chunks
    stable: int
    unstable: int
    failed: int  # realisations whose simulation failed numerically
    chunks_done: int
    chunks_failed: int  # chunks whose task failed (their realisations are not in ``done``)
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    error: str | None
    wall_s: float  # summed over the runs that ended (resume adds up)

    @property
    def progress(self) -> float:
        """``done / total``, in [0, 1]."""
        return self.done / self.total

    @property
    def is_active(self) -> bool:
        """Running or cancelling (an orchestrator owns it, or died owning it)."""
        return self.state in ACTIVE_STATES

    def chunk_range(self, index: int) -> range:
        """The realisation indexes of chunk ``index``."""
        if not 0 <= index < self.n_chunks:
            raise NotFound(f"campaign {self.id} has no chunk {index} (it has {self.n_chunks})")
        start = index * self.chunk_size
        return range(start, min(start + self.chunk_size, self.total))


@dataclass(frozen=True)
class ChunkRecord:
    campaign_id: str
    index: int
    state: str
    attempts: int  # failed attempts so far
    rows: int
    stable: int
    unstable: int
    failed: int
    error: str | None
    started_at: datetime | None
    finished_at: datetime | None
    wall_s: float | None


@dataclass(frozen=True)
class CaseRecord:
    """An uploaded case: its files are ``<data_dir>/cases/<id><suffix>`` (and companions)."""

    id: str
    name: str
    filename: str
    suffix: str
    companions: tuple[str, ...]
    size: int
    info_json: str
    created_at: datetime


def _case_record(c: UploadedCase) -> CaseRecord:
    return CaseRecord(
        id=c.id,
        name=c.name,
        filename=c.filename,
        suffix=c.suffix,
        companions=tuple(x for x in c.companions.split(",") if x),
        size=c.size,
        info_json=c.info_json,
        created_at=c.created_at,
    )


def _key_hash(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8", "surrogatepass")).hexdigest()


def _now() -> datetime:
    return datetime.now(UTC)


def _campaign_record(c: Campaign) -> CampaignRecord:
    return CampaignRecord(
        id=c.id,
        name=c.name,
        spec_json=c.spec_json,
        spec_hash=c.spec_hash,
        code_version=c.code_version,
        state=c.state,
        total=c.total,
        chunk_size=c.chunk_size,
        n_chunks=c.n_chunks,
        done=c.done,
        stable=c.stable,
        unstable=c.unstable,
        failed=c.failed,
        chunks_done=c.chunks_done,
        chunks_failed=c.chunks_failed,
        created_at=c.created_at,
        started_at=c.started_at,
        finished_at=c.finished_at,
        error=c.error,
        wall_s=c.wall_s,
    )


def _chunk_record(c: Chunk) -> ChunkRecord:
    return ChunkRecord(
        campaign_id=c.campaign_id,
        index=c.index,
        state=c.state,
        attempts=c.attempts,
        rows=c.rows,
        stable=c.stable,
        unstable=c.unstable,
        failed=c.failed,
        error=c.error,
        started_at=c.started_at,
        finished_at=c.finished_at,
        wall_s=c.wall_s,
    )


def _sqlite_reason(exc: Exception) -> str:
    """SQLite's own message (``attempt to write a readonly database``), without the SQL."""
    orig = getattr(exc, "orig", None)
    return f"{type(orig or exc).__name__}: {orig if orig is not None else exc}"[:300]


def _positive_int(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive int, not {value!r}")
    return value


def _count(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be a non-negative int, not {value!r}")
    return value


def _seconds(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of seconds, not {value!r}") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be finite and >= 0, not {value!r}")
    return v


def _check_new_campaign(
    *, name: str, spec_json: str, spec_hash: str, code_version: str, total: int, chunk_size: int
) -> None:
    if not isinstance(name, str) or not 1 <= len(name) <= MAX_NAME_LENGTH:
        got = f"{len(name)} characters" if isinstance(name, str) else type(name).__name__
        raise ValueError(f"name must be a string of 1 to {MAX_NAME_LENGTH} characters, not {got}")
    for field, value in (
        ("spec_json", spec_json),
        ("spec_hash", spec_hash),
        ("code_version", code_version),
    ):
        if not isinstance(value, str):
            raise ValueError(f"{field} must be a string, not {type(value).__name__}")
    _positive_int("total", total)
    _positive_int("chunk_size", chunk_size)


class Store:
    """Campaign storage: the SQLite database and the Parquet results under one data folder.

    ``Store.open(data_dir)`` uses ``<data_dir>/campaigns.sqlite`` and ``<data_dir>/results/``;
    ``Store(engine, data_dir)`` takes an engine made by :func:`storage.db.make_engine` (its
    schema must exist: :func:`storage.db.create_schema`). Usable as a context manager
    (``close()`` disposes of the engine)."""

    def __init__(self, engine: Engine, data_dir: str | Path):
        self.engine = engine
        self.data_dir = Path(data_dir)
        self._read = session_factory(engine)
        self._write_sessions = session_factory(engine, write=True)
        self._last_write_error: tuple[float, str] | None = None  # (time.time(), reason)

    @classmethod
    def open(cls, data_dir: str | Path) -> Store:
        """The store of ``data_dir`` (folder, database and schema created if missing).

        A folder or database that cannot be created, opened or written raises
        :class:`DatabaseUnavailable` naming the folder and the reason (one line)."""
        data_dir = Path(data_dir)
        try:
            engine = make_engine(data_dir / DB_FILENAME)
        except OSError as exc:
            raise DatabaseUnavailable(f"{data_dir}: {exc.strerror or exc}") from None
        try:
            create_schema(engine)
        except sa_exc.DBAPIError as exc:
            engine.dispose()
            raise DatabaseUnavailable(f"{data_dir}: cannot open or write "
                                      f"{DB_FILENAME} ({_sqlite_reason(exc)})") from None
        except StorageError as exc:
            engine.dispose()
            raise DatabaseUnavailable(f"{data_dir}: {exc}") from None
        return cls(engine, data_dir)

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- transactions -------------------------------------------------------------------------

    @contextmanager
    def _write(self) -> Iterator[Session]:
        """One write transaction (``BEGIN IMMEDIATE``): committed on success, else rolled back.
        A database that refuses the write raises :class:`DatabaseUnavailable` (and is
        remembered for :meth:`write_status` until a write succeeds)."""
        try:
            with self._write_sessions() as session, session.begin():
                yield session
        except sa_exc.OperationalError as exc:
            reason = _sqlite_reason(exc)
            self._last_write_error = (time.time(), reason)
            raise DatabaseUnavailable(f"the database refused a write: {reason}") from None
        self._last_write_error = None

    @contextmanager
    def _reading(self) -> Iterator[Session]:
        """One read transaction (a consistent snapshot), rolled back at the end;
        :class:`DatabaseUnavailable` when the database cannot be read."""
        try:
            with self._read() as session, session.begin():
                yield session
        except sa_exc.OperationalError as exc:
            raise DatabaseUnavailable(f"the database cannot be read: {_sqlite_reason(exc)}") \
                from None

    def write_status(self) -> WriteStatus:
        """Whether writes can succeed, without writing: the data directory's file system is
        not read-only, has at least :data:`MIN_FREE_BYTES` free, and the last write (if any
        failed since the last success) did not fail."""
        try:
            st = os.statvfs(self.data_dir)
        except OSError as exc:
            return WriteStatus(False, f"cannot look at {self.data_dir}: {exc.strerror}")
        if st.f_flag & os.ST_RDONLY:
            return WriteStatus(False, f"{self.data_dir} is on a read-only file system")
        free = st.f_bavail * st.f_frsize
        if free < MIN_FREE_BYTES:
            return WriteStatus(False, f"{self.data_dir} has {free} bytes free (less than "
                                      f"{MIN_FREE_BYTES})")
        last = self._last_write_error
        if last is not None:
            ago = max(0.0, time.time() - last[0])
            return WriteStatus(False, f"the last write failed {ago:.0f} s ago: {last[1]}")
        return WriteStatus(True)

    @staticmethod
    def _campaign(session: Session, campaign_id: str) -> Campaign:
        validate_campaign_id(campaign_id)
        row = session.get(Campaign, campaign_id)
        if row is None:
            raise NotFound(f"no campaign with id {campaign_id!r}")
        return row

    @staticmethod
    def _chunk(session: Session, campaign: Campaign, index: int) -> Chunk:
        row = None
        if not isinstance(index, bool) and isinstance(index, int):
            row = session.get(Chunk, (campaign.id, index))
        if row is None:
            raise NotFound(
                f"campaign {campaign.id} has no chunk {index!r} (it has {campaign.n_chunks})"
            )
        return row

    @staticmethod
    def _refresh_counts(session: Session, campaign: Campaign) -> None:
        """Recompute the campaign's counts from its chunk rows (same transaction)."""
        session.flush()
        is_done = Chunk.state == "done"

        def done_sum(col: object) -> object:
            return func.coalesce(func.sum(case((is_done, col), else_=0)), 0)

        row = session.execute(
            select(
                done_sum(Chunk.rows),
                done_sum(Chunk.stable),
                done_sum(Chunk.unstable),
                done_sum(Chunk.failed),
                func.coalesce(func.sum(case((is_done, 1), else_=0)), 0),
                func.coalesce(func.sum(case((Chunk.state == "failed", 1), else_=0)), 0),
            ).where(Chunk.campaign_id == campaign.id)
        ).one()
        (
            campaign.done,
            campaign.stable,
            campaign.unstable,
            campaign.failed,
            campaign.chunks_done,
            campaign.chunks_failed,
        ) = (int(v) for v in row)

    # --- campaigns ----------------------------------------------------------------------------

    def create_campaign(
        self,
        *,
        name: str,
        spec_json: str,
        spec_hash: str,
        code_version: str,
        total: int,
        chunk_size: int,
        submitter: str | None = None,
    ) -> CampaignRecord:
        """A new ``queued`` campaign (id made by the database) with ``ceil(total / chunk_size)``
        ``pending`` chunks. ``spec_json`` is stored verbatim; ``submitter`` names who submitted
        it (for per-client limits)."""
        _check_new_campaign(name=name, spec_json=spec_json, spec_hash=spec_hash,
                            code_version=code_version, total=total, chunk_size=chunk_size)
        with self._write() as s:
            campaign_id = self._insert_campaign(
                s, name=name, spec_json=spec_json, spec_hash=spec_hash,
                code_version=code_version, total=total, chunk_size=chunk_size,
                submitter=submitter,
            )
            return _campaign_record(self._campaign(s, campaign_id))

    @staticmethod
    def _insert_campaign(s: Session, *, total: int, chunk_size: int, **fields: str | None) -> str:
        n_chunks = math.ceil(total / chunk_size)
        campaign_id = s.execute(
            insert(Campaign)
            .values(
                **fields,
                state="queued",
                total=total,
                chunk_size=chunk_size,
                n_chunks=n_chunks,
                created_at=_now(),
            )
            .returning(Campaign.id)
        ).scalar_one()
        s.execute(
            insert(Chunk),
            [{"campaign_id": campaign_id, "index": i, "state": "pending"} for i in range(n_chunks)],
        )
        return campaign_id

    def create_campaign_once(
        self, *, idempotency_key: str, request_hash: str, **fields
    ) -> tuple[CampaignRecord, bool]:
        """:meth:`create_campaign` unless ``idempotency_key`` was used before: then the campaign
        it created, and ``False``. The key is stored as its sha256; a key used before for
        another ``request_hash`` raises :class:`IdempotencyConflict`. One transaction, so two
        concurrent submissions with one key create one campaign."""
        if not isinstance(idempotency_key, str) or not idempotency_key:
            raise ValueError("idempotency_key must be a non-empty string")
        key_hash = _key_hash(idempotency_key)
        _check_new_campaign(**{k: v for k, v in fields.items() if k != "submitter"})
        with self._write() as s:
            row = s.get(IdempotencyKey, key_hash)
            if row is not None:
                if row.request_hash != request_hash:
                    raise IdempotencyConflict(
                        "this Idempotency-Key was used for a different request"
                    )
                return _campaign_record(self._campaign(s, row.campaign_id)), False
            campaign_id = self._insert_campaign(s, **fields)
            s.add(IdempotencyKey(key_hash=key_hash, request_hash=request_hash,
                                 campaign_id=campaign_id, created_at=_now()))
            s.flush()
            return _campaign_record(self._campaign(s, campaign_id)), True

    def has_idempotency_key(self, idempotency_key: str) -> bool:
        """Whether ``idempotency_key`` was used before (a retry, not a new submission)."""
        with self._reading() as s:
            return s.get(IdempotencyKey, _key_hash(idempotency_key)) is not None

    def get_campaign(self, campaign_id: str) -> CampaignRecord:
        """The campaign ``campaign_id``; :class:`NotFound` if there is none."""
        with self._reading() as s:
            return _campaign_record(self._campaign(s, campaign_id))

    def count_submitted(self, submitter: str, *, state: str | None = None,
                        since: datetime | None = None) -> int:
        """Campaigns of ``submitter`` (in ``state``, created at or after ``since``); deleted
        ones are not counted."""
        conditions = [Campaign.submitter == submitter]
        if state is not None:
            conditions.append(Campaign.state == state)
        if since is not None:
            conditions.append(Campaign.created_at >= since)
        with self._reading() as s:
            return int(s.execute(select(func.count()).select_from(Campaign)
                                 .where(*conditions)).scalar_one())

    def list_campaigns(
        self,
        *,
        state: str | Collection[str] | None = None,
        name: str | None = None,
        offset: int = 0,
        limit: int = 50,
    ) -> tuple[list[CampaignRecord], int]:
        """Campaigns, newest first, and how many match in all (before ``offset``/``limit``).

        ``state``: one state or several; ``name``: case-insensitive substring of the name."""
        _count("offset", offset)
        if isinstance(limit, bool) or not isinstance(limit, int) or not 1 <= limit <= MAX_LIMIT:
            raise ValueError(f"limit must be an int in [1, {MAX_LIMIT}], not {limit!r}")
        conditions = []
        if state is not None:
            states = {state} if isinstance(state, str) else set(state)
            unknown = sorted(states - set(CAMPAIGN_STATES))
            if unknown:
                raise ValueError(
                    f"unknown campaign state {unknown[0]!r}; one of {', '.join(CAMPAIGN_STATES)}"
                )
            conditions.append(Campaign.state.in_(sorted(states)))
        if name is not None:
            conditions.append(Campaign.name.icontains(name, autoescape=True))
        with self._reading() as s:
            count = s.execute(
                select(func.count()).select_from(Campaign).where(*conditions)
            ).scalar_one()
            rows = s.scalars(
                select(Campaign)
                .where(*conditions)
                .order_by(Campaign.created_at.desc(), text("campaigns.rowid DESC"))
                .offset(offset)
                .limit(limit)
            ).all()
            return [_campaign_record(r) for r in rows], int(count)

    def set_state(
        self,
        campaign_id: str,
        state: str,
        *,
        error: str | None = None,
        only_from: Collection[str] | None = None,
    ) -> CampaignRecord:
        """Move the campaign to ``state`` (see :data:`TRANSITIONS`), storing ``error`` with it
        (``None`` clears it). :class:`InvalidTransition` names both states. ``only_from``:
        change it only from one of these states (checked in the same transaction: a claim),
        else :class:`InvalidTransition`.

        Entering ``running`` sets ``started_at`` the first time and clears ``finished_at``;
        entering ``completed``/``failed``/``cancelled`` sets ``finished_at`` and adds the run's
        wall time to ``wall_s``."""
        if state not in CAMPAIGN_STATES:
            raise ValueError(
                f"unknown campaign state {state!r}; one of {', '.join(CAMPAIGN_STATES)}"
            )
        with self._write() as s:
            c = self._campaign(s, campaign_id)
            if only_from is not None and c.state not in only_from:
                raise InvalidTransition(
                    f"campaign {c.id}: is {c.state!r}, not one of {sorted(only_from)}"
                )
            self._transition(s, c, state, error)
            return _campaign_record(c)

    @staticmethod
    def _transition(s: Session, c: Campaign, state: str, error: str | None) -> None:
        current = c.state
        if state not in TRANSITIONS[current]:
            raise InvalidTransition(
                f"campaign {c.id}: cannot go from {current!r} to {state!r}"
                + ("" if TRANSITIONS[current] else f" ({current!r} is final)")
            )
        if state == "completed":
            unfinished = s.execute(
                select(func.count())
                .select_from(Chunk)
                .where(Chunk.campaign_id == c.id, Chunk.state.in_(("pending", "running")))
            ).scalar_one()
            if unfinished:
                raise InvalidTransition(
                    f"campaign {c.id}: cannot go from {current!r} to 'completed' "
                    f"with {unfinished} chunk(s) not finished"
                )
        now = _now()
        if state == "running":
            if c.started_at is None:
                c.started_at = now
            c.run_started_at = now
            c.finished_at = None
        elif state in _ENDED_STATES:
            if c.run_started_at is not None:
                c.wall_s += max(0.0, (now - c.run_started_at).total_seconds())
                c.run_started_at = None
            c.finished_at = now
        c.state = state
        c.error = error
        s.flush()

    def request_cancel(self, campaign_id: str) -> CampaignRecord:
        """Ask for cooperative cancellation: ``running -> cancelling`` (the orchestrator stops
        submitting, keeps the finished chunks and then sets ``cancelled``), ``queued ->
        cancelled``; a campaign already cancelling or cancelled is left as it is.
        ``completed``/``failed`` raise :class:`InvalidTransition`."""
        with self._write() as s:
            c = self._campaign(s, campaign_id)
            if c.state in ("cancelling", "cancelled"):
                return _campaign_record(c)
            if c.state not in ("queued", "running"):
                raise InvalidTransition(
                    f"campaign {c.id}: cannot go from {c.state!r} to 'cancelling' (cancel)"
                )
            self._transition(s, c, "cancelling" if c.state == "running" else "cancelled", None)
            return _campaign_record(c)

    def reopen_campaign(self, campaign_id: str) -> CampaignRecord:
        """Resume a ``failed`` or ``cancelled`` campaign through the queue: ``-> queued``, its
        ``failed`` chunks back to ``pending`` (their attempts are kept), its ``done`` chunks
        and their files untouched, the error cleared. One transaction. Any other state raises
        :class:`InvalidTransition`."""
        with self._write() as s:
            c = self._campaign(s, campaign_id)
            if c.state not in ("failed", "cancelled"):
                raise InvalidTransition(
                    f"campaign {c.id} is {c.state!r}: only a failed or cancelled campaign can "
                    "be resumed"
                )
            s.execute(
                update(Chunk)
                .where(Chunk.campaign_id == c.id, Chunk.state.in_(("failed", "running")))
                .values(state="pending", error=None, finished_at=None)
            )
            self._refresh_counts(s, c)
            self._transition(s, c, "queued", None)
            c.finished_at = None
            s.flush()
            return _campaign_record(c)

    def delete_campaign(self, campaign_id: str) -> None:
        """Delete the campaign, its chunks and its Parquet files.

        Refused (:class:`CampaignBusyError`) while it is running or cancelling. The database row
        goes first (committed), then the files: a crash in between leaves an orphan results
        folder, never a campaign whose files are gone."""
        with self._write() as s:
            c = self._campaign(s, campaign_id)
            if c.state in ACTIVE_STATES:
                raise CampaignBusyError(
                    f"campaign {c.id} is {c.state}: cancel it (or let it finish) before deleting"
                )
            s.execute(delete(Campaign).where(Campaign.id == c.id))
        parquet.delete_results(self.data_dir, campaign_id)

    # --- chunks -------------------------------------------------------------------------------

    def get_chunks(self, campaign_id: str) -> list[ChunkRecord]:
        """All chunks of the campaign, by index."""
        with self._reading() as s:
            c = self._campaign(s, campaign_id)
            rows = s.scalars(
                select(Chunk).where(Chunk.campaign_id == c.id).order_by(Chunk.index)
            ).all()
            return [_chunk_record(r) for r in rows]

    def get_chunk(self, campaign_id: str, index: int) -> ChunkRecord:
        with self._reading() as s:
            return _chunk_record(self._chunk(s, self._campaign(s, campaign_id), index))

    def pending_chunks(self, campaign_id: str, *, max_attempts: int = MAX_ATTEMPTS) -> list[int]:
        """Indexes of the chunks still to run, ascending: ``pending``, ``running`` (left by a
        dead run) and ``failed`` with fewer than ``max_attempts`` failed attempts."""
        _positive_int("max_attempts", max_attempts)
        with self._reading() as s:
            c = self._campaign(s, campaign_id)
            return list(
                s.scalars(
                    select(Chunk.index)
                    .where(
                        Chunk.campaign_id == c.id,
                        Chunk.state.in_(("pending", "running"))
                        | ((Chunk.state == "failed") & (Chunk.attempts < max_attempts)),
                    )
                    .order_by(Chunk.index)
                )
            )

    def mark_chunk_running(self, campaign_id: str, index: int) -> ChunkRecord:
        """``pending``/``failed``/``running -> running`` (sets ``started_at``); a ``done`` chunk
        raises :class:`InvalidTransition`."""
        with self._write() as s:
            chunk = self._chunk(s, self._campaign(s, campaign_id), index)
            if chunk.state == "done":
                raise InvalidTransition(
                    f"chunk {index} of campaign {campaign_id}: cannot go from 'done' to 'running'"
                )
            chunk.state = "running"
            chunk.started_at = _now()
            chunk.finished_at = None
            s.flush()
            return _chunk_record(chunk)

    def record_chunk(
        self,
        campaign_id: str,
        index: int,
        *,
        rows: int,
        stable: int,
        unstable: int,
        failed: int,
        wall_s: float,
    ) -> CampaignRecord:
        """Mark the chunk ``done`` with its counts and update the campaign's counts, in one
        transaction; returns the campaign. Idempotent: a chunk already done is left as it is.

        ``rows`` must be the chunk's size and ``stable + unstable + failed == rows``. Write the
        chunk's Parquet file (:meth:`write_chunk`) before recording it."""
        for field, value in (
            ("rows", rows),
            ("stable", stable),
            ("unstable", unstable),
            ("failed", failed),
        ):
            _count(field, value)
        wall = _seconds("wall_s", wall_s)
        if stable + unstable + failed != rows:
            raise ValueError(
                f"stable + unstable + failed = {stable + unstable + failed} but rows = {rows}"
            )
        with self._write() as s:
            c = self._campaign(s, campaign_id)
            chunk = self._chunk(s, c, index)
            if chunk.state == "done":
                return _campaign_record(c)
            size = len(_campaign_record(c).chunk_range(index))
            if rows != size:
                raise ValueError(f"chunk {index} of campaign {c.id} has {size} rows, not {rows}")
            chunk.state = "done"
            chunk.rows, chunk.stable, chunk.unstable, chunk.failed = rows, stable, unstable, failed
            chunk.wall_s = wall
            chunk.error = None
            chunk.finished_at = _now()
            self._refresh_counts(s, c)
            s.flush()
            return _campaign_record(c)

    def record_chunk_failure(
        self, campaign_id: str, index: int, error: str, *, attempts: int
    ) -> CampaignRecord:
        """Mark the chunk ``failed`` with ``error``; ``attempts`` (>= 1) is the number of failed
        attempts this report covers (e.g. 2 after one dask retry) and is added to the chunk's
        count, so earlier runs count too. A ``done`` chunk is left as it is."""
        _positive_int("attempts", attempts)
        with self._write() as s:
            c = self._campaign(s, campaign_id)
            chunk = self._chunk(s, c, index)
            if chunk.state == "done":
                return _campaign_record(c)
            chunk.state = "failed"
            chunk.attempts += attempts
            chunk.error = str(error)
            chunk.finished_at = _now()
            self._refresh_counts(s, c)
            s.flush()
            return _campaign_record(c)

    # --- uploaded cases ---------------------------------------------------------------------

    def stage_case(self, files: dict[str, bytes]) -> str:
        """Write an upload's files (``{suffix: content}``, the first one the main file) under
        their content id (:func:`storage.casefiles.content_id`), before they are validated;
        returns the id. Follow with :meth:`add_case` or :meth:`discard_case`. Files of a case
        already recorded are the same bytes: they are not written again."""
        case_id = casefiles.content_id(files)
        if not self.has_case(case_id):
            casefiles.write_case_files(self.data_dir, case_id, files)
        return case_id

    def staged_case_path(self, case_id: str, suffix: str) -> Path:
        return casefiles.case_file(self.data_dir, case_id, suffix)

    def discard_case(self, case_id: str, suffixes: list[str]) -> None:
        """Remove the files of a staged case that failed validation (never those of a
        recorded case: the same files may have been recorded by another upload)."""
        if not self.has_case(case_id):
            casefiles.delete_case_files(self.data_dir, case_id, suffixes)

    def has_case(self, case_id: str) -> bool:
        """Whether an uploaded case ``case_id`` is recorded."""
        try:
            self.get_case(case_id)
        except NotFound:
            return False
        return True

    def add_case(
        self, case_id: str, *, name: str, filename: str, suffixes: list[str], size: int,
        info_json: str,
    ) -> CaseRecord:
        """Record the staged case ``case_id`` (``suffixes``: main file first). A case already
        recorded under that id (the same files uploaded before) is returned as it is."""
        _count("size", size)
        with self._write() as s:
            row = s.get(UploadedCase, case_id)
            if row is None:
                row = UploadedCase(
                    id=case_id, name=str(name)[:200], filename=str(filename)[:255],
                    suffix=suffixes[0], companions=",".join(suffixes[1:]), size=size,
                    info_json=info_json, created_at=_now(),
                )
                s.add(row)
                s.flush()
            return _case_record(row)

    def list_cases(self) -> list[CaseRecord]:
        """The uploaded cases, oldest first."""
        with self._reading() as s:
            rows = s.scalars(select(UploadedCase).order_by(UploadedCase.created_at)).all()
            return [_case_record(r) for r in rows]

    def get_case(self, case_id: str) -> CaseRecord:
        """The uploaded case ``case_id``; :class:`NotFound` if there is none."""
        row = None
        if isinstance(case_id, str) and len(case_id) == 32:
            with self._reading() as s:
                row = s.get(UploadedCase, case_id)
                if row is not None:
                    return _case_record(row)
        raise NotFound(f"no uploaded case with id {case_id!r}")

    def total_case_bytes(self) -> int:
        """Bytes of all uploaded cases' files together."""
        with self._reading() as s:
            return int(s.execute(select(func.coalesce(func.sum(UploadedCase.size), 0)))
                       .scalar_one())

    def delete_case(self, case_id: str) -> None:
        """Delete an uploaded case and its files. Refused (:class:`CampaignBusyError`, naming
        up to three) while a stored campaign's spec refers to it: its summary, report and
        re-simulations need the file. The row goes first, then the files."""
        rec = self.get_case(case_id)
        with self._write() as s:
            users = s.scalars(
                select(Campaign.id).where(Campaign.spec_json.contains(rec.id)).limit(4)
            ).all()
            if users:
                more = ", ..." if len(users) > 3 else ""
                raise CampaignBusyError(
                    f"case {rec.id} is used by campaign(s) {', '.join(users[:3])}{more}: delete "
                    "them first"
                )
            s.execute(delete(UploadedCase).where(UploadedCase.id == rec.id))
        casefiles.delete_case_files(self.data_dir, rec.id, [rec.suffix, *rec.companions])

    def case_path(self, case_id: str) -> Path:
        """The main file of the uploaded case ``case_id``."""
        rec = self.get_case(case_id)
        return casefiles.case_file(self.data_dir, rec.id, rec.suffix)

    # --- spec facts -------------------------------------------------------------------------

    def get_spec_facts(self, spec_hash: str) -> str | None:
        """The facts JSON stored for ``spec_hash`` (see :class:`storage.tables.SpecFactsRow`),
        else ``None``."""
        with self._reading() as s:
            row = s.get(SpecFactsRow, spec_hash)
            return None if row is None else row.facts_json

    def put_spec_facts(self, spec_hash: str, facts_json: str) -> None:
        """Store (or replace) the facts JSON of ``spec_hash``."""
        if not isinstance(spec_hash, str) or not spec_hash or not isinstance(facts_json, str):
            raise ValueError("spec_hash and facts_json must be non-empty strings")
        with self._write() as s:
            s.merge(SpecFactsRow(spec_hash=spec_hash, facts_json=facts_json, created_at=_now()))

    # --- results (Parquet) --------------------------------------------------------------------

    def write_chunk(self, campaign_id: str, index: int, df: pd.DataFrame) -> Path:
        """Write chunk ``index``'s results atomically (see :func:`storage.parquet.write_chunk`).

        Its ``index`` column must hold exactly the chunk's realisation indexes."""
        record = self.get_campaign(campaign_id)
        expected = record.chunk_range(index)
        if "index" not in df.columns:
            raise ValueError("chunk data needs an 'index' column (realisation index)")
        got = sorted(int(i) for i in df["index"])
        if got != list(expected):
            raise ValueError(
                f"chunk {index} of campaign {campaign_id} holds realisations "
                f"{expected.start}..{expected.stop - 1}; its 'index' column does not match"
            )
        return parquet.write_chunk(self.data_dir, campaign_id, index, df)

    def _done_indices(self, campaign_id: str) -> list[int]:
        with self._reading() as s:
            c = self._campaign(s, campaign_id)
            return list(
                s.scalars(
                    select(Chunk.index).where(Chunk.campaign_id == c.id, Chunk.state == "done")
                )
            )

    def read_results(
        self,
        campaign_id: str,
        columns: list[str] | None = None,
        filters: Filters = None,
        *,
        done_only: bool = True,
    ) -> pd.DataFrame:
        """The campaign's results sorted by ``index``; by default only the chunks recorded
        ``done`` (a file written just before a crash, not yet recorded, is left out)."""
        indices = self._done_indices(campaign_id) if done_only else None
        if not done_only:
            self.get_campaign(campaign_id)
        return parquet.read_results(
            self.data_dir, campaign_id, columns=columns, filters=filters, indices=indices
        )

    def iter_results(self, campaign_id: str, filters: Filters = None) -> Iterator[pa.Table]:
        """The done chunks' rows in ``index`` order, a few chunk files at a time
        (:func:`storage.parquet.iter_results`)."""
        indices = self._done_indices(campaign_id)
        return parquet.iter_results(self.data_dir, campaign_id, filters, indices=indices)

    def export(
        self,
        campaign_id: str,
        path: str | Path,
        format: Literal["csv", "parquet"] = "csv",
        *,
        done_only: bool = True,
    ) -> int:
        """Export the results to one CSV or Parquet file; returns the number of rows."""
        indices = self._done_indices(campaign_id) if done_only else None
        if not done_only:
            self.get_campaign(campaign_id)
        return parquet.export(self.data_dir, campaign_id, path, format, indices=indices)


__all__ = [
    "CAMPAIGN_STATES",
    "CHUNK_STATES",
    "MAX_ATTEMPTS",
    "TRANSITIONS",
    "CampaignBusyError",
    "CampaignRecord",
    "CaseRecord",
    "ChunkRecord",
    "DatabaseUnavailable",
    "IdempotencyConflict",
    "InvalidTransition",
    "NotFound",
    "Store",
    "WriteStatus",
]
