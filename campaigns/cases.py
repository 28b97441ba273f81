"""Grid cases for campaigns: the built-in ones and files uploaded to a store.

An upload is checked by the loader that ``simcore.cases`` registers for its suffix
(``register_loader``; JSON is built in, other formats plug in the same way) and by a power
flow, before it is kept. Files are named by the store (``<data_dir>/cases/<id><suffix>``), never
by the client, and the id is their content's (:func:`storage.casefiles.content_id`): the same
files uploaded to two servers, or twice to one, get the same id. A spec names an uploaded case
by that id, never by a server path, so its hash does not depend on where the service runs. A
RAW file may come with its DYR companion, stored beside it under the same id (``<id>.raw`` and
``<id>.dyr``).
"""

from __future__ import annotations

import functools
import json
import re
from dataclasses import dataclass

from simcore.case import Case, CaseError
from simcore.cases import BUILTIN_FILES, builtin_cases, load_case, loader_suffixes
from storage import Store
from storage.casefiles import content_id, id_of_case_file
from storage.repository import CaseRecord, NotFound

# formats the product knows about, by suffix; only those with a registered loader are accepted
KNOWN_FORMATS = {".json": "gsc-tuner JSON", ".m": "MATPOWER", ".raw": "PSS/E RAW",
                 ".dyr": "PSS/E DYR"}
COMPANIONS = {".raw": ".dyr"}  # main suffix -> the optional companion's suffix
_SUFFIX_RE = re.compile(r"\.[a-z0-9]{1,8}")


class CaseFormatError(ValueError):
    """A file whose format has no loader (HTTP 415)."""


class CaseUploadError(ValueError):
    """A file that its loader or the power flow rejects; the message names the file and why."""


@dataclass(frozen=True)
class CaseInfo:
    """A case as listed: ``id`` is the built-in name or the upload's id."""

    id: str
    name: str
    source: str  # "builtin" | "uploaded"
    format: str
    buses: int
    generators: int
    branches: int
    loads: int
    filename: str | None = None
    size: int | None = None
    created_at: str | None = None


def _counts(case: Case) -> dict[str, int]:
    return {"buses": len(case.buses), "generators": len(case.generators),
            "branches": len(case.branches), "loads": len(case.loads)}


@functools.cache
def _builtin_case_infos() -> tuple[CaseInfo, ...]:
    """Read once per process: the shipped files do not change (ACTIVSg2000 takes ~2 s)."""
    out = []
    for name in builtin_cases():
        case = load_case(name)
        out.append(CaseInfo(id=name, name=case.name, source="builtin",
                            format=KNOWN_FORMATS[_builtin_suffix(name)], **_counts(case)))
    return tuple(out)


def builtin_case_infos() -> list[CaseInfo]:
    """The cases shipped with the package."""
    return list(_builtin_case_infos())


def _builtin_suffix(name: str) -> str:
    """``.json``, or the suffix of a built-in shipped as a case file (``activsg2000``: ``.raw``)."""
    return "." + BUILTIN_FILES[name][0].rsplit(".", 1)[1] if name in BUILTIN_FILES else ".json"


def uploaded_case_info(rec: CaseRecord) -> CaseInfo:
    info = json.loads(rec.info_json)
    return CaseInfo(id=rec.id, name=rec.name, source="uploaded",
                    format=KNOWN_FORMATS.get(rec.suffix, rec.suffix), filename=rec.filename,
                    size=rec.size, created_at=rec.created_at.isoformat(),
                    **{k: int(info[k]) for k in ("buses", "generators", "branches", "loads")})


def case_infos(store: Store) -> list[CaseInfo]:
    """Built-in cases, then the uploaded ones (oldest first)."""
    return builtin_case_infos() + [uploaded_case_info(r) for r in store.list_cases()]


def readable_formats() -> list[str]:
    """The case file suffixes this process can read (a loader is registered for each)."""
    return loader_suffixes()


def suffix_of(filename: str) -> str:
    """The lowercased suffix of a client's file name (``"grid.JSON"`` -> ``".json"``)."""
    dot = filename.rfind(".")
    suffix = filename[dot:].lower() if dot >= 0 else ""
    if not _SUFFIX_RE.fullmatch(suffix):
        raise CaseFormatError(
            f"file {filename!r}: no usable suffix (expected e.g. .json, .m, .raw)"
        )
    return suffix


def check_format(suffix: str, filename: str) -> None:
    """Raise :class:`CaseFormatError` unless a loader reads ``suffix``."""
    readable = loader_suffixes()
    if suffix in readable:
        return
    what = KNOWN_FORMATS.get(suffix)
    if suffix == ".dyr":
        raise CaseFormatError(f"file {filename!r}: a .dyr file goes with its .raw file "
                              "(upload the .raw as file and the .dyr as dyr)")
    if what:
        raise CaseFormatError(f"file {filename!r}: no loader for {what} ({suffix}) files yet; "
                              f"this server reads {', '.join(readable)}")
    raise CaseFormatError(f"file {filename!r}: unknown case format {suffix!r}; this server reads "
                          f"{', '.join(readable)}")


def upload_case(store: Store, filename: str, content: bytes,
                companion: tuple[str, bytes] | None = None) -> CaseInfo:
    """Validate and keep an uploaded case file (and its companion ``(filename, content)``).

    Raises :class:`CaseFormatError` for a format without a loader and :class:`CaseUploadError`
    for a file that does not load or whose power flow fails; nothing is kept then. Files
    uploaded before (same content, any file name) give the case recorded then."""
    suffix = suffix_of(filename)
    check_format(suffix, filename)
    files = {suffix: content}
    if companion is not None:
        want = COMPANIONS.get(suffix)
        comp_suffix = suffix_of(companion[0])
        if want is None or comp_suffix != want:
            raise CaseUploadError(
                f"file {companion[0]!r}: a {suffix} case takes no companion file"
                if want is None else f"file {companion[0]!r}: expected a {want} file")
        files[comp_suffix] = companion[1]
    try:
        return uploaded_case_info(store.get_case(content_id(files)))
    except NotFound:
        pass
    case_id = store.stage_case(files)
    try:
        try:
            case = load_case(store.staged_case_path(case_id, suffix))
        except CaseError as exc:
            msg = str(exc).replace(str(store.staged_case_path(case_id, suffix)), filename)
            raise CaseUploadError(msg if filename in msg else f"{filename}: {msg}") from None
        except Exception as exc:  # a loader's unexpected error (deep nesting, a parser bug)
            raise CaseUploadError(f"{filename}: cannot be read ({type(exc).__name__}: "
                                  f"{str(exc)[:200]})") from None
        if not case.generators:
            raise CaseUploadError(f"{filename}: the case has no generator to replace by a GSC")
        # imported here: the power flow's network kernels load numba, which a REST process
        # that only reads campaigns never needs (tests/service/test_api_layering.py)
        from simcore.powerflow import solve_power_flow

        try:
            solve_power_flow(case)
        except Exception as exc:  # the power flow's own errors (singular, no convergence)
            raise CaseUploadError(f"{filename}: power flow failed ({exc})") from None
    except BaseException:
        store.discard_case(case_id, list(files))
        raise
    # loaders that name a case after its file (RAW) would give it the stored id: use the client's
    name = filename[: -len(suffix)] if case.name == case_id else case.name
    rec = store.add_case(case_id, name=name, filename=filename, suffixes=list(files),
                         size=sum(len(c) for c in files.values()),
                         info_json=json.dumps(_counts(case)))
    return uploaded_case_info(rec)


def resolve_case_reference(store: Store, name: str) -> str:
    """What a spec's ``grid.case`` says on a shared service, as the spec keeps it: a built-in
    case name (kept), the id of an uploaded case (kept), or a stored case file's path
    (``.../cases/<id><suffix>``, as specs stored before ids replaced paths say) of a case this
    store keeps: its id. Anything else raises ``ValueError``: a client's string is never
    opened as a path."""
    if name in builtin_cases():
        return name
    legacy = id_of_case_file(name)
    try:
        if legacy is not None:
            if not name.endswith(store.get_case(legacy).suffix):
                raise ValueError(name)
            return legacy
        return store.get_case(name).id
    except (NotFound, ValueError):
        raise ValueError(
            f"{name!r} is neither a built-in case ({', '.join(builtin_cases())}) nor the id "
            "of an uploaded case (GET /cases lists them)"
        ) from None


def case_info(store: Store, case_id: str) -> CaseInfo:
    """One case by built-in name or upload id; :class:`storage.repository.NotFound` if none."""
    if case_id in builtin_cases():
        return next(c for c in builtin_case_infos() if c.id == case_id)
    return uploaded_case_info(store.get_case(case_id))


__all__ = ["CaseFormatError", "CaseInfo", "CaseUploadError", "case_info", "case_infos",
           "readable_formats", "resolve_case_reference", "upload_case"]
