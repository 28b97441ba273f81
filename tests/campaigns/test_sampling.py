"""campaigns.sampling: per-realisation determinism, ranges, qmc designs, ties, devices."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.stats import qmc

from campaigns.sampling import check_indices, draw, parameter_arrays, unit_design
from campaigns.spec import CampaignSpec, spec_from_preset
from simcore.gsc_presets import get_gsc_preset

GSC_BUSES = (1, 2, 3)


def make(method="random", n=200, seed=3, **over) -> CampaignSpec:
    data = {
        "name": "t",
        "parameters": [
            {"name": "M22", "distribution": "log_uniform", "low": 0.01, "high": 100.0},
            {"name": "D22", "distribution": "uniform", "low": 5.0, "high": 10.0},
            {"name": "K22", "distribution": "values", "values": [0.0, 0.5, 2.0]},
        ],
        "sampling": {"method": method},
        "n_realisations": n,
        "seed": seed,
    }
    data.update(over)
    return CampaignSpec.model_validate(data)


def chunked(spec, indices, size):
    parts = [draw(spec, indices[i : i + size]) for i in range(0, len(indices), size)]
    return pd.concat(parts, ignore_index=True).sort_values("index", ignore_index=True)


@pytest.mark.parametrize("method", ["random", "sobol", "lhs"])
def test_draws_depend_only_on_seed_and_index(method):
    spec = make(method)
    whole = draw(spec, range(100))
    assert list(whole.columns) == ["index", "M22", "D22", "K22", "sign"]
    np.testing.assert_array_equal(whole["index"], np.arange(100))
    pd.testing.assert_frame_equal(chunked(spec, np.arange(100), 7), whole)
    shuffled = np.random.default_rng(0).permutation(100)
    pd.testing.assert_frame_equal(chunked(spec, shuffled, 13), whole)
    pd.testing.assert_frame_equal(draw(spec, shuffled), whole)  # returned sorted
    # a late subset on its own gives the rows of the whole run
    sub = draw(spec, [97, 3, 50])
    pd.testing.assert_frame_equal(sub, whole.iloc[[3, 50, 97]].reset_index(drop=True))
    # another seed, other values
    other = draw(make(method, seed=4), range(100))
    assert not np.allclose(other["M22"], whole["M22"])


@pytest.mark.parametrize("method", ["random", "sobol", "lhs"])
def test_draws_lie_in_their_ranges(method):
    d = draw(make(method, n=512), range(512))
    assert d["M22"].between(0.01, 100.0).all()
    assert d["D22"].between(5.0, 10.0).all()
    assert set(d["K22"]) == {0.0, 0.5, 2.0}
    assert set(d["sign"]) == {1.0, -1.0}
    # log-uniform: log10 spread evenly over [-2, 2]; uniform: evenly over [5, 10]
    hist, _ = np.histogram(np.log10(d["M22"]), bins=4, range=(-2, 2))
    assert hist.min() > 512 / 4 * 0.7
    hist, _ = np.histogram(d["D22"], bins=4, range=(5, 10))
    assert hist.min() > 512 / 4 * 0.7
    assert 0.4 < (d["sign"] > 0).mean() < 0.6


def test_sobol_points_are_the_scrambled_sequence():
    spec = make("sobol", n=64)
    u = unit_design(spec, range(64))[:, :2]  # M22, D22 are the continuous columns
    gen = np.random.default_rng(spec.seed)
    try:
        engine = qmc.Sobol(2, scramble=True, rng=gen)
    except TypeError:  # SciPy < 1.15
        engine = qmc.Sobol(2, scramble=True, seed=gen)
    np.testing.assert_array_equal(u, engine.random(64))
    # a balanced design: each half of [0, 1) gets exactly half of the 64 points
    assert ((u < 0.5).sum(axis=0) == 32).all()


def test_lhs_is_one_hypercube_over_the_whole_campaign():
    spec = make("lhs", n=50)
    u = unit_design(spec, range(50))[:, :2]
    for col in u.T:  # one point per stratum
        assert sorted(np.floor(col * 50).astype(int)) == list(range(50))
    np.testing.assert_array_equal(unit_design(spec, [49, 0])[:, :2], u[[0, 49]])


def test_qmc_leaves_values_and_signs_to_the_per_realisation_generator():
    a, b = draw(make("random"), range(40)), draw(make("sobol"), range(40))
    pd.testing.assert_series_equal(a["K22"], b["K22"])
    pd.testing.assert_series_equal(a["sign"], b["sign"])
    assert not np.allclose(a["M22"], b["M22"])


def test_fixed_sign_and_several_load_steps():
    steps = [
        {"type": "load_step", "bus": 5, "p": 0.5, "q": 0.5, "sign": -1, "time": 1.0},
        {"type": "load_step", "bus": 8, "p": 0.2, "q": 0.0, "sign": "random", "time": 2.0},
    ]
    d = draw(make(contingency=steps), range(50))
    assert list(d.columns[-2:]) == ["sign", "sign_2"]
    assert (d["sign"] == -1.0).all()
    assert set(d["sign_2"]) == {1.0, -1.0}
    no_step = make(contingency=[{"type": "branch_outage", "branch": 3, "time": 1.0}])
    assert draw(no_step, range(3))["sign"].isna().all()


def test_ties_copy_the_leader():
    spec = spec_from_preset("vsm_coupled", n_realisations=30)
    d = draw(spec, range(30))
    assert list(d.columns) == ["index", "D12", "D21", "sign"]
    np.testing.assert_array_equal(d["D21"], d["D12"])
    M, D, _, dual = parameter_arrays(spec, d, 3, GSC_BUSES)
    np.testing.assert_array_equal(D[:, :, 1, 0], D[:, :, 0, 1])
    np.testing.assert_array_equal(D[:, 0, 0, 1], d["D12"])
    # the rest is the preset base
    base = get_gsc_preset("vsm_coupled").matrices()
    np.testing.assert_array_equal(D[:, :, 1, 1], base["D"][1, 1])
    np.testing.assert_array_equal(M, np.broadcast_to(base["M"], M.shape))
    assert M.shape == (30, 3, 2, 2) and dual.shape == (30, 3) and not dual.any()
    # ties apply after the draws, whatever the follower column holds
    d2 = d.assign(D21=-1.0)
    np.testing.assert_array_equal(parameter_arrays(spec, d2, 3, GSC_BUSES)[1], D)


def test_per_device_parameter_changes_only_its_device():
    spec = make(
        parameters=[
            {
                "name": "M22",
                "distribution": "log_uniform",
                "low": 0.01,
                "high": 100.0,
                "devices": [2],
            },
            {"name": "K11", "distribution": "uniform", "low": 1.0, "high": 2.0, "devices": [1, 3]},
        ],
        ties={"K22": "K11"},
    )
    d = draw(spec, range(20))
    assert list(d.columns) == [
        "index",
        "M22@bus2",
        "K11@bus1",
        "K11@bus3",
        "K22@bus1",
        "K22@bus3",
        "sign",
    ]
    M, _, K, _ = parameter_arrays(spec, d, 3, GSC_BUSES)
    base = get_gsc_preset("vsm").matrices()
    np.testing.assert_array_equal(M[:, 1, 1, 1], d["M22@bus2"])
    np.testing.assert_array_equal(M[:, [0, 2]], np.broadcast_to(base["M"], (20, 2, 2, 2)))
    np.testing.assert_array_equal(K[:, 0, 0, 0], d["K11@bus1"])
    np.testing.assert_array_equal(K[:, 2, 0, 0], d["K11@bus3"])
    np.testing.assert_array_equal(K[:, 2, 1, 1], d["K11@bus3"])  # tied per device
    np.testing.assert_array_equal(K[:, 1], np.broadcast_to(base["K"], (20, 2, 2)))
    assert not np.allclose(d["K11@bus1"], d["K11@bus3"])  # independent draws


def test_parameter_arrays_takes_an_explicit_base():
    spec = make()
    d = draw(spec, range(4))
    base = (
        np.zeros((3, 2, 2)),
        np.ones((3, 2, 2)),
        np.full((3, 2, 2), 2.0),
        np.array([True, False, True]),
    )
    M, _, K, dual = parameter_arrays(spec, d, 3, GSC_BUSES, base=base)
    np.testing.assert_array_equal(M[:, :, 1, 1], np.repeat(d["M22"].to_numpy()[:, None], 3, 1))
    assert (M[:, :, 0, 0] == 0).all() and (K[:, :, 0, 0] == 2.0).all()
    np.testing.assert_array_equal(dual, np.tile([True, False, True], (4, 1)))


def test_check_indices():
    spec = make(n=10)
    np.testing.assert_array_equal(check_indices(spec, [3, 1, 2]), [1, 2, 3])
    with pytest.raises(ValueError, match="indices"):
        check_indices(spec, [10])
    with pytest.raises(ValueError, match="indices"):
        check_indices(spec, [-1])
    with pytest.raises(ValueError, match="repeated"):
        check_indices(spec, [1, 1])
    assert draw(spec, []).shape[0] == 0
