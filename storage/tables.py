"""The database tables (SQLAlchemy 2.0 declarative): ``campaigns``, ``chunks``,
``idempotency_keys`` (retried submissions), ``cases`` (uploaded case files) and ``spec_facts``
(what the check of a spec against its case found, by spec hash).

Times are stored as UTC (naive in SQLite, aware :class:`datetime` in Python). Campaign ids are
uuid4 hex strings made by the database itself (the column's server default), and a check
constraint keeps them 32 lowercase hex digits, so an id can safely name a results folder.
The counts of a campaign are sums over its ``done`` chunks, kept in the same transaction as the
chunk record that changes them (see :mod:`storage.repository`).
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    text,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column
from sqlalchemy.types import TypeDecorator

CAMPAIGN_STATES = ("queued", "running", "completed", "failed", "cancelling", "cancelled")
CHUNK_STATES = ("pending", "running", "done", "failed")

# uuid4 as 32 hex digits: version nibble 4, variant nibble in 8..b, the rest random.
UUID4_HEX_SQL = (
    "(lower(hex(randomblob(6))) || '4' || substr(lower(hex(randomblob(2))), 2)"
    " || substr('89ab', 1 + (abs(random()) % 4), 1) || substr(lower(hex(randomblob(2))), 2)"
    " || lower(hex(randomblob(6))))"
)


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class UTCDateTime(TypeDecorator[datetime]):
    """An aware UTC :class:`datetime`, stored naive (SQLite keeps no zone)."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime: pass an aware (UTC) datetime")
        return value.astimezone(UTC).replace(tzinfo=None)

    def process_result_value(self, value: Any, dialect: Dialect) -> datetime | None:
        return None if value is None else value.replace(tzinfo=UTC)


class Base(DeclarativeBase):
    pass


class Campaign(Base):
    __tablename__ = "campaigns"

    id: Mapped[str] = mapped_column(
        String(32), primary_key=True, server_default=text(UUID4_HEX_SQL)
    )
    name: Mapped[str] = mapped_column(String(200))
    spec_json: Mapped[str] = mapped_column(Text)  # the spec verbatim, as the user gave it
    spec_hash: Mapped[str] = mapped_column(String(128))
    code_version: Mapped[str] = mapped_column(String(100))
    state: Mapped[str] = mapped_column(String(16), server_default="queued")
    total: Mapped[int] = mapped_column(Integer)  # realisations
    chunk_size: Mapped[int] = mapped_column(Integer)
    n_chunks: Mapped[int] = mapped_column(Integer)
    # Sums over the done chunks (realisations), and the number of done / failed chunks.
    done: Mapped[int] = mapped_column(Integer, server_default="0")
    stable: Mapped[int] = mapped_column(Integer, server_default="0")
    unstable: Mapped[int] = mapped_column(Integer, server_default="0")
    failed: Mapped[int] = mapped_column(Integer, server_default="0")
    chunks_done: Mapped[int] = mapped_column(Integer, server_default="0")
    chunks_failed: Mapped[int] = mapped_column(Integer, server_default="0")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime())  # first start
    run_started_at: Mapped[datetime | None] = mapped_column(UTCDateTime())  # current run's start
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    error: Mapped[str | None] = mapped_column(Text)
    wall_s: Mapped[float] = mapped_column(Float, server_default="0.0")  # sum over runs
    # who submitted it (the service's client identity: "key:<digest prefix>" or "addr:<ip>")
    submitter: Mapped[str | None] = mapped_column(String(64))

    __table_args__ = (
        CheckConstraint("length(id) = 32 AND id NOT GLOB '*[^0-9a-f]*'", name="ck_campaign_id_hex"),
        CheckConstraint(_in("state", CAMPAIGN_STATES), name="ck_campaign_state"),
        CheckConstraint("length(name) BETWEEN 1 AND 200", name="ck_campaign_name"),
        CheckConstraint("total >= 1 AND chunk_size >= 1", name="ck_campaign_sizes"),
        CheckConstraint("n_chunks = (total + chunk_size - 1) / chunk_size", name="ck_n_chunks"),
        CheckConstraint(
            "done >= 0 AND done <= total AND stable >= 0 AND unstable >= 0 AND failed >= 0"
            " AND stable + unstable + failed = done",
            name="ck_campaign_counts",
        ),
        CheckConstraint(
            "chunks_done >= 0 AND chunks_failed >= 0 AND chunks_done + chunks_failed <= n_chunks",
            name="ck_campaign_chunk_counts",
        ),
        CheckConstraint("wall_s >= 0", name="ck_campaign_wall"),
        Index("ix_campaigns_state", "state"),
        Index("ix_campaigns_name", "name"),
        Index("ix_campaigns_created_at", "created_at"),
    )


class Chunk(Base):
    __tablename__ = "chunks"

    campaign_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("campaigns.id", ondelete="CASCADE"), primary_key=True
    )
    index: Mapped[int] = mapped_column(Integer, primary_key=True)
    state: Mapped[str] = mapped_column(String(16), server_default="pending")
    attempts: Mapped[int] = mapped_column(Integer, server_default="0")  # failed attempts
    rows: Mapped[int] = mapped_column(Integer, server_default="0")
    stable: Mapped[int] = mapped_column(Integer, server_default="0")
    unstable: Mapped[int] = mapped_column(Integer, server_default="0")
    failed: Mapped[int] = mapped_column(Integer, server_default="0")
    error: Mapped[str | None] = mapped_column(Text)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    wall_s: Mapped[float | None] = mapped_column(Float)

    __table_args__ = (
        CheckConstraint(_in("state", CHUNK_STATES), name="ck_chunk_state"),
        CheckConstraint('"index" >= 0 AND attempts >= 0', name="ck_chunk_index"),
        CheckConstraint(
            "rows >= 0 AND stable >= 0 AND unstable >= 0 AND failed >= 0"
            " AND stable + unstable + failed = rows",
            name="ck_chunk_counts",
        ),
        CheckConstraint("wall_s IS NULL OR wall_s >= 0", name="ck_chunk_wall"),
        Index("ix_chunks_campaign_state", "campaign_id", "state"),
    )


class IdempotencyKey(Base):
    """A client's ``Idempotency-Key`` (stored as its sha256, never verbatim) and the campaign it
    created; deleting the campaign deletes the key."""

    __tablename__ = "idempotency_keys"

    key_hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    request_hash: Mapped[str] = mapped_column(String(128))  # what the key was first used for
    campaign_id: Mapped[str] = mapped_column(
        String(32), ForeignKey("campaigns.id", ondelete="CASCADE")
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())

    __table_args__ = (Index("ix_idempotency_campaign", "campaign_id"),)


class UploadedCase(Base):
    """A case file uploaded to the service: ``<data_dir>/cases/<id><suffix>`` (plus companion
    files with other suffixes, e.g. a ``.dyr`` beside a ``.raw``). The id is the content's
    (:func:`storage.casefiles.content_id`; older rows: uuid4 hex), the client's file name is
    kept for display only."""

    __tablename__ = "cases"

    id: Mapped[str] = mapped_column(
        String(32), primary_key=True, server_default=text(UUID4_HEX_SQL)
    )
    name: Mapped[str] = mapped_column(String(200))  # the case's own name
    filename: Mapped[str] = mapped_column(String(255))  # as uploaded (display only)
    suffix: Mapped[str] = mapped_column(String(16))  # main file's suffix, e.g. ".json"
    companions: Mapped[str] = mapped_column(String(200), server_default="")  # e.g. ".dyr"
    size: Mapped[int] = mapped_column(Integer)  # bytes, all files
    info_json: Mapped[str] = mapped_column(Text)  # buses, generators, ... (JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())

    __table_args__ = (
        CheckConstraint("length(id) = 32 AND id NOT GLOB '*[^0-9a-f]*'", name="ck_case_id_hex"),
        CheckConstraint("size >= 0", name="ck_case_size"),
    )


class SpecFactsRow(Base):
    """What the check of a campaign spec against its grid case found (bus lists, result
    columns; JSON written by :mod:`campaigns.case_check`), keyed by the spec's hash: a spec
    names its case by content (built-in name or content id), so the hash fixes the facts.
    Written at submission, or by the first reader of a campaign stored without them."""

    __tablename__ = "spec_facts"

    spec_hash: Mapped[str] = mapped_column(String(128), primary_key=True)
    facts_json: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
