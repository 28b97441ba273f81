"""storage.db and storage.tables: pragmas, transactions, schema and constraints on real files."""

from __future__ import annotations

import sqlite3
import uuid
from datetime import UTC, datetime, timedelta, timezone

import pytest
from sqlalchemy import event, insert, select, text
from sqlalchemy.exc import IntegrityError

from storage.db import (
    SCHEMA_VERSION,
    StorageError,
    create_schema,
    make_engine,
    session_factory,
)
from storage.tables import Campaign, Chunk


@pytest.fixture
def engine(tmp_path):
    eng = make_engine(tmp_path / "db" / "nested" / "test.sqlite")
    create_schema(eng)
    yield eng
    eng.dispose()


def _campaign_values(**over):
    values = dict(
        name="c",
        spec_json="{}",
        spec_hash="h",
        code_version="v",
        state="queued",
        total=10,
        chunk_size=4,
        n_chunks=3,
        created_at=datetime.now(UTC),
    )
    values.update(over)
    return values


def _insert_campaign(engine, **over) -> str:
    with engine.begin() as conn:
        return conn.execute(
            insert(Campaign).values(**_campaign_values(**over)).returning(Campaign.id)
        ).scalar_one()


def test_make_engine_creates_parent_folders(tmp_path):
    path = tmp_path / "a" / "b" / "x.sqlite"
    eng = make_engine(str(path))
    create_schema(eng)
    eng.dispose()
    assert path.is_file()


def test_pragmas_on_every_connection(engine):
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar_one() == "wal"
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar_one() == 1  # NORMAL
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar_one() == 1
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar_one() == 30_000


def test_wal_mode_persists_in_the_file(engine):
    path = engine.url.database
    raw = sqlite3.connect(path)  # a plain connection, none of our pragmas
    try:
        assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    finally:
        raw.close()


def test_create_schema_is_idempotent_and_versioned(engine):
    create_schema(engine)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA user_version").scalar_one() == SCHEMA_VERSION
        names = {r[0] for r in conn.exec_driver_sql("SELECT name FROM sqlite_master")}
    assert {"campaigns", "chunks"} <= names


def test_newer_schema_is_refused(engine):
    with engine.connect() as conn:
        conn.exec_driver_sql(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
        conn.commit()
    with pytest.raises(StorageError, match="newer"):
        create_schema(engine)


def _begins(engine, factory):
    seen = []

    def spy(conn, cursor, statement, *args):
        if statement.startswith("BEGIN"):
            seen.append(statement)

    event.listen(engine, "before_cursor_execute", spy)
    try:
        with factory() as s, s.begin():
            s.execute(select(Campaign.id)).all()
    finally:
        event.remove(engine, "before_cursor_execute", spy)
    return seen


def test_sessions_begin_explicitly_writers_immediately(engine):
    assert _begins(engine, session_factory(engine)) == ["BEGIN DEFERRED"]
    assert _begins(engine, session_factory(engine, write=True)) == ["BEGIN IMMEDIATE"]


def test_readers_are_not_blocked_by_an_open_write_transaction(engine):
    cid = _insert_campaign(engine)
    writer = session_factory(engine, write=True)()
    writer.begin()
    writer.execute(text("UPDATE campaigns SET name = 'changed' WHERE id = :i"), {"i": cid})
    try:
        with session_factory(engine)() as reader:  # WAL: sees the last committed state
            assert reader.execute(select(Campaign.name)).scalar_one() == "c"
    finally:
        writer.rollback()
        writer.close()


def test_server_side_id_is_uuid4_hex(engine):
    ids = {_insert_campaign(engine) for _ in range(20)}
    assert len(ids) == 20
    for cid in ids:
        assert len(cid) == 32
        assert uuid.UUID(hex=cid).hex == cid
        assert uuid.UUID(hex=cid).version == 4
        assert uuid.UUID(hex=cid).variant == uuid.RFC_4122


@pytest.mark.parametrize(
    "over",
    [
        {"state": "paused"},
        {"id": "../../etc"},
        {"id": "A" * 32},
        {"total": 0, "n_chunks": 0},
        {"n_chunks": 2},  # not ceil(10 / 4)
        {"name": ""},
        {"done": 11, "stable": 11},
        {"done": 4, "stable": 1},  # stable + unstable + failed != done
    ],
)
def test_campaign_check_constraints(engine, over):
    with pytest.raises(IntegrityError):
        _insert_campaign(engine, **over)


def test_chunk_constraints_and_cascade(engine):
    cid = _insert_campaign(engine)
    with engine.begin() as conn:
        conn.execute(insert(Chunk), [{"campaign_id": cid, "index": i} for i in range(3)])
    with pytest.raises(IntegrityError), engine.begin() as conn:  # foreign key enforced
        conn.execute(insert(Chunk).values(campaign_id="0" * 32, index=0))
    with pytest.raises(IntegrityError), engine.begin() as conn:
        conn.execute(insert(Chunk).values(campaign_id=cid, index=5, state="lost"))
    with pytest.raises(IntegrityError), engine.begin() as conn:
        conn.execute(insert(Chunk).values(campaign_id=cid, index=6, rows=3, stable=1))
    with engine.begin() as conn:
        conn.exec_driver_sql("DELETE FROM campaigns WHERE id = ?", (cid,))
    with engine.connect() as conn:
        assert conn.exec_driver_sql("SELECT count(*) FROM chunks").scalar_one() == 0


def test_times_are_stored_and_returned_as_utc(engine):
    t = datetime(2024, 5, 1, 14, 30, tzinfo=timezone(timedelta(hours=2)))
    cid = _insert_campaign(engine, created_at=t)
    with session_factory(engine)() as s:
        got = s.get(Campaign, cid).created_at
    assert got == t
    assert got.tzinfo is UTC
    assert got.hour == 12
    with pytest.raises(Exception, match="naive"):
        _insert_campaign(engine, created_at=datetime(2024, 5, 1))
