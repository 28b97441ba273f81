"""The study's parameter matching: the root search on analytic functions (bracket, brentq,
no bracket, failed probes), the measured quantities, the sm-base notes, and a RoCoF match on
WSCC 9-bus through the simulator."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from campaigns.study import StudyOptions, run_study
from campaigns.study.matching import RTOL, XTOL, match_scale, quantities, target_notes

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.mark.parametrize("target", [0.37, 5.0, 42.0])
def test_root_of_an_inverse_law(target):
    """q(s) = c / s^0.8 (not the proportional guess's exponent): the root is found."""
    c = 3.0
    rec = match_scale(lambda s: c / s ** 0.8, target, "rocof")
    want = (c / target) ** (1 / 0.8)
    assert rec.status == "matched"
    assert abs(math.log10(rec.scale / want)) <= XTOL or abs(rec.achieved / target - 1) <= RTOL
    assert len(rec.evaluations) <= 12


def test_no_bracket_keeps_the_base_and_says_why():
    rec = match_scale(lambda s: 1.0 + 0.0 * s, 2.0, "frequency")
    assert rec.status == "not_bracketed" and rec.scale == 1.0
    assert "no scale of D" in rec.reason and "base value is kept" in rec.reason


def test_failed_probes_and_missing_targets():
    rec = match_scale(lambda s: 1.0 / s if s < 1.5 else math.nan, 0.1, "voltage")
    assert rec.status == "not_bracketed" and "failed" in rec.reason
    assert match_scale(lambda s: 1.0, math.nan, "rocof").status == "skipped"
    base_failed = match_scale(lambda s: math.nan, 1.0, "rocof")
    assert base_failed.status == "not_matched"


def test_quantities_of_an_analytic_series():
    t = np.array([0.0, 1.0, 1.0, 1.5, 2.0, 3.0])
    a = 0.2 / 60.0  # pu/s
    om = np.array([1.0, 1.0, 1.0, 1.0 - 0.5 * a, 1.0 - a, 1.0 - a])
    q = quantities(t, om, 60.0, 1.0, 0.5, np.array([1.0, 1.02]), np.array([0.99, 1.0]))
    assert q.rocof == pytest.approx(-0.2)
    assert q.frequency == pytest.approx(-0.2)
    assert q.voltage == pytest.approx(-0.015)
    failed = quantities(t, om, 60.0, 1.0, 0.5, np.ones(1), np.ones(1), failed=True,
                        fail_time=1.2)
    assert math.isnan(failed.rocof) and math.isnan(failed.frequency)


def test_an_unstable_sm_base_matches_only_its_first_window():
    q = quantities(np.array([0.0, 1.0, 2.0]), np.ones(3), 50.0, 1.0, 0.5, np.ones(1),
                   np.ones(1))
    row = {"criteria": {"eig_stable": False}}
    notes = target_notes(row, 10.1, q)
    assert set(notes) == {"frequency", "voltage"} and "10.1" in notes["voltage"]
    assert "small-signal unstable" in notes["frequency"]
    assert target_notes({"criteria": {"eig_stable": True}}, -0.1, q) == {}


def test_rocof_matching_through_the_simulator():
    """VSM converters on WSCC 9-bus matched to the sm base's initial RoCoF: the matched
    M is the base times the scale found, and the final run reproduces the target."""
    opt = StudyOptions(case=str(DATA / "wscc9_v33.raw"), dyr=str(DATA / "wscc9.dyr"),
                       trip_imports=((5, 20.0),), match=("rocof",), t_end=0.9, dt=0.02,
                       trip_time=0.2, scenarios=("sm", "vsm"))
    s = run_study(opt).summary
    target = s["scenarios"]["sm"]["matching_quantities"]["rocof_hz_s"]
    vsm = s["scenarios"]["vsm"]
    (search,) = vsm["parameters"]["matching"]["searches"]
    assert search["quantity"] == "rocof" and search["status"] == "matched"
    assert search["target"] == pytest.approx(target)
    assert search["achieved"] == pytest.approx(target, rel=2 * RTOL)
    scale = vsm["parameters"]["matching"]["scales"]["M"]
    assert scale == pytest.approx(search["scale"]) and abs(math.log10(scale)) > 0.01
    np.testing.assert_allclose(vsm["parameters"]["matched"]["M"],
                               np.array(vsm["parameters"]["base"]["M"]) * scale)
    assert vsm["matching_quantities"]["rocof_hz_s"] == pytest.approx(target, rel=2 * RTOL)
