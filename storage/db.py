"""The SQLite database: engine, schema and sessions.

Every connection runs in WAL journal mode with ``synchronous=NORMAL`` (a committed transaction
survives a crash of the process; readers never block the writer), foreign keys on and a busy
timeout. Transaction control is SQLAlchemy's, not the ``sqlite3`` module's: a transaction opens
with an explicit ``BEGIN`` when the session (or connection) begins, so reads and writes of one
unit of work see one snapshot. Writers ask for ``BEGIN IMMEDIATE`` (the execution option
``sqlite_begin="IMMEDIATE"``, see :func:`session_factory`) so that they take the write lock up front
instead of failing to upgrade a read transaction.

The only path this module opens is the one it is given.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sqlalchemy import URL, Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

from storage.tables import Base

SCHEMA_VERSION = 3  # 2: campaigns.submitter; 3: table spec_facts (made by create_all)
BUSY_TIMEOUT_S = 30.0
_BEGIN_MODES = frozenset({"DEFERRED", "IMMEDIATE", "EXCLUSIVE"})


class StorageError(Exception):
    """Base class of every error raised by the ``storage`` package."""


def make_engine(path: str | Path, *, busy_timeout_s: float = BUSY_TIMEOUT_S) -> Engine:
    """An engine on the SQLite file ``path`` (its parent folders are created).

    Each new connection gets ``journal_mode=WAL``, ``synchronous=NORMAL``, ``foreign_keys=ON``
    and ``busy_timeout``; a file system on which WAL cannot be enabled raises
    :class:`StorageError`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    url = URL.create("sqlite", database=str(path))
    engine = create_engine(url, connect_args={"timeout": busy_timeout_s})
    busy_ms = int(busy_timeout_s * 1000)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # SQLAlchemy, not the sqlite3 module, emits BEGIN (see _on_begin).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            mode = cursor.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StorageError(f"cannot enable WAL journal mode on {path} (got {mode!r})")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute(f"PRAGMA busy_timeout={busy_ms:d}")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Any) -> None:
        mode = str(conn.get_execution_options().get("sqlite_begin", "DEFERRED")).upper()
        if mode not in _BEGIN_MODES:
            raise ValueError(f"sqlite_begin must be one of {sorted(_BEGIN_MODES)}, not {mode!r}")
        conn.exec_driver_sql(f"BEGIN {mode}")

    return engine


def create_schema(engine: Engine) -> None:
    """Create the tables and indexes that do not exist yet (idempotent).

    The file's ``user_version`` records the schema version; a file written by a newer schema
    raises :class:`StorageError`."""
    with engine.connect() as conn:
        version = conn.exec_driver_sql("PRAGMA user_version").scalar_one()
    if version > SCHEMA_VERSION:
        raise StorageError(
            f"database schema version {version} is newer than this code's ({SCHEMA_VERSION})"
        )
    Base.metadata.create_all(engine)
    _add_missing_columns(engine)
    if version != SCHEMA_VERSION:
        with engine.connect() as conn:
            conn.exec_driver_sql(f"PRAGMA user_version={SCHEMA_VERSION:d}")
            conn.commit()


_ADDED_COLUMNS = {"campaigns": {"submitter": "VARCHAR(64)"}}  # since schema version 2


def _add_missing_columns(engine: Engine) -> None:
    """Columns added by later schema versions, to tables an older version created."""
    with engine.connect() as conn:
        for table, columns in _ADDED_COLUMNS.items():
            have = {row[1] for row in conn.exec_driver_sql(f"PRAGMA table_info({table})")}
            for name, sql_type in columns.items():
                if name not in have:
                    conn.exec_driver_sql(f"ALTER TABLE {table} ADD COLUMN {name} {sql_type}")
        conn.commit()


def session_factory(engine: Engine, *, write: bool = False) -> sessionmaker[Session]:
    """Sessions bound to ``engine`` that keep their objects readable after commit.

    ``write=True``: each transaction opens with ``BEGIN IMMEDIATE`` (takes the write lock at
    once; use it for units of work that write)."""
    bind = engine.execution_options(sqlite_begin="IMMEDIATE") if write else engine
    return sessionmaker(bind=bind, expire_on_commit=False)
