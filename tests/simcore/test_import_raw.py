"""simcore.cases.psse_raw: the WSCC 9-bus as RAW v33 (and its v32/v34 variants), ZIP loads,
switched shunts, isolated buses, ANDES's own RAW files, and one test per error class."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from simcore.build import GSCSpec, build_system
from simcore.case import Branch, Bus, CaseError, Load, Shunt
from simcore.cases import load_case
from simcore.cases.errors import CaseFileError
from simcore.cases.psse_raw import read_raw, split_record
from simcore.powerflow import PowerFlowOptions, solve_power_flow

DATA = Path(__file__).resolve().parents[1] / "data"
RAW33 = DATA / "wscc9_v33.raw"
TEXT = RAW33.read_text()
LINES = TEXT.splitlines()


def _write(tmp_path: Path, text: str, name: str = "case.raw") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _line_of(start: str) -> int:
    """1-based number of the first line of the v33 test file that starts with ``start``."""
    return next(k for k, line in enumerate(LINES, start=1) if line.startswith(start))


def _edit(old: str, new: str) -> str:
    assert TEXT.count(old) == 1, old
    return TEXT.replace(old, new)


def _same_power_flow(a, b, tol=1e-9):
    pa, pb = solve_power_flow(a), solve_power_flow(b)
    assert a.bus_numbers == b.bus_numbers
    assert np.max(np.abs(pa.v - pb.v)) < tol
    assert np.max(np.abs(pa.theta - pb.theta)) < tol
    assert np.max(np.abs(pa.gen_p - pb.gen_p)) < tol
    assert np.max(np.abs(pa.gen_q - pb.gen_q)) < tol
    return pa, pb


@pytest.fixture(scope="module")
def builtin():
    return load_case("wscc9")


def test_split_record():
    assert split_record("1,'BUS 1, HV', 230.0 / comment, 'x'") == ["1", "BUS 1, HV", "230.0"]
    assert split_record("  7 'A/B'  230.0 1") == ["7", "A/B", "230.0", "1"]
    assert split_record("8,'L',230,1,,,1.1") == ["8", "L", "230", "1", None, None, "1.1"]
    assert split_record("1 , 2 ,3") == ["1", "2", "3"]
    assert split_record(",5") == [None, "5"]
    assert split_record("'' ,'1 '") == ["", "1 "]
    assert split_record("/ only a comment") == []


def test_v33_wscc9_gives_the_builtin_power_flow(builtin):
    case = read_raw(RAW33)
    _same_power_flow(case, builtin)
    assert case.f_hz == 60.0 and case.base_mva == 100.0 and case.name == "wscc9_v33"
    assert [b.kind for b in case.buses] == [b.kind for b in builtin.buses]
    assert case.buses[8].name == "BUS 9, HV"


LOAD_8_2 = "8,'2 ',0,"


def test_v33_fields(builtin):
    case = load_case(RAW33)  # by suffix
    g2 = case.generators[1]
    assert (g2.bus, g2.machine_id, g2.mbase) == (2, "1", 192.0)
    assert g2.x_source == 0.1198 and g2.r_source == 0.0
    assert g2.q == pytest.approx(0.06654) and g2.q_max == 99.0
    t2 = next(br for br in case.branches if br.from_bus == 2)
    assert t2.x == pytest.approx(0.0625, abs=1e-15)  # CZ = 2: 0.12 pu on 192 MVA
    t3 = next(br for br in case.branches if br.from_bus == 3)
    assert t3.ratio == pytest.approx(1.0, abs=1e-15)  # CW = 2: 13.8 kV / 230 kV windings
    assert next(br for br in case.branches if br.from_bus == 8).to_bus == 9  # J = -9
    notes = "\n".join(case.notes)
    for text in (f"line {_line_of('1,    1,     0.000')}: 1 area record(s) skipped",
                 "1 zone record(s) skipped", "1 owner record(s) skipped",
                 f"line {_line_of(LOAD_8_2)}: load '2' at bus 8 out of service",
                 "fixed shunt at bus 6 out of service",
                 "branch 5-7 circuit '2' out of service"):
        assert text in notes, text


def _to_v34(text: str) -> str:
    """The v33 test file rewritten in the v34 layout (NREG in generator records, NAME and 12
    ratings in branch records, a system switching device section)."""
    out, section = [], 0
    for line in text.splitlines():
        if line.startswith("0 /"):
            section += 1
            if section == 5:  # end of branch data: an empty switching device section follows
                out += [line, "0 / END OF SYSTEM SWITCHING DEVICE DATA"]
                continue
        elif section == 0 and line.startswith("0,"):
            line = line.replace(" 33,", " 34,", 1)
        elif section == 3:  # generators: NREG after IREG
            f = line.split(",")
            line = ",".join([*f[:8], " 0", *f[8:]])
        elif section == 4:  # branches: NAME and RATE1..RATE12
            f = line.split(",")
            line = ",".join([*f[:6], "'LINE'", *f[6:9], *(["0.0"] * 9), *f[9:]])
        out.append(line)
    return "\n".join(out) + "\n"


def test_v34_and_v32_layouts(tmp_path, builtin):
    v34 = read_raw(_write(tmp_path, _to_v34(TEXT), "v34.raw"))
    _same_power_flow(v34, builtin)
    assert [g.mbase for g in v34.generators] == [247.5, 192.0, 128.0]
    v32 = read_raw(_write(tmp_path, _edit("100.00, 33, 0", "100.00, 32, 0"), "v32.raw"))
    _same_power_flow(v32, builtin)


def test_v34_impedance_correction_tables_and_switching_devices(tmp_path, builtin):
    v34 = _to_v34(TEXT)
    table = ("1, -30.0, 1.1, 0.0, 0.0, 1.0, 0.0, 30.0, 1.1, 0.0\n"
             "0, 0, 0   / a table ends with T, F = 0\n")
    marker = "0 / END OF IMPEDANCE CORRECTION DATA"
    case = read_raw(_write(tmp_path, v34.replace(marker, table + marker), "imp.raw"))
    _same_power_flow(case, builtin)
    assert "2 impedance correction record(s) skipped" in "\n".join(case.notes)
    marker = "0 / END OF SYSTEM SWITCHING DEVICE DATA"
    switch = "4, 5, '1', 0.0001, " + "100.0, " * 12 + "1\n"
    path = _write(tmp_path, v34.replace(marker, switch + marker), "sw.raw")
    with pytest.raises(CaseFileError, match=r"switching device data: 1 record.*not supported"):
        read_raw(path)


def test_remote_regulation_and_rmpct_are_read(tmp_path):
    text = _edit(",    0,   192.000,", ",    7,   192.000,").replace(
        ",1,  100.0,   300.000", ",1,   40.0,   300.000")
    case = read_raw(_write(tmp_path, text))
    g2 = next(g for g in case.generators if g.bus == 2)
    assert (g2.reg_bus, g2.rmpct) == (7, 40.0)
    assert all((g.reg_bus, g.rmpct) == (0, 100.0) for g in case.generators if g.bus != 2)
    pf = solve_power_flow(case)
    assert pf.v[case.bus_index(7)] == pytest.approx(1.025, abs=1e-12)  # VS of the machine
    assert pf.v[case.bus_index(2)] != pytest.approx(1.025, abs=1e-4)


@pytest.mark.parametrize(("ireg", "note"), [
    ("1", "is at the swing bus: its IREG = 5 is ignored"),
    ("99", "regulates bus 99 (IREG), which is not in service; it regulates its own bus"),
])
def test_remote_regulation_that_cannot_apply_is_noted(tmp_path, ireg, note):
    if ireg == "1":  # the swing machine pointing at bus 5
        text = _edit(",    0,   247.500,", ",    5,   247.500,")
    else:
        text = _edit(",    0,   192.000,", f",   {ireg},   192.000,")
    case = read_raw(_write(tmp_path, text))
    assert all(g.reg_bus == 0 for g in case.generators)
    assert note in "\n".join(case.notes)


def test_a_line_below_thrshz_is_a_zero_impedance_line(tmp_path):
    text = _edit("4,     6,'1 ', 0.01700, 0.09200,", "4,     6,'1 ', 0.00000, 0.00005,")
    case = read_raw(_write(tmp_path, text))
    br = next(b for b in case.branches if (b.from_bus, b.to_bus) == (4, 6))
    assert (br.r, br.x, br.b) == (0.0, 0.0, 0.158)
    assert "|Z| = 5e-05 pu < THRSHZ = 0.0001: a zero-impedance line" in "\n".join(case.notes)
    pf = solve_power_flow(case)
    i, j = case.bus_index(4), case.bus_index(6)
    assert (pf.v[i], pf.theta[i]) == (pf.v[j], pf.theta[j])
    # the same grid with the line's 5e-5 pu kept: nearly the same point
    kept = replace(case, branches=tuple(replace(b, x=5e-5) if b is br else b
                                        for b in case.branches))
    assert np.max(np.abs(solve_power_flow(kept).v - pf.v)) < 1e-4


def test_machine_at_a_load_bus_is_a_fixed_injection(tmp_path):
    text = _edit("0 / END OF GENERATOR DATA", "5,'9', 20.0, 5.0, 10.0, -10.0, 1.0, 0, 50.0\n"
                 "5,'8', 10.0, -1.0, 10.0, -10.0, 1.0, 0, 500.0\n"
                 "3,'2', 10.0, 0.0, 10.0, -10.0, 1.03, 0, 50.0\n0 / END OF GENERATOR DATA")
    case = read_raw(_write(tmp_path, text))
    pf = solve_power_flow(case)
    ids = [(g.bus, g.machine_id) for g in case.generators]
    k, m = ids.index((5, "9")), ids.index((5, "8"))
    assert (pf.gen_p[k], pf.gen_q[k]) == pytest.approx((0.2, 0.05), abs=1e-12)
    assert (pf.gen_p[m], pf.gen_q[m]) == pytest.approx((0.1, -0.01), abs=1e-12)
    assert pf.v[case.bus_index(3)] == pytest.approx(1.03)  # the last VS at a bus
    assert "machines at bus 3 have different VS (1.025, 1.03); the last one is used" in (
        "\n".join(case.notes))
    assert "machine '9' at load bus 5 (IDE = 1): a fixed P + jQ injection" in (
        "\n".join(case.notes))


def test_constant_impedance_load_equals_a_shunt(tmp_path, builtin):
    """Load A as YP/YQ (YQ < 0: inductive) only: the same power flow as a bus shunt."""
    text = _edit("5,'1 ',1,   1,   1,   125.000,    50.000,     0.000,     0.000,     0.000,"
                 "     0.000", "5,'1 ',1,   1,   1,     0.000,     0.000,     0.000,     0.000,"
                 "   125.000,   -50.000")
    case = read_raw(_write(tmp_path, text))
    assert case.loads[0].p_z == pytest.approx(1.25) and case.loads[0].q_z == pytest.approx(0.5)
    shunted = replace(builtin, loads=builtin.loads[1:], shunts=(Shunt(5, 1.25, -0.5),))
    _same_power_flow(case, shunted)


def test_constant_current_load(tmp_path):
    text = _edit("5,'1 ',1,   1,   1,   125.000,    50.000,     0.000,     0.000,", "5,'1 ',1,"
                 "   1,   1,    25.000,    10.000,   100.000,    40.000,")
    case = read_raw(_write(tmp_path, text))
    pf = solve_power_flow(case)
    assert pf.max_mismatch < 1e-12
    i = case.bus_index(5)
    v = pf.v[i]
    from simcore.network import build_network, injections

    s = injections(build_network(case), pf.v, pf.theta)[i]
    assert s == pytest.approx(-complex(0.25 + 1.0 * v, 0.10 + 0.40 * v), abs=1e-12)
    assert v != pytest.approx(1.0, abs=1e-3)  # the voltage dependence matters here
    # the dynamic model starts at the power-flow demand: an equilibrium
    eye = np.eye(2)
    system = build_system(case, GSCSpec(M=eye, D=np.diag([1.0, 10.0]), K=np.diag([10.0, 0.5])))
    f, g = system.residual(system.x0, system.y0, np.arange(1))
    assert np.max(np.abs(f)) < 1e-9 and np.max(np.abs(g)) < 1e-9


def test_switched_shunt_is_held_at_binit(tmp_path, builtin):
    text = _edit("0 / END OF SWITCHED SHUNT DATA",
                 "6,1,0,1,1.05,0.95,0,100.0,'',20.0,1,20.0\n"
                 "9,1,0,0,1.05,0.95,0,100.0,'',30.0,1,30.0\n0 / END OF SWITCHED SHUNT DATA")
    case = read_raw(_write(tmp_path, text))
    _same_power_flow(case, replace(builtin, shunts=(Shunt(6, 0.0, 0.2),)))
    notes = "\n".join(case.notes)
    assert "switched shunt at bus 6 held at BINIT = 20 Mvar" in notes
    assert "switched shunt at bus 9 out of service" in notes


def test_isolated_bus_and_generator_bus_without_machine(tmp_path, builtin):
    text = _edit("0 / END OF BUS DATA", "10,'ISLAND', 230.0,4\n0 / END OF BUS DATA")
    text = text.replace("0 / END OF LOAD DATA", "10,'1',1,1,1,5.0,1.0\n0 / END OF LOAD DATA")
    text = text.replace("0 / END OF BRANCH DATA",
                        "9,10,'1',0.01,0.1,0.0\n0 / END OF BRANCH DATA")
    case = read_raw(_write(tmp_path, text))
    assert 10 not in case.bus_numbers
    _same_power_flow(case, builtin)
    notes = "\n".join(case.notes)
    assert "bus 10 is isolated (IDE = 4)" in notes
    assert "load at isolated bus 10 left out" in notes
    assert "branch at isolated bus 10 left out" in notes
    off = text.replace("3,'1 ',    85.000,   -10.860,  9900.000, -9900.000,1.02500,    0,   "
                       "128.000, 0.00000, 0.18130, 0.00000, 0.00000,1.00000,1,",
                       "3,'1 ',    85.000,   -10.860,  9900.000, -9900.000,1.02500,    0,   "
                       "128.000, 0.00000, 0.18130, 0.00000, 0.00000,1.00000,0,")
    case = read_raw(_write(tmp_path, off, "off.raw"))
    assert case.buses[case.bus_index(3)].kind == "pq"
    assert "generator bus 3 (IDE = 2) has no in-service generator" in "\n".join(case.notes)


# ------------------------------------------------------------------ errors, one per class
GEN2 = "2,'1 ',   163.000,     6.654,  9900.000, -9900.000,1.02500,    0,   192.000,"
T3_LINE1 = "3,     9,     0,'1 ',2,1,1,"


@pytest.mark.parametrize(
    ("old", "new", "line", "field", "reason"),
    [
        # a bad number: line and field named
        (GEN2, GEN2.replace("192.000", "19x.000"), _line_of("2,'1 '"), "generator MBASE",
         "'19x.000' is not a number"),
        (",1,  100.0,   300.000", ",1,    0.0,   300.000", _line_of("2,'1 '"),
         "generator RMPCT", "must be > 0 (percent), got 0"),
        # unsupported transformer codes
        (T3_LINE1, T3_LINE1.replace(",2,1,1,", ",3,1,1,"), _line_of(T3_LINE1), "transformer CW",
         "CW = 3 is not supported"),
        (T3_LINE1, T3_LINE1.replace(",2,1,1,", ",2,3,1,"), _line_of(T3_LINE1), "transformer CZ",
         "CZ = 3 is not supported"),
        (T3_LINE1, T3_LINE1.replace(",2,1,1,", ",2,1,2,"), _line_of(T3_LINE1), "transformer CM",
         "CM = 2 is not supported"),
        # references and values
        ("8,'1 ',1,", "18,'1 ',1,", _line_of("8,'1 ',1,"), "load I",
         "bus 18 is not in the bus data"),
        ("5,'LOAD A', 230.0000,1,", "5,'LOAD A', 230.0000,7,", _line_of("5,'LOAD A'"), "bus IDE",
         "7 is not a bus type"),
        ("6,'LOAD B',", "5,'LOAD B',", _line_of("6,'LOAD B'"), "bus I", "bus 5 defined twice"),
        ("1,'GEN 1',  16.5000,3,", "1,'GEN 1',  16.5000,2,", None, "bus IDE",
         "no swing bus (IDE = 3)"),
        ("5,'LOAD A', 230.0000,1,", "5,'LOAD A', 230.0000,3,", _line_of("5,'LOAD A'"),
         "bus IDE", "swing bus 5 (IDE = 3) has no in-service generator"),
        # the header
        ("0,   100.00, 33, 0,", "0,   100.00, 30, 0,", 1, "case identification REV",
         "revision 30 is not supported"),
        ("0,   100.00, 33, 0,", "1,   100.00, 33, 0,", 1, "case identification IC",
         "change files (IC = 1) are not supported"),
        # a section with devices simcore cannot model
        ("0 / END OF FACTS CONTROL DEVICE DATA", "1,'SVC',4,0,1\n0 / END OF FACTS CONTROL DEVICE",
         _line_of("0 / END OF FACTS"), "facts data", "facts devices are not supported"),
    ],
)
def test_errors_name_file_line_and_field(tmp_path, old, new, line, field, reason):
    path = _write(tmp_path, _edit(old, new), "bad.raw")
    with pytest.raises(CaseFileError) as info:
        load_case(path)
    err = info.value
    assert isinstance(err, CaseError)
    assert (err.file, err.line, err.field) == (str(path), line, field)
    assert reason in err.reason, err.reason


def test_missing_section_terminator(tmp_path):
    cut = "\n".join(LINES[: _line_of("0 / END OF BRANCH DATA") - 1]) + "\n"
    path = _write(tmp_path, cut)
    with pytest.raises(CaseFileError, match="missing section terminator") as info:
        read_raw(path)
    assert info.value.field == "branch data" and info.value.line == len(cut.splitlines())
    early_q = cut + "Q\n"
    q_line = len(cut.splitlines()) + 1
    with pytest.raises(CaseFileError, match=rf"line {q_line}: branch data: missing section "
                       "terminator"):
        read_raw(_write(tmp_path, early_q, "q.raw"))
    in_zone = "\n".join(LINES[: _line_of("1,'ZONE 1'")]) + "\n"
    with pytest.raises(CaseFileError, match=r"zone data: missing section terminator"):
        read_raw(_write(tmp_path, in_zone, "zone.raw"))


THREE_WINDING = """4, 5, 10,'1 ',1,2,1, 0.0, 0.0, 2,'3W', {stat}, 1, 1.0
0.01, 0.10, 50.0, 0.02, 0.30, 100.0, 0.03, 0.25, 100.0, 1.0, 0.0
1.02, 0.0, 5.0
0.98, 0.0, 0.0
1.00, 0.0, -3.0
"""


def _three_winding_case(tmp_path, stat: int):
    """The v33 file plus bus 10 (a 20 MW load) and a 4-5-10 three-winding transformer."""
    text = _edit("0 / END OF BUS DATA", "10,'TERTIARY', 230.0, 1\n0 / END OF BUS DATA")
    text = text.replace("0 / END OF LOAD DATA", "10,'1',1,1,1,20.0,5.0\n0 / END OF LOAD DATA")
    text = text.replace("0 / END OF TRANSFORMER DATA",
                        THREE_WINDING.format(stat=stat) + "0 / END OF TRANSFORMER DATA")
    return read_raw(_write(tmp_path, text, f"w3_{stat}.raw"))


@pytest.mark.parametrize("stat", [1, 2])
def test_three_winding_transformer_is_a_star(tmp_path, builtin, stat):
    """A star around new bus 11 (one past the largest bus number): Z1 = (Z12 + Z31 - Z23)/2
    etc. with Z12 on 50 MVA (CZ = 2), taps WINDVk and shifts ANGk at the winding buses;
    STAT = 2 takes winding 2 out."""
    case = _three_winding_case(tmp_path, stat)
    assert case.bus_numbers[-2:] == [10, 11] and case.buses[-1].kind == "pq"
    z12, z23, z31 = complex(0.02, 0.20), complex(0.02, 0.30), complex(0.03, 0.25)
    star = [(z12 + z31 - z23) / 2, (z12 + z23 - z31) / 2, (z23 + z31 - z12) / 2]
    windings = [Branch(4, 11, star[0].real, star[0].imag, ratio=1.02, shift_deg=5.0),
                Branch(5, 11, star[1].real, star[1].imag, ratio=0.98),
                Branch(10, 11, star[2].real, star[2].imag, ratio=1.0, shift_deg=-3.0)]
    if stat == 2:
        del windings[1]
    expected = replace(
        builtin,
        buses=(*builtin.buses, Bus(10, "pq", 230.0), Bus(11, "pq", 230.0)),
        loads=(*builtin.loads, Load(10, 0.2, 0.05)),
        branches=(*builtin.branches, *windings),
    )
    got = case.branches[-len(windings):]
    for a, b in zip(got, windings, strict=True):
        assert (a.from_bus, a.to_bus, a.ratio, a.shift_deg) == (b.from_bus, b.to_bus, b.ratio,
                                                                b.shift_deg)
        assert complex(a.r, a.x) == pytest.approx(complex(b.r, b.x), abs=1e-15)
    pa, pb = solve_power_flow(case), solve_power_flow(expected)
    assert case.bus_numbers == expected.bus_numbers
    assert np.max(np.abs(pa.v - pb.v)) < 1e-12 and np.max(np.abs(pa.theta - pb.theta)) < 1e-12
    notes = "\n".join(case.notes)
    assert "three-winding transformer 4-5-10 circuit '1' modelled as a star around new bus 11" in (
        notes)
    assert ("winding 2 of transformer 4-5-10 out of service" in notes) == (stat == 2)


def test_three_winding_with_a_zero_star_impedance(tmp_path):
    text = _edit("0 / END OF BUS DATA", "10,'TERTIARY', 230.0, 1\n0 / END OF BUS DATA")
    zero = THREE_WINDING.format(stat=1).replace("0.01, 0.10, 50.0, 0.02, 0.30, 100.0, 0.03, 0.25",
                                                "0.01, 0.10, 100.0, 0.02, 0.20, 100.0, 0.03, 0.30")
    text = text.replace("0 / END OF TRANSFORMER DATA", zero + "0 / END OF TRANSFORMER DATA")
    line = _line_of("0 / END OF TRANSFORMER DATA") + 2  # the bus line shifts it by one
    with pytest.raises(CaseFileError, match=rf"line {line}: transformer R1-2 to X3-1: star "
                       r"impedance Z2 = \(Z12 \+ Z23 - Z31\) / 2 is zero"):
        read_raw(_write(tmp_path, text))


def test_file_may_end_after_the_transformer_data(tmp_path, builtin):
    short = "\n".join(LINES[: _line_of("0 / END OF TRANSFORMER DATA")]) + "\nQ\n"
    _same_power_flow(read_raw(_write(tmp_path, short)), builtin)


def test_transformer_record_cut_short(tmp_path):
    end = _line_of(T3_LINE1) + 1
    cut = "\n".join(LINES[:end]) + "\n"
    with pytest.raises(CaseFileError, match=r"record starting on line \d+ needs 4 lines"):
        read_raw(_write(tmp_path, cut))


def test_swing_bus_without_generator(tmp_path):
    old = ("1,'1 ',    71.641,    27.046,  9900.000, -9900.000,1.04000,    0,   247.500, "
           "0.00000, 0.06080, 0.00000, 0.00000,1.00000,1,")
    text = _edit(old, old[:-2] + "0,")
    with pytest.raises(CaseFileError, match=r"line 4: bus IDE: swing bus 1 \(IDE = 3\) has no "):
        read_raw(_write(tmp_path, text))


# ------------------------------------------------------------------ ANDES's own RAW files
REFERENCE = json.loads((DATA / "andes_raw_pf.json").read_text())


@pytest.mark.parametrize("name", ["wscc9", "ieee14"])
def test_andes_raw_files_match_andes_power_flow(name):
    """ANDES's RAW files through our reader against ANDES's stored power flow
    (``validation/andes_raw_check.py``): 1e-6 as read; 1e-10 once ANDES's 1e-8 pu added to
    every branch r and x is added here too."""
    andes = pytest.importorskip("andes")
    path = Path(andes.__file__).parent / "cases" / name / f"{name}.raw"
    case = read_raw(path)
    ref = REFERENCE[name]
    assert case.bus_numbers == ref["bus"]
    eps = replace(case, branches=tuple(replace(br, r=br.r + 1e-8, x=br.x + 1e-8)
                                       for br in case.branches))
    for variant, tol in ((case, 1e-6), (eps, 1e-10)):
        pf = solve_power_flow(variant, PowerFlowOptions(q_limits=False))  # as ANDES's default
        assert np.max(np.abs(pf.v - ref["v"])) < tol
        assert np.max(np.abs(np.rad2deg(pf.theta) - ref["theta_deg"])) < tol * 57.3
