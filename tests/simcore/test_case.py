"""simcore.case and simcore.cases: validation of case data and the loaders."""

from __future__ import annotations

import copy
import json

import pytest

from simcore.case import Branch, Bus, Case, CaseError, Generator, Load
from simcore.cases import builtin_cases, case_from_dict, load_case


def _raw():
    return {
        "name": "two-bus",
        "base_mva": 100.0,
        "f_hz": 50.0,
        "buses": [
            {"number": 10, "kind": "slack", "base_kv": 20.0},
            {"number": 20, "kind": "pq", "base_kv": 20.0},
        ],
        "loads": [{"bus": 20, "p": 0.5, "q": 0.1}],
        "generators": [{"bus": 10, "p": 0.5, "v_set": 1.0, "mbase": 100.0}],
        "branches": [{"from_bus": 10, "to_bus": 20, "r": 0.01, "x": 0.1}],
    }


def _broken(edit):
    data = copy.deepcopy(_raw())
    edit(data)
    return data


def test_valid_dict_builds_a_case():
    case = case_from_dict(_raw())
    assert case.bus_numbers == [10, 20]
    assert case.bus_index(20) == 1
    assert case.loads == (Load(20, 0.5, 0.1),)


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (lambda d: d["buses"].append({"number": 10}), r"duplicate bus numbers \[10\]"),
        (lambda d: d["branches"][0].update(to_bus=99), r"branches\[0\]\.to_bus: bus 99"),
        (lambda d: d["branches"][0].update(from_bus=98), r"branches\[0\]\.from_bus: bus 98"),
        (lambda d: d["generators"][0].update(mbase=-5.0), r"generators\[0\]\.mbase"),
        (lambda d: d["generators"][0].update(v_set=0.0), r"generators\[0\]\.v_set"),
        (lambda d: d["buses"][0].update(kind="pq"), "slack"),
        (lambda d: d["buses"][1].update(kind="swing"), r"buses\[1\].*kind 'swing'"),
        (lambda d: d["buses"][1].update(base_kv=0.0), r"buses\[1\].*base_kv"),
        (lambda d: d["buses"][1].update(kind="pv"), "bus 20: a pv bus needs a generator"),
        (lambda d: d["loads"][0].update(bus=7), r"loads\[0\]\.bus: bus 7"),
        (lambda d: d["branches"][0].update(r=0.0, x=0.0, ratio=1.05),
         r"branches\[0\]\.ratio: a zero-impedance branch"),
        (lambda d: d["generators"][0].update(rmpct=0.0), r"generators\[0\]\.rmpct: must be > 0"),
        (lambda d: d["generators"][0].update(reg_bus=77),
         r"generators\[0\]\.reg_bus: bus 77 is not in the case"),
        (lambda d: d["generators"][0].update(reg_bus=2.5),
         r"generators\[0\]\.reg_bus: must be an integer bus number"),
        (lambda d: d["generators"][0].update(q_min=1.0, q_max=0.5),
         r"generators\[0\]\.q_min: 1.0 is above q_max"),
        (lambda d: d["branches"][0].update(to_bus=10), r"branches\[0\]: from_bus and to_bus"),
        (lambda d: d["branches"][0].update(ratio=-1.0), r"branches\[0\]\.ratio"),
        (lambda d: d.update(base_mva=0.0), "base_mva"),
        (lambda d: d.update(f_hz=-50.0), "f_hz"),
        (lambda d: d.pop("base_mva"), "missing field 'base_mva'"),
        (lambda d: d.pop("buses"), "missing field 'buses'"),
        (lambda d: d["loads"][0].pop("p"), r"loads\[0\].*'p'"),
        (lambda d: d["branches"][0].update(length_km=3.0), r"branches\[0\].*'length_km'"),
        (lambda d: d["loads"].append([20, 0.1, 0.0]), r"loads\[1\]: expected an object"),
    ],
)
def test_bad_data_raises_case_error_naming_the_field(edit, pattern):
    with pytest.raises(CaseError, match=pattern):
        case_from_dict(_broken(edit), source="test")


def test_error_names_the_source():
    with pytest.raises(CaseError, match=r"^mycase\.json: "):
        case_from_dict(_broken(lambda d: d.pop("f_hz")), source="mycase.json")


def test_dataclasses_validate_directly():
    buses = (Bus(1, "slack"), Bus(2))
    gen = Generator(bus=1, p=0.0, v_set=1.0, mbase=10.0)
    Case("ok", 100.0, 60.0, buses, generators=(gen,), branches=(Branch(1, 2, 0.0, 0.1),))
    with pytest.raises(CaseError, match=r"generators\[0\]\.mbase"):
        Case("bad", 100.0, 60.0, buses, generators=(Generator(1, 0.0, 1.0, -1.0),))


def test_case_error_is_a_value_error():
    assert issubclass(CaseError, ValueError)


def test_builtin_wscc9():
    assert "wscc9" in builtin_cases()
    case = load_case("wscc9")
    assert case.n_bus == 9
    assert case.base_mva == 100.0 and case.f_hz == 60.0
    assert [g.mbase for g in case.generators] == [247.5, 192.0, 128.0]
    assert case.bus_index(5) == 4
    with pytest.raises(CaseError, match="bus 42"):
        case.bus_index(42)


def test_json_file_round_trip(tmp_path):
    path = tmp_path / "two.json"
    path.write_text(json.dumps(_raw()))
    assert load_case(path) == case_from_dict(_raw())
    assert load_case(str(path)).name == "two-bus"


def test_bad_json_file(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"name": "x",\n "base_mva": 100,,\n}')
    with pytest.raises(CaseError, match=r"bad\.json: line 2: invalid JSON"):
        load_case(path)


def test_invalid_data_in_a_json_file_names_the_file(tmp_path):
    path = tmp_path / "neg.json"
    path.write_text(json.dumps(_broken(lambda d: d["generators"][0].update(mbase=-1.0))))
    with pytest.raises(CaseError, match=r"neg\.json: generators\[0\]\.mbase"):
        load_case(path)


def test_unknown_name_lists_the_builtin_cases():
    with pytest.raises(CaseError, match=r"'nosuchcase'.*wscc9"):
        load_case("nosuchcase")


def test_unknown_suffix(tmp_path):
    path = tmp_path / "case.xyz"
    path.write_text("whatever")
    with pytest.raises(CaseError, match=r"no loader for '\.xyz'"):
        load_case(path)


def test_variants_keep_the_original():
    case = load_case("wscc9")
    lossless = case.lossless()
    assert all(br.r == 0.0 for br in lossless.branches)
    assert any(br.r != 0.0 for br in case.branches)
    out = case.without_branch(3)
    assert not out.branches[3].in_service
    assert all(br.in_service for k, br in enumerate(out.branches) if k != 3)
    assert case.branches[3].in_service
