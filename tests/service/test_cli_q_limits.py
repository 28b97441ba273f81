"""``gsc simulate --no-q-limits`` and the built-in ``activsg2000`` case, in-process."""

from __future__ import annotations

import json

import pytest

from service.cli import build_parser, main
from service.simulate_cmd import build_request

SHORT = ["--no-event", "--t-end", "0.2", "--dt", "0.02", "--json"]
CASE = {  # bus 2's unit needs more than its q_max = 0.3 pu to hold 1.0 pu
    "name": "two-bus", "base_mva": 100.0, "f_hz": 60.0,
    "buses": [{"number": 1, "kind": "slack"}, {"number": 2, "kind": "pv"}],
    "loads": [{"bus": 2, "p": 1.0, "q": 0.6}],
    "generators": [{"bus": 1, "p": 0.0, "v_set": 1.0, "mbase": 200.0},
                   {"bus": 2, "p": 0.5, "v_set": 1.0, "mbase": 100.0, "q_min": -1.0,
                    "q_max": 0.3}],
    "branches": [{"from_bus": 1, "to_bus": 2, "r": 0.0, "x": 0.2}],
}


def _run(capsys, tmp_path, *extra: str) -> dict:
    path = tmp_path / "two_bus.json"
    path.write_text(json.dumps(CASE))
    assert main(["simulate", "--case", str(path), *SHORT, *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_q_limits_are_on_by_default_and_echoed(capsys, tmp_path):
    s = _run(capsys, tmp_path)
    assert s["settings"]["q_limits"] is True
    gens = s["power_flow"]["generators"]
    assert gens[1]["q"] == pytest.approx(0.3, abs=1e-9)
    assert s["power_flow"]["buses"][1]["v"] < 0.99


def test_no_q_limits_holds_the_voltage(capsys, tmp_path):
    s = _run(capsys, tmp_path, "--no-q-limits")
    assert s["settings"]["q_limits"] is False
    assert s["power_flow"]["buses"][1]["v"] == pytest.approx(1.0, abs=1e-12)
    assert s["power_flow"]["generators"][1]["q"] > 0.3


def test_activsg2000_loads_from_the_package_with_its_dyr():
    args = build_parser().parse_args(["simulate", "--case", "activsg2000", "--no-event"])
    request = build_request(args)
    assert request.case.n_bus == 2000 and request.case.dynamics is not None
    assert request.settings()["case_arg"] == "activsg2000"
    assert request.settings()["dyr"].endswith("ACTIVSg2000.dyr")


def test_filter_defaults_to_the_papers_and_per_unit_is_echoed(capsys, tmp_path):
    """``gsc simulate`` keeps the paper's physical filter by default; ``--filter per-unit``
    gives every converter x_f = 0.05 pu of its rating, which moves the operating point of the
    converters' internal nodes (their voltages) but not the power flow."""
    paper = _run(capsys, tmp_path)
    assert paper["settings"]["filter"] == {"kind": "paper", "lf_mH": 0.2, "rf_ohm": 0.0,
                                           "cf_uF": 0.265}
    per_unit = _run(capsys, tmp_path, "--filter", "per-unit", "--filter-x-pu", "0.08")
    assert per_unit["settings"]["filter"] == {"kind": "per-unit", "x_pu": 0.08, "r_pu": 0.0,
                                              "b_pu": 1.5e-4}
    assert per_unit["power_flow"] == paper["power_flow"]
    assert per_unit["eigenvalues"] != paper["eigenvalues"]
    assert main(["simulate", "--filter-x-pu", "-1", *SHORT]) == 2
    assert "--filter-x-pu" in capsys.readouterr().err
