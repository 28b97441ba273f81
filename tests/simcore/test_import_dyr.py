"""simcore.cases.psse_dyr: typed records, named parameter views, unknown records reported,
matching to the case's machines, and the error classes."""

from __future__ import annotations

from pathlib import Path

import pytest

from simcore.case import CaseError
from simcore.cases import load_case
from simcore.cases.errors import CaseFileError
from simcore.cases.psse_dyr import (
    GENROU,
    IEEEST,
    MODELS,
    DyrRecord,
    UnknownRecord,
    mapping_warning,
    read_dyr,
)

DATA = Path(__file__).resolve().parents[1] / "data"
DYR = DATA / "wscc9.dyr"
RAW = DATA / "wscc9_v33.raw"
TEXT = DYR.read_text()


def _write(tmp_path: Path, text: str, name: str = "bad.dyr") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_records_are_typed_with_their_lines():
    data = read_dyr(DYR)
    assert [(r.model, r.bus, r.machine_id, r.line) for r in data.records] == [
        ("GENCLS", 1, "1", 3), ("GENROU", 2, "1", 4), ("GENSAL", 3, "1", 7),
        ("IEEEX1", 1, "1", 8), ("ESDC1A", 2, "1", 10), ("TGOV1", 1, "1", 12),
        ("IEEEST", 3, "1", 13),
    ]
    genrou = data.by_model("GENROU")[0]
    assert len(genrou.params) == 14 and genrou.params[-3:] == (0.1, 0.0, 0.0)
    assert all(isinstance(p, float) for r in data.records for p in r.params)


def test_named_parameter_views():
    data = read_dyr(DYR)
    gen = data.for_machine(2, "1")
    assert set(gen) == {"machine", "exciter"}
    view = gen["machine"].view()
    assert isinstance(view, GENROU)
    assert (view.Td0_p, view.Td0_pp, view.Tq0_p, view.Tq0_pp, view.H) == (6.0, 0.05, 0.535,
                                                                           0.05, 3.3333)
    assert (view.Xd, view.Xq, view.Xd_p, view.Xq_p, view.Xd_pp, view.Xl) == (
        1.71994, 1.65984, 0.23002, 0.37805, 0.2, 0.1)
    assert GENROU.symbols() == ("T'do", "T''do", "T'qo", "T''qo", "H", "D", "Xd", "Xq", "X'd",
                                "X'q", "X''d", "Xl", "S(1.0)", "S(1.2)")
    assert gen["exciter"].named()["KA"] == 20.0 and gen["exciter"].named()["SE(E2)"] == 1.28836
    assert data.for_machine(1, "1")["machine"].view().H == 9.5515
    assert data.for_machine(1, "1")["governor"].view().R == 0.05
    pss = data.for_machine(3, "1")["stabilizer"].view()
    assert isinstance(pss, IEEEST) and (pss.ICS, pss.IB, pss.KS, pss.T5) == (1, 0, 5.0, 10.0)
    sizes = {name: len(cls.symbols()) for name, cls in MODELS.items()}
    assert sizes == {"GENCLS": 2, "GENROU": 14, "GENSAL": 12, "ESDC1A": 16, "IEEEX1": 16,
                     "TGOV1": 7, "IEEEST": 19}
    assert [r.family for r in data.records] == ["machine"] * 3 + ["exciter"] * 2 + [
        "governor", "stabilizer"]


def test_unknown_records_are_reported_by_name_and_line():
    data = read_dyr(DYR)
    assert data.unknown == (UnknownRecord("HYGOV", "3", 16),)
    assert data.warnings == ("wscc9.dyr: line 16: HYGOV record ignored (model not supported "
                             "by simcore)",)


def test_load_case_attaches_the_dyr_data():
    case = load_case(RAW, dyr=DYR)
    assert case.dynamics is not None and len(case.dynamics.records) == 7
    assert "HYGOV record ignored" in "\n".join(case.notes)
    plain = load_case(RAW)
    assert plain.dynamics is None and case == plain  # dynamics and notes do not compare
    builtin = load_case("wscc9", dyr=DYR)  # no machine IDs: the only machine at each bus
    assert {r.machine_id for r in builtin.dynamics.records} == {""}
    assert builtin.dynamics.for_machine(2, "")["machine"].model == "GENROU"


def test_records_without_a_machine_and_machines_without_a_record(tmp_path):
    text = TEXT.replace("1 'GENCLS' 1   9.5515  0.0 /", "5 'GENCLS' 1   9.5515  0.0 /")
    case = load_case(RAW, dyr=_write(tmp_path, text, "w.dyr"))
    warnings = "\n".join(case.dynamics.warnings)
    assert "w.dyr: line 3: GENCLS for machine '1' at bus 5: no such in-service generator" in (
        warnings)
    assert "generator '1' at bus 1 has no machine model" in warnings
    assert all(r.bus != 5 for r in case.dynamics.records)


def test_andes_style_records_are_unknown_not_errors(tmp_path):
    path = _write(tmp_path, TEXT + "  Line  'Toggle'  Line_1  1.0 /\n", "t.dyr")
    data = read_dyr(path)
    assert data.unknown[-1] == UnknownRecord("TOGGLE", "Line", 18)
    assert "line 18: TOGGLE record ignored (not a PSS/E machine record (bus field 'Line'))" in (
        data.warnings[-1])


def test_mapping_warning_text():
    rec = DyrRecord("GENROU", 2, "1", (0.0,) * 14, 4)
    assert mapping_warning(rec, "the sixth-order machine", "no saturation", file=DYR) == (
        "wscc9.dyr: line 4: GENROU of machine '1' at bus 2 mapped to the nearest simcore "
        "model, the sixth-order machine (no saturation)")
    assert mapping_warning(rec, "two-axis").startswith("line 4: GENROU")


@pytest.mark.parametrize(
    ("old", "new", "line", "field", "reason"),
    [
        # a bad number: the line of the token and the parameter named
        ("3.3333  0.0   1.71994", "3.3333  0.0   1.7x994", 5, "GENROU Xd (parameter 7)",
         "'1.7x994' is not a number"),
        ("1 'TGOV1' 1   0.05 0.5 1.0 0.0 3.0 10.0 0.0 /", "1 'TGOV1' 1   0.05 0.5 1.0 0.0 /", 12,
         "TGOV1", "4 parameters, 7 expected (R, T1, VMAX, VMIN, T2, T3, Dt)"),
        ("3 'IEEEST' 1  1 0", "3 'IEEEST' 1  1.5 0", 13, "IEEEST ICS (parameter 1)",
         "'1.5' is not an integer"),
        ("1 'TGOV1' 1", "X 'TGOV1' 1", 12, "TGOV1 IBUS", "'X' is not an integer"),
        ("2 'ESDC1A' 1", "1 'ESDC1A' 1", 10, "ESDC1A",
         "a second exciter model for machine '1' at bus 1 (the first is on line 8)"),
    ],
)
def test_errors_name_file_line_and_field(tmp_path, old, new, line, field, reason):
    assert TEXT.count(old) == 1
    path = _write(tmp_path, TEXT.replace(old, new))
    with pytest.raises(CaseFileError) as info:
        load_case(RAW, dyr=path)
    err = info.value
    assert isinstance(err, CaseError)
    assert (err.file, err.line, err.field) == (str(path), line, field)
    assert reason in err.reason, err.reason


def test_missing_terminator(tmp_path):
    text = TEXT.replace("0.0 /   not read by simcore: reported", "0.0")
    with pytest.raises(CaseFileError, match=r"line 16: HYGOV record: missing '/' terminator"):
        read_dyr(_write(tmp_path, text))


def test_andes_ieee14_dyr():
    andes = pytest.importorskip("andes")
    path = Path(andes.__file__).parent / "cases" / "ieee14" / "ieee14.dyr"
    case = load_case(path.with_suffix(".raw"), dyr=path)
    data = case.dynamics
    assert [r.model for r in data.records].count("GENROU") == 5
    assert {r.model for r in data.records} == {"GENROU", "TGOV1", "IEEEST"}
    assert {u.model for u in data.unknown} == {"ST2CUT", "ESST3A", "EXST1", "IEEEG1", "TOGGLE"}
    assert len(data.warnings) == len(data.unknown)
    assert data.for_machine(1, "1")["machine"].view().H == 4.0
