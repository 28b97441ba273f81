"""campaigns.refine and the focus mixture of campaigns.sampling: determinism, the share drawn
in the box, unbiased weighted rates, the focus box and the errors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from campaigns.refine import focus_bounds, refine_seed, refine_spec, weighted_rates
from campaigns.sampling import draw, focus_weights
from campaigns.spec import spec_from_preset

BOX = {"M22": [1.0, 10.0], "K11": [0.01, 0.1]}


def focused(n: int = 4000, share: float = 0.5, seed: int = 11):
    return spec_from_preset("vsm", n_realisations=n, seed=seed,
                            sampling={"method": "random",
                                      "focus": {"bounds": BOX, "share": share}})


def test_focus_draws_are_deterministic_and_fill_the_box_at_the_share():
    spec = focused()
    whole = draw(spec, range(4000))
    part = draw(spec, [3999, 7, 1200])
    pd.testing.assert_frame_equal(part, whole.iloc[[7, 1200, 3999]].reset_index(drop=True))
    inside = whole["M22"].between(1, 10) & whole["K11"].between(0.01, 0.1)
    # share 1/2 from the box, plus the plain draws that fall in it (1/4 * 1/4 of them)
    assert inside.mean() == pytest.approx(0.5 + 0.5 / 16, abs=0.03)
    assert whole["M22"].between(0.01, 100).all() and whole["D22"].between(0.01, 100).all()
    # the unbounded columns keep their plain draws
    plain = draw(spec_from_preset("vsm", n_realisations=4000, seed=11), range(4000))
    # the focus number comes after the others: unbounded columns and signs are the plain draw
    pd.testing.assert_frame_equal(whole[["D22", "D11", "sign"]], plain[["D22", "D11", "sign"]])
    moved = ~np.isclose(whole["M22"], plain["M22"])
    assert moved.mean() == pytest.approx(0.5, abs=0.03)  # the rows drawn in the box


def test_weighted_rates_are_unbiased_for_the_original_distribution():
    spec = focused()
    df = draw(spec, range(4000))
    w = focus_weights(spec, df)
    assert w.min() == pytest.approx(1 / (0.5 + 0.5 * 16)) and w.max() == pytest.approx(2.0)
    # "unstable" when M22 < 1: probability 1/2 under the log-uniform [0.01, 100]
    df["stable"] = df["M22"] >= 1.0
    df["sim_ok"] = True
    r = weighted_rates(spec, df)
    assert r["unstable_rate"] == pytest.approx(0.5, abs=0.03)
    assert r["ci_low"] <= 0.5 <= r["ci_high"]
    assert r["unweighted_unstable_rate"] < 0.35  # the box (M22 >= 1) was oversampled
    assert r["n_eff"] < r["n"] == 4000
    # no focus: weights 1 and the weighted rate is the plain one
    plain = spec_from_preset("vsm", n_realisations=100, seed=1)
    assert np.all(focus_weights(plain, df) == 1.0)


def _results(n: int = 3000, seed: int = 2) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({p: 10 ** rng.uniform(-2, 2, n) for p in ("M22", "D22", "D11", "K11")})
    df.insert(0, "index", np.arange(n))
    df["stable"] = df["D22"].between(5, 50) & df["K11"].between(5, 50)
    df["sim_ok"] = True
    df["mu_ts"] = 1.0
    return df


def test_refine_spec_focuses_on_the_region_with_a_fresh_seed():
    spec = spec_from_preset("vsm", n_realisations=3000, seed=1)
    new = refine_spec(spec, "c0ffee", _results(), 500)
    assert new.n_realisations == 500 and new.seed == refine_seed("c0ffee", 1) != spec.seed
    assert (new.origin.campaign, new.origin.kind) == ("c0ffee", "refine")
    b = new.sampling.focus.bounds
    assert 3 <= b["D22"][0] <= 8 and 30 <= b["D22"][1] <= 80
    assert new.sampling.focus.share == 0.5


def test_refine_falls_back_to_the_stable_bounding_box_and_needs_a_stable_row():
    spec = spec_from_preset("vsm", n_realisations=3000, seed=1)
    df = _results()
    df["stable"] = df["index"].isin([10, 20])  # two stable rows: no region
    bounds, why = focus_bounds(spec, df)
    assert why == "stable"
    for c in ("M22", "D22"):
        lo, hi = df.loc[[10, 20], c].min(), df.loc[[10, 20], c].max()
        assert bounds[c][0] <= lo and bounds[c][1] >= hi
    df["stable"] = False
    with pytest.raises(ValueError, match="no stable realisation"):
        refine_spec(spec, "c0ffee", df, 10)
    with pytest.raises(ValueError, match="n: must be >= 1"):
        refine_spec(spec, "c0ffee", _results(), 0)
    with pytest.raises(ValueError, match="only a plain random campaign"):
        refine_spec(focused(), "c0ffee", _results(), 10)


def test_focus_fields_are_validated_by_name():
    with pytest.raises(ValidationError, match=r"sampling.focus.bounds.M22: .* must lie in"):
        spec_from_preset("vsm", sampling={"focus": {"bounds": {"M22": [0.001, 1.0]}}})
    with pytest.raises(ValidationError, match=r"sampling.focus.bounds.K22: not a log_uniform"):
        spec_from_preset("vsm", sampling={"focus": {"bounds": {"K22": [0.1, 1.0]}}})
    with pytest.raises(ValidationError, match="needs method 'random'"):
        spec_from_preset("vsm", sampling={"method": "sobol", "focus": {"bounds": BOX}})
    with pytest.raises(ValidationError, match="share"):
        spec_from_preset("vsm", sampling={"focus": {"bounds": BOX, "share": 1.0}})
    # a spec without focus keeps its canonical JSON free of the new field
    assert '"focus"' not in spec_from_preset("vsm").to_json()
