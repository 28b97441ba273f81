"""simcore.cases.tokens: the one PSS/E field splitter, in its RAW and DYR uses."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from simcore.cases.errors import CaseFileError
from simcore.cases.psse_dyr import read_dyr
from simcore.cases.tokens import LineFields, split_line, split_record

CASES = Path(__file__).resolve().parents[2] / "simcore" / "cases"


def test_fields_and_flags():
    assert split_line("1 'GENCLS' 1 3.0 0.0 / comment 'x") == LineFields(
        ["1", "GENCLS", "1", "3.0", "0.0"], True, None)
    assert split_line("2, 'GEN ROU',, 4") == LineFields(["2", "GEN ROU", None, "4"], False,
                                                         None)
    assert split_line("3 'A/B") == LineFields(["3", "A/B"], False, "'")
    assert split_line('"x, y" z') == LineFields(["x, y", "z"], False, None)
    assert split_line("") == LineFields([], False, None)


def test_split_record_is_the_fields():
    text = "8,'L',230,1,,,1.1 / c"
    assert split_record(text) == split_line(text).fields == [
        "8", "L", "230", "1", None, None, "1.1"]


def test_dyr_drops_empty_fields_and_strips_quoted_names(tmp_path):
    path = tmp_path / "a.dyr"
    path.write_text("1, ' GENCLS ',, '1', 3.0,\n 0.0 /\n")
    data = read_dyr(path)
    assert [(r.model, r.bus, r.machine_id, r.params, r.line) for r in data.records] == [
        ("GENCLS", 1, "1", (3.0, 0.0), 1)]


def test_dyr_unclosed_quote_names_the_line(tmp_path):
    path = tmp_path / "b.dyr"
    path.write_text("1 'GENCLS' 1 3.0 0.0 /\n2 'GENCLS 1 3.0 0.0 /\n")
    with pytest.raises(CaseFileError, match="line 2") as exc:
        read_dyr(path)
    assert "unclosed ' quote" in str(exc.value)


@pytest.mark.parametrize("reader", ["psse_raw.py", "psse_dyr.py"])
def test_readers_have_no_quote_handling_of_their_own(reader):
    """No string of quote characters (``"'\\""``, the old character tests) outside tokens.py."""
    text = (CASES / reader).read_text()
    assert "from simcore.cases.tokens import" in text
    consts = [n.value for n in ast.walk(ast.parse(text))
              if isinstance(n, ast.Constant) and isinstance(n.value, str)]
    assert not [c for c in consts if "'" in c and '"' in c and len(c) <= 3]
