"""The import graph's contracts (``[tool.importlinter]`` in pyproject.toml) hold, and break on
an upward import or a new loop: checked by running lint-imports on the repository and on a
copy of its packages with one import injected."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("service", "campaigns", "simcore", "storage")
CONTRACTS = ("layers", "acyclic", "simulator", "workers")


def lint_imports(root: Path, *contracts: str) -> subprocess.CompletedProcess:
    """lint-imports (no cache) in ``root``, on its own packages; ``contracts``: only these."""
    code = ("import sys; from importlinter.cli import lint_imports; sys.exit(lint_imports("
            f"no_cache=True, no_logo=True, limit_to_contracts={contracts!r}))")
    return subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                          text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(root)})


def test_the_contracts_hold():
    out = lint_imports(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert f"Contracts: {len(CONTRACTS)} kept, 0 broken." in out.stdout, out.stdout


@pytest.fixture(scope="module")
def copy(tmp_path_factory) -> Path:
    """The four packages (their Python files) and pyproject.toml, in a fresh folder."""
    root = tmp_path_factory.mktemp("graph")
    for name in PACKAGES:
        shutil.copytree(ROOT / name, root / name, ignore=lambda d, names: [
            n for n in names if not (n.endswith(".py") or (Path(d) / n).is_dir())
            or n == "__pycache__"])
    shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
    out = lint_imports(root)
    assert out.returncode == 0, out.stdout + out.stderr  # the copy as it is: kept
    return root


INJECTIONS = {
    # an arrow up: the simulator imports the campaign layer, lazily (a function-level import)
    "simcore-to-campaigns": ("simcore/units.py", "def _up():\n    from campaigns import columns\n"
                             "    return columns\n", "layers"),
    # storage and simcore are independent
    "storage-to-simcore": ("storage/tables.py", "import simcore.units\n", "layers"),
    # a loop inside a package: repository imports tables, tables imports repository back
    "loop-in-storage": ("storage/tables.py", "import storage.repository\n", "acyclic"),
    # a loop among campaigns' modules: analysis <- maps, maps <- analysis
    "loop-in-campaigns": ("campaigns/analysis.py", "def _loop():\n    import campaigns.maps\n",
                          "acyclic"),
    "simcore-to-http": ("simcore/case.py", "import fastapi\n", "simulator"),
    "worker-to-storage": ("campaigns/sampling.py", "import storage.parquet\n", "workers"),
}


@pytest.mark.parametrize("name", INJECTIONS)
def test_an_injected_import_breaks_its_contract(copy, name):
    path, code, contract = INJECTIONS[name]
    target = copy / path
    original = target.read_text()
    try:
        target.write_text(original + "\n\n" + code)
        out = lint_imports(copy, contract)
    finally:
        target.write_text(original)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "BROKEN" in out.stdout and "0 kept, 1 broken" in out.stdout, out.stdout
