"""campaigns.case_check and the split it makes: the spec's schema opens no file, the check
against the case runs apart (once, at submission) and returns the facts readers need."""

from __future__ import annotations

import json
import pickle
from importlib import resources

import pytest
from pydantic import ValidationError

import campaigns.spec as spec_mod
from campaigns.case_check import FACTS_VERSION, SpecFacts, check_case
from campaigns.spec import (
    CampaignSpec,
    check_spec,
    format_validation_error,
    grid_case,
    load_spec,
    parse_spec,
    spec_hash,
)
from simcore.case import CaseError
from simcore.cases import load_case

BAD_BUS = {"type": "load_step", "bus": 42, "p": 0.5, "q": 0.5, "time": 1.0}


def data(**over) -> dict:
    return {"name": "t", "n_realisations": 4, "seed": 0,
            "parameters": [{"name": "M22", "low": 0.1, "high": 10.0},
                           {"name": "D12", "low": 0.1, "high": 10.0, "devices": [2, 3]}],
            "ties": {"D21": "D12"}, **over}


@pytest.fixture
def no_case_reads(monkeypatch):
    """Every case loader call fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError(f"a case was loaded: {args}")
    monkeypatch.setattr(spec_mod, "load_case", refuse)
    spec_mod._builtin_case.cache_clear()
    spec_mod._file_case.cache_clear()
    yield
    spec_mod._builtin_case.cache_clear()
    spec_mod._file_case.cache_clear()


def test_the_schema_opens_no_case(no_case_reads, tmp_path):
    s = CampaignSpec.model_validate(data(contingency=[BAD_BUS]))  # bus 42: not checked here
    assert s.contingency[0].bus == 42
    missing = str(tmp_path / "nowhere.raw")
    assert parse_spec(json.dumps(data(grid={"case": missing}))).grid.case == missing
    with pytest.raises(AssertionError, match="a case was loaded"):
        load_spec(data())  # load_spec checks against the case: it loads it


def test_the_check_rejects_what_the_schema_lets_through():
    s = parse_spec(data(contingency=[BAD_BUS]))
    with pytest.raises(ValidationError) as exc:
        check_spec(s)
    assert format_validation_error(exc.value).startswith("contingency[0].bus: 42 is not a bus")
    with pytest.raises(ValidationError) as exc:
        load_spec(data(grid={"case": "nowhere.json"}))
    assert format_validation_error(exc.value).startswith("grid.case: ")


def test_check_returns_the_facts_and_they_round_trip():
    s = parse_spec(data())
    facts = check_case(s, load_case("wscc9"))
    assert facts == check_spec(s)
    assert (facts.case, facts.case_name, facts.n_buses, facts.n_branches) == (
        "wscc9", "wscc9", 9, 9)
    assert facts.generator_buses == facts.device_buses == (1, 2, 3)
    assert facts.draw_columns == ("M22", "D12@bus2", "D12@bus3")
    assert facts.follower_columns == {"D21@bus2": "D12@bus2", "D21@bus3": "D12@bus3"}
    assert facts.sign_columns == ("sign",)
    assert facts.filter_columns == [*s.draw_columns, *s.follower_columns, "sign", "mu_ts"]
    assert SpecFacts.from_json(facts.to_json()) == facts
    stale = json.loads(facts.to_json()) | {"version": FACTS_VERSION + 1}
    assert SpecFacts.from_json(json.dumps(stale)) is None
    assert SpecFacts.from_json("{not json") is None
    listed = parse_spec(data(grid={"replace": ["2"]},
                             parameters=[{"name": "M22", "low": 0.1, "high": 1.0}], ties={}))
    assert check_spec(listed).device_buses == (2,)


def test_an_uploaded_case_id_is_read_from_the_file_a_store_binds(tmp_path):
    case_id = "ab" * 16
    s = parse_spec(data(grid={"case": case_id}))
    with pytest.raises(CaseError, match="id of an uploaded case"):
        grid_case(s)
    path = tmp_path / f"{case_id}.json"
    path.write_bytes(resources.files("simcore.cases").joinpath("wscc9.json").read_bytes())
    bound = s.with_case_file(path)
    assert bound.case_file == str(path) and s.case_file is None
    assert bound.to_json() == s.to_json() and spec_hash(bound) == spec_hash(s)
    assert grid_case(bound).bus_numbers == load_case("wscc9").bus_numbers
    assert pickle.loads(pickle.dumps(bound)).case_file == str(path)  # shipped to workers
    assert check_spec(bound).case == case_id


def test_a_case_file_is_read_once_while_it_is_unchanged(tmp_path, monkeypatch):
    path = tmp_path / "grid.json"
    text = resources.files("simcore.cases").joinpath("wscc9.json").read_text()
    path.write_text(text)
    calls = []
    monkeypatch.setattr(spec_mod, "load_case", lambda p: calls.append(p) or load_case(p))
    spec_mod._file_case.cache_clear()
    s = parse_spec(data(grid={"case": str(path)}))
    assert grid_case(s) is grid_case(s) and len(calls) == 1
    path.write_text(text.replace('"wscc9"', '"wscc9-edited"', 1))
    assert grid_case(s).name == "wscc9-edited" and len(calls) == 2
