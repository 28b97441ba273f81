"""Uploaded case files: ``<data_dir>/cases/<id><suffix>``, written atomically.

The id is 32 lowercase hex digits made by the store (uuid4) and the suffix must match
``\\.[a-z0-9]{1,8}``, so no client string ever becomes part of a path. One case may have
companion files with the same id and other suffixes (a ``.dyr`` beside a ``.raw``).
"""

from __future__ import annotations

import contextlib
import re
import secrets
from pathlib import Path

from storage.parquet import _atomic_write, _ensure_dir

CASES_DIR = "cases"
_ID_RE = re.compile(r"[0-9a-f]{32}")
_SUFFIX_RE = re.compile(r"\.[a-z0-9]{1,8}")


def validate_suffix(suffix: str) -> str:
    """``suffix`` if it is a dot and 1 to 8 lowercase letters or digits; else ``ValueError``."""
    if not isinstance(suffix, str) or not _SUFFIX_RE.fullmatch(suffix):
        raise ValueError(f"invalid case file suffix {suffix!r}: expected e.g. '.json'")
    return suffix


def case_file(data_dir: str | Path, case_id: str, suffix: str) -> Path:
    """The path of the case's file with ``suffix`` (not created)."""
    if not isinstance(case_id, str) or not _ID_RE.fullmatch(case_id):
        raise ValueError(f"invalid case id {case_id!r}: expected 32 lowercase hex digits")
    return Path(data_dir) / CASES_DIR / f"{case_id}{validate_suffix(suffix)}"


def write_case_files(data_dir: str | Path, case_id: str, files: dict[str, bytes]) -> Path:
    """Write ``{suffix: content}`` for the case; returns the folder."""
    folder = Path(data_dir) / CASES_DIR
    _ensure_dir(folder)
    for suffix, content in files.items():
        final = case_file(data_dir, case_id, suffix)
        _atomic_write(final, f".{final.name}.{secrets.token_hex(4)}.tmp",
                      lambda f, c=content: f.write(c))
    return folder


def delete_case_files(data_dir: str | Path, case_id: str, suffixes: list[str]) -> None:
    """Remove the case's files (those missing are ignored)."""
    for suffix in suffixes:
        with contextlib.suppress(FileNotFoundError):
            case_file(data_dir, case_id, suffix).unlink()
