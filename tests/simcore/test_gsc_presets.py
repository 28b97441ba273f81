"""simcore.gsc_presets: every converter preset is stable on the WSCC 9-bus system, and name
handling."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.build import GSCSpec
from simcore.events import LoadStep
from simcore.gsc_presets import (
    GSC_PRESETS,
    PARAMETER_NAMES,
    PresetError,
    get_gsc_preset,
    parse_parameter,
    set_parameter,
)
from simcore.run import Scenario, simulate


@pytest.mark.parametrize("name", sorted(GSC_PRESETS))
def test_preset_is_stable_for_both_step_signs(case, name):
    """The default 20 s run, +0.5 and -0.5 pu at bus 5 in one batch of two."""
    p = get_gsc_preset(name)
    r = simulate(
        Scenario(
            case,
            GSCSpec(**p.matrices(), dual=p.dual),
            B=2,
            events=(LoadStep(1.0, 5, 0.5, 0.0, sign=np.array([1.0, -1.0])),),
        ),
        record=False,
    )
    assert r.scenario.integrator.t_end == 20.0
    tab = r.table()
    assert tab["stable"].all(), tab[["failure_reason", "max_real_eig"]]
    assert (tab["failure_reason"] == "").all()
    # the two signs move the frequency in opposite directions
    f = tab["final_frequency"].to_numpy()
    if p.matrices()["K"][1, 1] == 0 and not p.dual:
        assert f[0] < 1.0 < f[1]


def test_preset_matrices_are_fresh_copies():
    a = get_gsc_preset("vsm").matrices()
    a["M"][1, 1] = -1.0
    assert get_gsc_preset("vsm").matrices()["M"][1, 1] == 10.0


def test_ties_are_known_names():
    for p in GSC_PRESETS.values():
        for follower, leader in p.ties:
            assert {follower, leader} <= set(PARAMETER_NAMES)
    assert get_gsc_preset("vsm_coupled").ties == (("D21", "D12"),)


def test_unknown_preset_raises_naming_the_field():
    with pytest.raises(PresetError, match="preset") as exc:
        get_gsc_preset("vsn")
    assert "vsm" in str(exc.value)  # lists the known ones


@pytest.mark.parametrize("name", ["M33", "X11", "m11", "D1", "K123", ""])
def test_parse_parameter_rejects_bad_names(name):
    with pytest.raises(PresetError, match="parameter"):
        parse_parameter(name)


def test_parse_and_set_parameter():
    assert parse_parameter("D12") == ("D", 0, 1)
    assert parse_parameter("K22") == ("K", 1, 1)
    mats = {k: np.zeros((3, 2, 2)) for k in "MDK"}
    set_parameter(mats, "M21", np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(mats["M"][:, 1, 0], [1.0, 2.0, 3.0])
    assert np.count_nonzero(mats["M"]) == 3 and not mats["D"].any()
