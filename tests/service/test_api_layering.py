"""The REST service is thin: its modules import ``campaigns`` and ``storage``, never the
simulator (``simcore``) directly."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MODULES = [*sorted((ROOT / "service" / "api").glob("*.py")), ROOT / "service" / "serve_cmd.py"]


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_service_modules_do_not_import_the_simulator(path):
    assert "simcore" not in _imports(path)
