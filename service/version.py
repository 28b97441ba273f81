"""The product's version, from one source: the package metadata of ``gsc-tuner`` (written once,
as ``version`` in ``pyproject.toml``).

A leaf module (standard library only), so that the command line, the REST app and the routes
import it at the top without an import loop. In a source checkout that is not installed, the
version is read from the checkout's ``pyproject.toml``.
"""

from __future__ import annotations

import functools
import tomllib
from importlib import metadata
from pathlib import Path

DISTRIBUTION = "gsc-tuner"
PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


@functools.cache
def version() -> str:
    """The installed distribution's version, else the source checkout's ``pyproject.toml``."""
    return resolve_version(DISTRIBUTION, PYPROJECT)


def resolve_version(distribution: str, pyproject: Path) -> str:
    """``distribution``'s metadata version; where it is not installed, ``[project] version``
    of ``pyproject`` (whose ``[project] name`` must be ``distribution``)."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return version_from_pyproject(pyproject, distribution)


def version_from_pyproject(path: Path, distribution: str = DISTRIBUTION) -> str:
    """``[project] version`` of ``path``; raises :class:`RuntimeError` naming the file and the
    field when the file, the field or the project name is not what a checkout has."""
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise RuntimeError(f"{path}: not found: {distribution} is neither installed nor run "
                           "from its source checkout") from None
    except tomllib.TOMLDecodeError as exc:
        raise RuntimeError(f"{path}: invalid TOML ({exc})") from None
    project = data.get("project", {})
    if project.get("name") != distribution:
        raise RuntimeError(f"{path}: project.name is {project.get('name')!r}, expected "
                           f"{distribution!r}")
    value = project.get("version")
    if not isinstance(value, str) or not value:
        raise RuntimeError(f"{path}: project.version: missing (a non-empty string is needed)")
    return value
