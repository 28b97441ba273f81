"""Case loaders: built-in cases shipped as JSON, and a registry of file formats by suffix.

Registered: ``.json`` (the layout of the built-in cases), ``.m`` (MATPOWER, see
:mod:`simcore.cases.matpower`) and ``.raw`` (PSS/E RAW, see :mod:`simcore.cases.psse_raw`).
A PSS/E DYR file (:mod:`simcore.cases.psse_dyr`) may come with any of them; its records
reach ``Case.dynamics`` through :mod:`simcore.cases.attach`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from simcore.case import Branch, Bus, Case, CaseError, Generator, Load, Shunt

Loader = Callable[[Path], Case]
_LOADERS: dict[str, Loader] = {}


def register_loader(suffix: str, loader: Loader) -> None:
    """Register ``loader`` for files ending in ``suffix`` (e.g. ``".m"``, ``".raw"``)."""
    _LOADERS[suffix.lower()] = loader


def loader_suffixes() -> list[str]:
    """The file suffixes that have a registered loader, sorted (e.g. ``[".json"]``)."""
    return sorted(_LOADERS)


BUILTIN_FILES: dict[str, tuple[str, str | None]] = {
    "activsg2000": ("activsg2000/ACTIVSg2000.raw", "activsg2000/ACTIVSg2000.dyr"),
}
"""Built-in cases shipped as case files (package data under ``simcore/cases/``): name ->
(case file, DYR file or None). Origin and checksums: ``docs/cases.md``."""


def builtin_cases() -> list[str]:
    """Names of the cases shipped with the package."""
    folder = resources.files("simcore.cases")
    names = {p.name[:-5] for p in folder.iterdir() if p.name.endswith(".json")}
    return sorted(names | set(BUILTIN_FILES))


def builtin_case_path(name: str) -> Path:
    """The installed case file of built-in case ``name`` (one of :data:`BUILTIN_FILES`)."""
    if name not in BUILTIN_FILES:
        raise CaseError(f"case {name!r}: not a built-in case file ({', '.join(BUILTIN_FILES)})")
    return Path(str(resources.files("simcore.cases").joinpath(BUILTIN_FILES[name][0])))


def builtin_case_files(name: str) -> tuple[Path, Path | None]:
    """The installed case file and DYR file (or None) of built-in case ``name``."""
    path = builtin_case_path(name)
    dyr = BUILTIN_FILES[name][1]
    return path, None if dyr is None else Path(
        str(resources.files("simcore.cases").joinpath(dyr)))


def load_case(name_or_path: str | Path, dyr: str | Path | None = None) -> Case:
    """Load a built-in case by name, or a case file by path (format chosen by suffix).

    With ``dyr``, the PSS/E DYR file is read too: its records land in ``case.dynamics`` and
    its warnings (unknown models, records without a machine) in ``case.notes``. A built-in
    case shipped with a DYR file (``activsg2000``) comes with it unless ``dyr`` says otherwise.
    """
    case = _load_steady(name_or_path)
    text = str(name_or_path)
    if dyr is None and text in BUILTIN_FILES:
        dyr = builtin_case_files(text)[1]
    if dyr is None:
        return case
    from simcore.cases.attach import attach_dyr

    return attach_dyr(case, dyr)


def _load_steady(name_or_path: str | Path) -> Case:
    text = str(name_or_path)
    if text in BUILTIN_FILES:
        path = builtin_case_path(text)
        return _LOADERS[path.suffix.lower()](path)
    if text in builtin_cases():
        raw = resources.files("simcore.cases").joinpath(f"{text}.json").read_text()
        return case_from_dict(json.loads(raw), source=f"built-in case {text!r}")
    path = Path(text)
    if not path.exists():
        raise CaseError(
            f"case {text!r}: neither a built-in case ({', '.join(builtin_cases())}) nor a file"
        )
    suffix = path.suffix.lower()
    if suffix not in _LOADERS:
        raise CaseError(f"{path}: no loader for {suffix!r} files (known: {sorted(_LOADERS)})")
    return _LOADERS[suffix](path)


def _load_json(path: Path) -> Case:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CaseError(f"{path}: line {exc.lineno}: invalid JSON ({exc.msg})") from None
    return case_from_dict(data, source=str(path))


def _build(cls: type, group: str, i: int, item: Any, source: str) -> Any:
    if not isinstance(item, dict):
        raise CaseError(f"{source}: {group}[{i}]: expected an object")
    try:
        return cls(**item)
    except TypeError as exc:
        raise CaseError(f"{source}: {group}[{i}]: {exc}") from None


def case_from_dict(data: dict[str, Any], source: str = "case") -> Case:
    """Build a :class:`Case` from the JSON layout of ``simcore/cases/*.json``."""
    for key in ("name", "base_mva", "f_hz", "buses"):
        if key not in data:
            raise CaseError(f"{source}: missing field {key!r}")
    groups = {"buses": Bus, "loads": Load, "shunts": Shunt, "generators": Generator,
              "branches": Branch}
    parts = {
        group: tuple(_build(cls, group, i, it, source) for i, it in enumerate(data.get(group, [])))
        for group, cls in groups.items()
    }
    try:
        return Case(name=str(data["name"]), base_mva=data["base_mva"], f_hz=data["f_hz"],
                    **parts)
    except CaseError as exc:
        raise CaseError(f"{source}: {exc}") from None


def _register_builtin_formats() -> None:
    from simcore.cases.matpower import read_matpower
    from simcore.cases.psse_raw import read_raw

    register_loader(".json", _load_json)
    register_loader(".m", read_matpower)
    register_loader(".raw", read_raw)


_register_builtin_formats()
