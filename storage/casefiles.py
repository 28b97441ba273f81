"""Uploaded case files: ``<data_dir>/cases/<id><suffix>``, written atomically.

The id names the content (:func:`content_id`: 32 lowercase hex digits of a sha256 of the
files), so the same files get the same id on every server, and a spec that names a case by
id means the same grid wherever it is submitted. Cases stored before ids were content hashes
keep their uuid4 ids (the same 32 hex digits). The suffix must match ``\\.[a-z0-9]{1,8}``, so
no client string ever becomes part of a path. One case may have companion files with the same
id and other suffixes (a ``.dyr`` beside a ``.raw``).
"""

from __future__ import annotations

import contextlib
import hashlib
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


def is_case_id(text: str) -> bool:
    """Whether ``text`` has the form of a case id (32 lowercase hex digits)."""
    return isinstance(text, str) and _ID_RE.fullmatch(text) is not None


def content_id(files: dict[str, bytes]) -> str:
    """The id of a case's files ``{suffix: content}`` (the first one the main file): the first
    32 hex digits of the sha256 over each file's suffix, length and bytes, the main file first
    and the companions by suffix. Independent of file names, folders and upload order."""
    if not files:
        raise ValueError("files: at least one file is needed")
    main, *rest = files
    digest = hashlib.sha256()
    for suffix in (main, *sorted(rest)):
        content = files[validate_suffix(suffix)]
        digest.update(f"{suffix}\0{len(content)}\0".encode())
        digest.update(content)
    return digest.hexdigest()[:32]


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


def id_of_case_file(path: str) -> str | None:
    """The case id in a stored case file's path (``.../cases/<id><suffix>``, as specs stored
    before ids replaced paths say), else ``None``."""
    parent, _, name = str(path).replace("\\", "/").rpartition("/")
    if not parent.endswith("/" + CASES_DIR) and parent != CASES_DIR:
        return None
    stem, dot, suffix = name.partition(".")
    if _ID_RE.fullmatch(stem) and _SUFFIX_RE.fullmatch(dot + suffix):
        return stem
    return None
