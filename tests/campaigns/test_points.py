"""sampling.points (the campaigns of a tuning's generations) and campaigns.tune's pieces."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from campaigns.sampling import draw
from campaigns.spec import spec_from_preset
from campaigns.tune import default_batch, generation_spec


def test_points_give_the_values_and_keep_the_signs_random():
    pts = {"M22": [0.5, 2.0, 30.0], "K11": [1.0, 1.0, 99.0]}
    spec = spec_from_preset("vsm", n_realisations=3, seed=4,
                            sampling={"method": "random", "points": pts})
    d = draw(spec, [2, 0, 1])
    np.testing.assert_array_equal(d["M22"], pts["M22"])
    np.testing.assert_array_equal(d["K11"], pts["K11"])
    plain = draw(spec_from_preset("vsm", n_realisations=3, seed=4), range(3))
    np.testing.assert_array_equal(d["D22"], plain["D22"])  # unlisted columns: drawn
    np.testing.assert_array_equal(d["sign"], plain["sign"])
    assert '"points"' not in spec_from_preset("vsm").to_json()


def test_points_are_validated_by_name():
    with pytest.raises(ValidationError, match=r"sampling\.points\.M22: 2 values"):
        spec_from_preset("vsm", n_realisations=3, sampling={"points": {"M22": [1.0, 2.0]}})
    with pytest.raises(ValidationError, match=r"sampling\.points\.M22: values must"):
        spec_from_preset("vsm", n_realisations=1, sampling={"points": {"M22": [500.0]}})
    with pytest.raises(ValidationError, match=r"sampling\.points\.K22: not a log_uniform"):
        spec_from_preset("vsm", n_realisations=1, sampling={"points": {"K22": [1.0]}})
    with pytest.raises(ValidationError, match="needs method 'random'"):
        spec_from_preset("vsm", n_realisations=1,
                         sampling={"method": "lhs", "points": {"M22": [1.0]}})


def test_generation_spec_links_the_tuning():
    spec = spec_from_preset("vsm", n_realisations=100, seed=9)
    g = generation_spec(spec, "f" * 32, 2, {"M22": [1.0, 2.0], "D22": [3.0, 4.0],
                                            "D11": [1.0, 1.0], "K11": [20.0, 20.0]})
    assert g.n_realisations == 2 and g.seed == 11
    assert (g.origin.campaign, g.origin.kind, g.origin.round) == ("f" * 32, "tune", 2)
    assert default_batch(2000) == 200 and default_batch(20) == 8 and default_batch(10**6) == 256
