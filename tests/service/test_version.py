"""service.version: one source for the version (the package metadata, else the checkout's
pyproject.toml), read from a leaf module that every user imports at the top."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import simcore
from service import version as version_module
from service.api.app import create_app
from service.api.settings import ServiceSettings
from service.version import (
    DISTRIBUTION,
    PYPROJECT,
    resolve_version,
    version,
    version_from_pyproject,
)

ROOT = Path(__file__).resolve().parents[2]


def test_the_checkout_pyproject_is_the_source():
    written = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert PYPROJECT == ROOT / "pyproject.toml"
    assert version_from_pyproject(PYPROJECT) == written
    assert version() == metadata.version(DISTRIBUTION)
    assert not hasattr(simcore, "__version__")  # no second copy of the number


def test_uninstalled_checkout_falls_back_to_pyproject(tmp_path, monkeypatch):
    path = tmp_path / "pyproject.toml"
    path.write_text('[project]\nname = "gsc-tuner"\nversion = "9.8.7"\n')

    def not_installed(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(version_module.metadata, "version", not_installed)
    assert resolve_version(DISTRIBUTION, path) == "9.8.7"


@pytest.mark.parametrize(("text", "needle"), [
    (None, "not found"),
    ('[project]\nname = "gsc-tuner"\n', "project.version: missing"),
    ('[project]\nname = "other"\nversion = "1"\n', "project.name is 'other'"),
    ("[project\n", "invalid TOML"),
])
def test_fallback_errors_name_the_file_and_field(tmp_path, text, needle):
    path = tmp_path / "pyproject.toml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(RuntimeError, match=r"pyproject\.toml") as exc:
        version_from_pyproject(path)
    assert needle in str(exc.value)


def test_version_module_is_a_leaf():
    tree = ast.parse(Path(version_module.__file__).read_text())
    imported = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
                for a in n.names}
    imported |= {n.module.split(".")[0] for n in ast.walk(tree)
                 if isinstance(n, ast.ImportFrom) and n.module}
    assert imported <= set(sys.stdlib_module_names) | {"__future__"}, imported


def _lazy_version_imports(path: Path) -> list[int]:
    """Lines of ``version`` imports inside a function body."""
    out = []
    for fn in ast.walk(ast.parse(path.read_text())):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            out += [n.lineno for n in ast.walk(fn) if isinstance(n, ast.ImportFrom)
                    and any(a.name == "version" for a in n.names)]
    return out


@pytest.mark.parametrize("path", sorted((ROOT / "service").rglob("*.py")),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_no_lazy_version_import(path):
    assert _lazy_version_imports(path) == []


def test_cli_and_app_report_it(tmp_path):
    out = subprocess.run([sys.executable, "-m", "service.cli", "--version"], cwd=ROOT,
                         capture_output=True, text=True, check=False)
    assert out.stdout.strip() == f"gsc {version()}", out.stderr
    assert create_app(ServiceSettings(data_dir=tmp_path)).version == version()
