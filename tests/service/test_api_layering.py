"""The REST service is thin: its modules import ``campaigns`` and ``storage``, never the
simulator (``simcore``) directly, and importing the app does not load the simulator."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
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


def test_the_rest_app_does_not_load_the_simulator():
    """Importing the REST app (and so starting the service) loads neither numba nor the
    integrator: the campaign code it uses imports the simulator only when a campaign is
    prepared, run or re-simulated (campaigns.orchestrate, campaigns.resimulate)."""
    code = ("import sys; import service.api.app; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'numba' "
            "or m in ('simcore.integrate', 'simcore.run', 'simcore.system', 'campaigns.chunk')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.stdout.strip() == "[]", out.stdout
