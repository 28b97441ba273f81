"""Campaign storage: SQLite (SQLAlchemy 2.0, WAL) for campaigns, chunks and tunings, Parquet for
results.

Nothing else in the product touches files or the database. Entry point: :class:`Store`
(``Store.open(data_dir)``); :mod:`storage.parquet` holds the file layer it uses.
"""

from storage.db import StorageError, create_schema, make_engine, session_factory
from storage.parquet import InvalidCampaignIdError, ResultsError, validate_campaign_id
from storage.repository import (
    MAX_ATTEMPTS,
    TRANSITIONS,
    CampaignBusyError,
    CampaignRecord,
    CaseRecord,
    ChunkRecord,
    DatabaseUnavailable,
    IdempotencyConflict,
    InvalidTransition,
    NotFound,
    Store,
)
from storage.tables import CAMPAIGN_STATES, CHUNK_STATES
from storage.tunings import TUNING_STATES, TuningRecord, TuningStore

__all__ = [
    "CAMPAIGN_STATES",
    "CHUNK_STATES",
    "MAX_ATTEMPTS",
    "TRANSITIONS",
    "TUNING_STATES",
    "CampaignBusyError",
    "CampaignRecord",
    "CaseRecord",
    "ChunkRecord",
    "DatabaseUnavailable",
    "IdempotencyConflict",
    "InvalidCampaignIdError",
    "InvalidTransition",
    "NotFound",
    "ResultsError",
    "StorageError",
    "Store",
    "TuningRecord",
    "TuningStore",
    "create_schema",
    "make_engine",
    "session_factory",
    "validate_campaign_id",
]
