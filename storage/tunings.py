"""Tunings (``POST /tunings``, :mod:`campaigns.tune`) in the SQLite store: table ``tunings`` and
:class:`TuningStore`.

A tuning's generations are campaigns of their own (stored like any other, linked by their
``origin``); this table keeps the tuning itself: its state, budget, the spec it searches, the
summary of each generation as it ends and the final result, so that ``GET /tunings/{id}``
survives a restart of the service. Migration: a table that a database lacks is created by
:func:`storage.db.create_schema` (``create_all``), so an older file gains it on open; nothing
else changes and the schema version stays.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import CheckConstraint, Index, Integer, String, Text, select
from sqlalchemy.orm import Mapped, mapped_column

from storage.repository import NotFound, Store
from storage.tables import Base, UTCDateTime, _in

TUNING_STATES = ("running", "completed", "failed")
INTERRUPTED = "interrupted: the service stopped while the tuning ran (its generations are kept)"


class TuningRow(Base):
    """One tuning: ``generations_json`` a JSON list (one object per generation, in order),
    ``result_json`` the tuning's summary once ``completed``."""

    __tablename__ = "tunings"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    state: Mapped[str] = mapped_column(String(16))
    budget: Mapped[int] = mapped_column(Integer)
    spec_json: Mapped[str] = mapped_column(Text)
    generations_json: Mapped[str] = mapped_column(Text, default="[]")
    result_json: Mapped[str | None] = mapped_column(Text, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    submitter: Mapped[str | None] = mapped_column(String(64), nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime())
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime())

    __table_args__ = (
        CheckConstraint(_in("state", TUNING_STATES), name="ck_tuning_state"),
        CheckConstraint("budget >= 1", name="ck_tuning_budget"),
        CheckConstraint("length(id) = 32 AND id NOT GLOB '*[^0-9a-f]*'",
                        name="ck_tuning_id_hex"),
        Index("ix_tunings_created", "created_at"),
    )


@dataclass(frozen=True)
class TuningRecord:
    """A stored tuning (``generations`` and ``result`` parsed from their JSON)."""

    id: str
    state: str
    budget: int
    spec_json: str
    generations: list[dict[str, Any]]
    result: dict[str, Any] | None
    error: str | None
    submitter: str | None
    created_at: datetime
    updated_at: datetime


def _record(row: TuningRow) -> TuningRecord:
    return TuningRecord(
        id=row.id, state=row.state, budget=row.budget, spec_json=row.spec_json,
        generations=json.loads(row.generations_json),
        result=None if row.result_json is None else json.loads(row.result_json),
        error=row.error, submitter=row.submitter, created_at=row.created_at,
        updated_at=row.updated_at)


class TuningStore:
    """The tunings of ``store``'s database (its transactions and error mapping)."""

    def __init__(self, store: Store) -> None:
        self.store = store

    def create(self, *, tuning_id: str, budget: int, spec_json: str,
               submitter: str | None = None) -> TuningRecord:
        """A new ``running`` tuning with no generation yet."""
        now = datetime.now(UTC)
        row = TuningRow(id=tuning_id, state="running", budget=budget, spec_json=spec_json,
                        generations_json="[]", submitter=submitter, created_at=now,
                        updated_at=now)
        with self.store._write() as s:
            s.add(row)
            s.flush()
            return _record(row)

    def add_generation(self, tuning_id: str, generation: dict[str, Any]) -> TuningRecord:
        """Append one generation's summary (a JSON object)."""
        with self.store._write() as s:
            row = self._row(s, tuning_id)
            row.generations_json = json.dumps([*json.loads(row.generations_json), generation])
            row.updated_at = datetime.now(UTC)
            return _record(row)

    def finish(self, tuning_id: str, *, result: dict[str, Any] | None = None,
               error: str | None = None) -> TuningRecord:
        """``completed`` with ``result``, or ``failed`` with ``error``."""
        if (result is None) == (error is None):
            raise ValueError("finish: give exactly one of result and error")
        with self.store._write() as s:
            row = self._row(s, tuning_id)
            row.state = "completed" if error is None else "failed"
            row.result_json = None if result is None else json.dumps(result)
            row.error = error
            row.updated_at = datetime.now(UTC)
            return _record(row)

    def get(self, tuning_id: str) -> TuningRecord:
        """The tuning (:class:`storage.repository.NotFound` if there is none)."""
        with self.store._reading() as s:
            return _record(self._row(s, tuning_id))

    def list(self, *, limit: int = 50, offset: int = 0) -> list[TuningRecord]:
        """Tunings, newest first."""
        with self.store._reading() as s:
            rows = s.scalars(select(TuningRow).order_by(TuningRow.created_at.desc())
                             .limit(limit).offset(offset)).all()
            return [_record(r) for r in rows]

    def fail_interrupted(self) -> list[str]:
        """Tunings left ``running`` by a process that stopped: ``failed`` with
        :data:`INTERRUPTED`; their ids. (Their thread is gone; a new tuning starts afresh.)"""
        with self.store._write() as s:
            rows = s.scalars(select(TuningRow).where(TuningRow.state == "running")).all()
            now = datetime.now(UTC)
            for row in rows:
                row.state, row.error, row.updated_at = "failed", INTERRUPTED, now
            return [r.id for r in rows]

    @staticmethod
    def _row(session, tuning_id: str) -> TuningRow:
        row = session.get(TuningRow, tuning_id)
        if row is None:
            raise NotFound(f"no tuning {tuning_id}")
        return row
