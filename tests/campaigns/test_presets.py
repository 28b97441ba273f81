"""campaigns.presets: the campaign presets are the simcore converter presets plus the
parameters the paper samples; one definition of the matrices (simcore.gsc_presets)."""

from __future__ import annotations

import numpy as np
import pytest

from campaigns.presets import PARAMETER_NAMES, PRESETS, PresetError, get_preset
from simcore.gsc_presets import GSC_PRESETS, get_gsc_preset


def test_one_campaign_preset_per_converter_preset():
    assert sorted(PRESETS) == sorted(GSC_PRESETS)


@pytest.mark.parametrize("name", sorted(GSC_PRESETS))
def test_campaign_preset_is_built_on_the_simcore_one(name):
    p, g = get_preset(name), get_gsc_preset(name)
    assert p.gsc is g
    assert (p.name, p.description, p.M, p.D, p.K, p.dual, p.ties) == (
        g.name, g.description, g.M, g.D, g.K, g.dual, g.ties)
    for m, a in p.matrices().items():
        np.testing.assert_array_equal(a, g.matrices()[m])


def test_sampled_parameters_are_known_names():
    for p in PRESETS.values():
        assert p.sampled and set(p.sampled) <= set(PARAMETER_NAMES)
    assert get_preset("vsm").sampled == ("M22", "D22", "D11", "K11")


def test_unknown_preset_raises_naming_the_field():
    with pytest.raises(PresetError, match="preset") as exc:
        get_preset("vsn")
    assert "vsm" in str(exc.value)  # lists the known ones
