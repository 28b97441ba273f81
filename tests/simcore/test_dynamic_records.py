"""simcore.dynamic_records: the core case type knows no file format, the DYR reader knows no
``Case``, and the format-free container attached to a case behaves as the reader's."""

from __future__ import annotations

import ast
from pathlib import Path

from simcore.cases import load_case
from simcore.cases.attach import DYR_MACHINE_MODELS, attach_dyr
from simcore.cases.psse_dyr import DyrRecord, read_dyr
from simcore.dynamic_records import DynamicRecords

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


def _imported(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names), type-checking blocks included."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
    return names


def test_case_module_knows_no_file_format():
    imported = _imported(ROOT / "simcore" / "case.py")
    assert not {n for n in imported if n.startswith("simcore.cases")}, imported


def test_dyr_reader_knows_no_case():
    imported = _imported(ROOT / "simcore" / "cases" / "psse_dyr.py")
    assert "simcore.case" not in imported, imported


def test_reader_produces_the_neutral_container():
    data = read_dyr(DATA / "wscc9.dyr")
    assert type(data) is DynamicRecords
    assert data.records and all(isinstance(r, DyrRecord) for r in data.records)


def test_attach_matches_load_case():
    plain = load_case(DATA / "wscc9_v33.raw")
    via_load = load_case(DATA / "wscc9_v33.raw", dyr=DATA / "wscc9.dyr")
    via_attach = attach_dyr(plain, DATA / "wscc9.dyr")
    assert isinstance(via_attach.dynamics, DynamicRecords)
    assert via_attach.dynamics == via_load.dynamics
    assert via_attach.notes == via_load.notes
    assert DYR_MACHINE_MODELS == "GENCLS/GENROU/GENSAL"
