"""simcore.cases.matpower: the WSCC 9-bus in MATPOWER case9 numbering, notes, and errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from simcore.case import CaseError
from simcore.cases import load_case
from simcore.cases.errors import CaseFileError
from simcore.cases.matpower import read_matpower
from simcore.powerflow import solve_power_flow

DATA = Path(__file__).resolve().parents[1] / "data"
CASE9 = DATA / "wscc9_matpower.m"
# built-in (Anderson-Fouad) bus -> the same bus in MATPOWER case9 numbering, by role:
# generators 1-3 keep their numbers; load A (125 MW) is 9, load B (90 MW) 5, load C (100 MW) 7;
# the HV side of generator 2 is 8, of generator 3 is 6
ROLE = {1: 1, 2: 2, 3: 3, 4: 4, 5: 9, 6: 5, 7: 8, 8: 7, 9: 6}

TINY = """function mpc = tiny
mpc.version = '2';
mpc.baseMVA = 100;
mpc.bus = [
  10  3  0   0   0  0  1  1.0  0  20  1  1.1  0.9;
  20  1  50  10  0  5  1  1.0  0  20  1  1.1  0.9;   % 5 Mvar capacitor
  30  2  0   0   0  0  1  1.0  0  20  1  1.1  0.9;   % PV bus, generator out of service
  40  4  10  0   0  0  1  1.0  0  20  1  1.1  0.9;   % isolated
];
mpc.gen = [
  10  50  0  Inf  -Inf  1.01  0  1 ...
      100  0;
  30  10  0  50   -50   1.02  100  0  100  0;
  40  10  0  50   -50   1.0   100  1  100  0;
];
mpc.branch = [
  10  20  0.01  0.1  0.02  0  0  0  0     0  1  -360  360;
  20  30  0.01  0.1  0.02  0  0  0  0.98  5  1  -360  360;
  30  40  0.01  0.1  0.02  0  0  0  0     0  1  -360  360;
];
mpc.bus_name = {
  'Slack';
  'Load';
  'PV';
  'Island';
};
mpc.areas = [1 10];
"""


def _write(tmp_path: Path, text: str, name: str = "case.m") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_case9_numbering_gives_the_builtin_power_flow():
    ours, theirs = load_case("wscc9"), read_matpower(CASE9)
    assert theirs.bus_numbers == list(range(1, 10))
    assert sorted(ld.bus for ld in theirs.loads) == [5, 7, 9]
    pf_a, pf_b = solve_power_flow(ours), solve_power_flow(theirs)
    for af, mp in ROLE.items():
        i, j = ours.bus_index(af), theirs.bus_index(mp)
        assert abs(pf_a.v[i] - pf_b.v[j]) < 1e-9, (af, mp)
        assert abs(pf_a.theta[i] - pf_b.theta[j]) < 1e-9, (af, mp)
    gen_a = {g.bus: k for k, g in enumerate(ours.generators)}
    gen_b = {g.bus: k for k, g in enumerate(theirs.generators)}
    for bus in (1, 2, 3):
        assert pf_a.gen_p[gen_a[bus]] == pytest.approx(pf_b.gen_p[gen_b[bus]], abs=1e-9)
        assert pf_a.gen_q[gen_a[bus]] == pytest.approx(pf_b.gen_q[gen_b[bus]], abs=1e-9)


def test_case9_fields_and_notes():
    case = load_case(CASE9)  # by suffix
    assert case.name == "wscc9_matpower" and case.base_mva == 100.0 and case.f_hz == 60.0
    assert [g.mbase for g in case.generators] == [247.5, 192.0, 128.0]
    assert [g.machine_id for g in case.generators] == ["1", "1", "1"]
    assert len(case.branches) == 9  # the out-of-service row is left out
    assert case.branches[0].ratio == 1.0 and case.branches[1].ratio == 0.0
    notes = "\n".join(case.notes)
    assert "line 55: mpc.gencost ignored" in notes
    assert "line 34: generator at bus 3 is out of service" in notes
    assert "line 49: branch 9-5 is out of service" in notes


def test_tiny_case_conversions(tmp_path):
    case = read_matpower(_write(tmp_path, TINY), f_hz=50.0)
    assert case.f_hz == 50.0
    assert case.bus_numbers == [10, 20, 30]
    assert [b.kind for b in case.buses] == ["slack", "pq", "pq"]  # PV without generator
    assert [b.name for b in case.buses] == ["Slack", "Load", "PV"]
    assert case.shunts[0].bus == 20 and case.shunts[0].b == pytest.approx(0.05)
    assert case.loads[0].p == pytest.approx(0.5) and case.loads[0].q == pytest.approx(0.1)
    (gen,) = case.generators
    assert (gen.q_min, gen.q_max) == (-99.0, 99.0)  # +-Inf: no limit
    assert gen.mbase == 100.0  # MBASE 0: baseMVA
    assert gen.p == pytest.approx(0.5) and gen.v_set == 1.01
    assert len(case.branches) == 2
    assert case.branches[1].ratio == 0.98 and case.branches[1].shift_deg == 5.0
    notes = "\n".join(case.notes)
    for text in ("bus 40 is isolated", "generator at isolated bus 40", "branch 30-40 touches",
                 "PV bus 30 has no in-service generator", "mpc.areas ignored",
                 "MBASE 0.0; baseMVA 100.0 used"):
        assert text in notes, text
    pf = solve_power_flow(case)
    assert pf.max_mismatch < 1e-10


def test_generator_at_a_pq_bus_injects_its_q(tmp_path):
    text = TINY.replace("  30  10  0  50   -50   1.02  100  0",
                        "  20  10  7  50   -50   1.02  100  1")
    case = read_matpower(_write(tmp_path, text))
    pf = solve_power_flow(case)
    k = [g.bus for g in case.generators].index(20)
    assert pf.gen_q[k] == pytest.approx(0.07, abs=1e-12)
    assert pf.gen_p[k] == pytest.approx(0.10, abs=1e-12)
    assert "gen 2 at PQ bus 20: a fixed P + jQ injection" in "\n".join(case.notes)


@pytest.mark.parametrize(
    ("edit", "line", "field", "reason"),
    [
        (("  20  1  50  10", "  20  1  5O  10"), 6, "mpc.bus row 2, column 3 (PD)",
         "'5O' is not a number"),
        (("  20  1  50  10", "  20  7  50  10"), 6, "mpc.bus row 2, column 2 (BUS_TYPE)",
         "7 is not a bus type"),
        (("  20  30  0.01  0.1", "  20  99  0.01  0.1"), 18, "mpc.branch row 2, column 2 (T_BUS)",
         "bus 99 is not in mpc.bus"),
        (("  30  10  0  50   -50   1.02  100  0  100  0;", "  30  10  0  50;"), 13,
         "mpc.gen row 2", "4 columns, at least 8 needed"),
        (("  20  1  50  10", "  10  1  50  10"), 6, "mpc.bus row 2, column 1 (BUS_I)",
         "bus 10 defined twice"),
        (("mpc.version = '2';", "mpc.version = '1';"), 2, "mpc.version", "not supported"),
        (("mpc.baseMVA = 100;", "mpc.baseMVA = 0;"), 3, "mpc.baseMVA", "must be > 0"),
        (("  10  3  0", "  10  1  0"), 4, "mpc.bus", "no reference bus"),
        (("  30  2  0   0   0  0  1  1.0", "  30  3  0   0   0  0  1  1.0"), 7,
         "mpc.bus bus 30", "reference bus (type 3) without an in-service generator"),
    ],
)
def test_errors_name_file_line_and_field(tmp_path, edit, line, field, reason):
    old, new = edit
    assert old in TINY
    text = TINY.replace(old, new, 1)
    path = _write(tmp_path, text, "bad.m")
    with pytest.raises(CaseFileError) as info:
        load_case(path)
    err = info.value
    assert isinstance(err, CaseError)
    assert (err.file, err.line, err.field) == (str(path), line, field)
    assert reason in err.reason
    assert str(err).startswith(f"{path}: line {line}: ")


def test_statements_other_than_assignments(tmp_path):
    with pytest.raises(CaseFileError, match=r"line 28: statement 'mpc.branch\(1, 3\) = 0.02;' "
                       "is not a plain"):
        read_matpower(_write(tmp_path, TINY + "mpc.branch(1, 3) = 0.02;\n"))
    case = read_matpower(_write(tmp_path, TINY + "disp('hello')\nend\n"))
    assert "line 28: statement \"disp('hello')\" ignored" in "\n".join(case.notes)


def test_missing_matrix_and_unclosed_matrix(tmp_path):
    no_gen = TINY[: TINY.index("mpc.gen")] + TINY[TINY.index("mpc.branch"):]
    with pytest.raises(CaseFileError, match=r"mpc\.gen: missing") as info:
        read_matpower(_write(tmp_path, no_gen))
    assert info.value.line is None
    unclosed = TINY.replace("];\nmpc.bus_name", "\nmpc.bus_name").split("mpc.bus_name")[0]
    with pytest.raises(CaseFileError, match=r"line 16: mpc\.branch: ']' closing the matrix"):
        read_matpower(_write(tmp_path, unclosed, "open.m"))


def test_reference_bus_without_generator(tmp_path):
    text = TINY.replace("  10  50  0  Inf  -Inf  1.01  0  1", "  10  50  0  Inf  -Inf  1.01  0  0")
    with pytest.raises(CaseFileError, match=r"line 5: mpc\.bus bus 10: reference bus"):
        read_matpower(_write(tmp_path, text))


def test_case_error_pickles():
    import pickle

    err = CaseFileError("x.m", 3, "mpc.bus", "bad")
    back = pickle.loads(pickle.dumps(err))
    assert (back.file, back.line, back.field, str(back)) == ("x.m", 3, "mpc.bus", str(err))


def test_a_zero_impedance_branch_is_read_and_its_buses_merged(tmp_path):
    text = TINY.replace("  20  30  0.01  0.1  0.02  0  0  0  0.98  5",
                        "  20  30  0  0  0  0  0  0  0  0")
    text = text.replace("  30  10  0  50   -50   1.02  100  0",
                        "  30  10  0  50   -50   1.02  100  1")  # the PV unit in service
    case = read_matpower(_write(tmp_path, text))
    br = next(b for b in case.branches if (b.from_bus, b.to_bus) == (20, 30))
    assert (br.r, br.x) == (0.0, 0.0)
    assert "branch 20-30 has BR_R = BR_X = 0: a zero-impedance branch" in "\n".join(case.notes)
    pf = solve_power_flow(case)
    i, j = case.bus_index(20), case.bus_index(30)
    assert pf.v[i] == pf.v[j] == pytest.approx(1.02, abs=1e-12)  # the PV bus holds both
    assert pf.max_mismatch < 1e-12
