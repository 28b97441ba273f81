"""simcore.run: the eigen screening keeps verdicts and does not depend on the batch."""

import dataclasses

import numpy as np
import pytest

from simcore.build import GSCSpec
from simcore.events import LoadStep
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions
from simcore.run import Scenario, simulate


def _scenario(case, B: int, screen: bool) -> Scenario:
    rng = np.random.default_rng(5)
    mats = {k: np.tile(v, (B, 3, 1, 1)) for k, v in get_gsc_preset("vsm").matrices().items()}
    values = np.exp(rng.uniform(np.log(0.01), np.log(100.0), (B, 4)))
    mats["M"][..., 1, 1] = values[:, 0, None]
    mats["D"][..., 1, 1] = values[:, 1, None]
    mats["D"][..., 0, 0] = values[:, 2, None]
    mats["K"][..., 0, 0] = values[:, 3, None]
    sign = np.where(rng.random(B) < 0.5, 1.0, -1.0)
    return Scenario(case, GSCSpec(mats["M"], mats["D"], mats["K"]), B=B,
                    events=(LoadStep(1.0, 5, 0.5, 0.5, sign=sign),),
                    integrator=IntegratorOptions(t_end=3.0), screen_eigen=screen)


def test_screening_keeps_verdicts_and_marks_unknown_criteria(case):
    full = simulate(_scenario(case, 24, False), record=False).table()
    screened = simulate(_scenario(case, 24, True), record=False).table()
    skipped = ~screened["simulated"].to_numpy()
    assert skipped.any() and not skipped.all()
    np.testing.assert_array_equal(screened["stable"], full["stable"])
    np.testing.assert_array_equal(screened["paper_stable"], full["paper_stable"])
    assert screened.loc[skipped, "cf_settled"].isna().all()
    assert screened.loc[skipped, "mu_ts"].isna().all()
    reasons = screened.loc[skipped, "failure_reason"]
    assert set(reasons) <= {"eig_unstable", "eig_fast"}
    eig_bad = ~(full["eig_stable"] & full["eig_fast_ok"]).to_numpy()
    np.testing.assert_array_equal(skipped, eig_bad)
    sim = ~skipped
    np.testing.assert_allclose(screened.loc[sim, "mu_ts"], full.loc[sim, "mu_ts"], rtol=1e-9)


def test_screened_failure_reasons_do_not_depend_on_the_batch(case):
    big = simulate(_scenario(case, 24, True), record=False).table()
    sc = _scenario(case, 24, True)
    sub = dataclasses.replace(
        sc, B=7,
        gsc=GSCSpec(sc.gsc.M[:7], sc.gsc.D[:7], sc.gsc.K[:7]),
        events=(dataclasses.replace(sc.events[0], sign=sc.events[0].sign[:7]),),
    )
    small = simulate(sub, record=False).table()
    np.testing.assert_array_equal(small["failure_reason"], big["failure_reason"][:7])


def test_recorded_variables_are_checked_and_named(case):
    """``record`` takes the layout's names; unknown ones are refused with a count and a few
    examples, not the whole list (10,000 names on a large grid)."""
    sc = Scenario(case, GSCSpec(**get_gsc_preset("vsm").matrices()),
                  integrator=IntegratorOptions(t_end=0.05), events=())
    r = simulate(sc, record=["v_5", "gsc_2.omega"])
    assert r.trajectory.names == ["v_5", "gsc_2.omega"]
    with pytest.raises(ValueError, match=r"record: 2 unknown variables, e\.g\. \['v_99', 'x'\]"):
        simulate(sc, record=["v_5", "v_99", "x"])


def test_labels_rank_the_units_of_a_bus():
    from simcore.build import _labels

    assert _labels("gsc", [1, 7, 1, 3, 1]) == ["gsc_1_1", "gsc_7", "gsc_1_2", "gsc_3", "gsc_1_3"]
