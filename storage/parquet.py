"""Results as Parquet: one dataset per campaign, one file per chunk.

Layout: ``<data_dir>/results/<campaign_id>/chunk-<index:06d>.parquet``. A chunk is written to a
temporary file in the same folder (``.chunk-<index:06d>.<token>.parquet.tmp``), flushed and
fsynced, renamed over its final name with :func:`os.replace` (atomic) and the folder fsynced: a
crash at any moment leaves either the old complete file, the new complete file, or no file,
plus at most a temporary file that readers never look at (only names matching
``chunk-<digits>.parquet`` are read). Writing the same chunk again replaces it.

Campaign ids must be lowercase hex (what the database makes, uuid4 hex) and chunk indexes
non-negative integers, so nothing but ``data_dir`` comes from outside. Column types survive the
round trip through the pandas metadata that pyarrow stores (nullable ``boolean``, ``Int64``...).
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, Literal

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from storage.db import StorageError

RESULTS_DIR = "results"
INDEX_COLUMN = "index"
EXPORT_FORMATS = ("csv", "parquet")
_ID_RE = re.compile(r"[0-9a-f]{1,64}")
_CHUNK_RE = re.compile(r"chunk-(\d{6,})\.parquet")

Filters = ds.Expression | list[Any] | None


class InvalidCampaignIdError(StorageError, ValueError):
    """A campaign id that is not 1 to 64 lowercase hex digits (so never a path)."""


class ResultsError(StorageError):
    """A results file that cannot be read, or a query on columns that do not exist."""


def validate_campaign_id(campaign_id: str) -> str:
    """``campaign_id`` if it is 1 to 64 lowercase hex digits; else :class:`InvalidCampaignIdError`
    (so no user string ever becomes a path)."""
    if not isinstance(campaign_id, str) or not _ID_RE.fullmatch(campaign_id):
        raise InvalidCampaignIdError(f"invalid campaign id {campaign_id!r}: expected lowercase hex")
    return campaign_id


def _validate_index(index: int) -> int:
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise ValueError(f"chunk index must be a non-negative int, not {index!r}")
    return index


def campaign_dir(data_dir: str | Path, campaign_id: str) -> Path:
    """``<data_dir>/results/<campaign_id>`` (not created)."""
    return Path(data_dir) / RESULTS_DIR / validate_campaign_id(campaign_id)


def chunk_path(data_dir: str | Path, campaign_id: str, index: int) -> Path:
    """The final path of chunk ``index``."""
    return campaign_dir(data_dir, campaign_id) / f"chunk-{_validate_index(index):06d}.parquet"


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _ensure_dir(path: Path) -> None:
    """Create ``path`` and its parents, fsyncing each parent whose entries changed."""
    missing = []
    p = path
    while not p.exists():
        missing.append(p)
        p = p.parent
    for d in reversed(missing):
        with contextlib.suppress(FileExistsError):
            d.mkdir()
        _fsync_dir(d.parent)


def _atomic_write(final: Path, tmp_name: str, write: Any) -> None:
    """Write through ``write(file)`` to the temporary file ``tmp_name`` beside ``final``, fsync
    it, rename it over ``final`` and fsync the folder; the temporary file never outlives an
    error."""
    tmp = final.with_name(tmp_name)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(final.parent)


def write_chunk(data_dir: str | Path, campaign_id: str, index: int, df: pd.DataFrame) -> Path:
    """Write chunk ``index`` of a campaign atomically; returns its path.

    ``df`` has one row per realisation and an integer ``index`` column (the realisation index);
    the pandas index is not stored. A leftover temporary file of this chunk (from a crash) is
    removed once the new file is in place."""
    if INDEX_COLUMN not in df.columns:
        raise ValueError(f"chunk data needs an {INDEX_COLUMN!r} column (realisation index)")
    final = chunk_path(data_dir, campaign_id, index)
    table = pa.Table.from_pandas(df, preserve_index=False)
    _ensure_dir(final.parent)
    tmp_name = f".{final.stem}.{secrets.token_hex(4)}.parquet.tmp"
    _atomic_write(final, tmp_name, lambda f: pq.write_table(table, f))
    for stale in final.parent.glob(f".{final.stem}.*.parquet.tmp"):
        with contextlib.suppress(OSError):
            stale.unlink()
    return final


def _chunk_files(data_dir: str | Path, campaign_id: str) -> dict[int, Path]:
    folder = campaign_dir(data_dir, campaign_id)
    if not folder.is_dir():
        return {}
    files = {}
    for entry in folder.iterdir():
        m = _CHUNK_RE.fullmatch(entry.name)
        if m and entry.is_file():
            files[int(m.group(1))] = entry
    return dict(sorted(files.items()))


def chunk_indices_on_disk(data_dir: str | Path, campaign_id: str) -> list[int]:
    """Indexes of the chunks with a complete file, ascending (temporary files are not counted)."""
    return list(_chunk_files(data_dir, campaign_id))


def _read_table(
    files: Sequence[Path], columns: Sequence[str] | None, filters: Filters
) -> pa.Table | None:
    if not files:
        return None
    try:
        schemas = [pq.read_schema(f) for f in files]
        schema = pa.unify_schemas(schemas, promote_options="permissive")
        schema = schema.with_metadata(schemas[0].metadata)
        dataset = ds.dataset([str(f) for f in files], schema=schema, format="parquet")
    except (pa.ArrowException, OSError) as exc:
        raise ResultsError(f"cannot read results: {exc}") from exc
    names = set(schema.names)
    wanted = list(columns) if columns is not None else list(schema.names)
    unknown = [c for c in wanted if c not in names]
    if unknown:
        raise ResultsError(f"unknown result columns: {', '.join(map(repr, unknown))}")
    read = (
        wanted if INDEX_COLUMN in wanted or INDEX_COLUMN not in names else [*wanted, INDEX_COLUMN]
    )
    expr = pq.filters_to_expression(filters) if isinstance(filters, list) else filters
    try:
        table = dataset.to_table(columns=read, filter=expr)
    except (pa.ArrowException, OSError) as exc:
        raise ResultsError(f"cannot read results: {exc}") from exc
    if INDEX_COLUMN in names:
        table = table.sort_by(INDEX_COLUMN)
    return table.select(wanted)


def read_results(
    data_dir: str | Path,
    campaign_id: str,
    columns: Sequence[str] | None = None,
    filters: Filters = None,
    *,
    indices: Iterable[int] | None = None,
) -> pd.DataFrame:
    """The campaign's results, one row per realisation, sorted by the ``index`` column.

    Only complete ``chunk-*.parquet`` files are read. ``columns``: a subset (in this order);
    ``filters``: a pyarrow expression or pyarrow's list-of-tuples form, e.g.
    ``[("verdict", "=", "stable")]``; ``indices``: read only these chunks (those missing on disk
    are skipped). No file at all gives an empty frame (with ``columns`` if given)."""
    files = _chunk_files(data_dir, campaign_id)
    if indices is not None:
        keep = {_validate_index(i) for i in indices}
        files = {i: f for i, f in files.items() if i in keep}
    table = _read_table(list(files.values()), columns, filters)
    if table is None:
        return pd.DataFrame(columns=list(columns) if columns is not None else [])
    return table.to_pandas().reset_index(drop=True)


def iter_results(
    data_dir: str | Path,
    campaign_id: str,
    filters: Filters = None,
    *,
    indices: Iterable[int] | None = None,
    files_per_batch: int = 8,
) -> Iterator[pa.Table]:
    """The rows of :func:`read_results` (all columns), as tables of at most
    ``files_per_batch`` chunk files each, in ``index`` order, all with one schema (the files'
    unified one): memory grows with the batch, not with the campaign. Nothing is yielded when
    there is no file."""
    files = _chunk_files(data_dir, campaign_id)
    if indices is not None:
        keep = {_validate_index(i) for i in indices}
        files = {i: f for i, f in files.items() if i in keep}
    paths = list(files.values())  # by chunk index: chunks hold consecutive realisations
    if not paths:
        return
    try:
        schemas = [pq.read_schema(f) for f in paths]
        schema = pa.unify_schemas(schemas, promote_options="permissive")
        schema = schema.with_metadata(schemas[0].metadata)
    except (pa.ArrowException, OSError) as exc:
        raise ResultsError(f"cannot read results: {exc}") from exc
    expr = pq.filters_to_expression(filters) if isinstance(filters, list) else filters
    for start in range(0, len(paths), files_per_batch):
        group = paths[start : start + files_per_batch]
        try:
            dataset = ds.dataset([str(f) for f in group], schema=schema, format="parquet")
            table = dataset.to_table(filter=expr)
        except (pa.ArrowException, OSError) as exc:
            raise ResultsError(f"cannot read results: {exc}") from exc
        if INDEX_COLUMN in schema.names:
            table = table.sort_by(INDEX_COLUMN)
        yield table


def export(
    data_dir: str | Path,
    campaign_id: str,
    path: str | Path,
    format: Literal["csv", "parquet"] = "csv",
    *,
    indices: Iterable[int] | None = None,
) -> int:
    """Write the campaign's results to one file ``path`` (CSV or Parquet); returns the row count.

    The file is written atomically (temporary file beside it, then renamed); its folder is
    created if needed."""
    if format not in EXPORT_FORMATS:
        raise ValueError(f"format must be one of {', '.join(EXPORT_FORMATS)}, not {format!r}")
    df = read_results(data_dir, campaign_id, indices=indices)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp_name = f".{target.name}.{secrets.token_hex(4)}.tmp"
    if format == "csv":
        _atomic_write(target, tmp_name, lambda f: df.to_csv(f, index=False))
    else:
        table = pa.Table.from_pandas(df, preserve_index=False)
        _atomic_write(target, tmp_name, lambda f: pq.write_table(table, f))
    return len(df)


def delete_results(data_dir: str | Path, campaign_id: str) -> bool:
    """Remove the campaign's results folder; ``False`` if there was none."""
    folder = campaign_dir(data_dir, campaign_id)
    if not folder.exists():
        return False
    shutil.rmtree(folder)
    _fsync_dir(folder.parent)
    return True
