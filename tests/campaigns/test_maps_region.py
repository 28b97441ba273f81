"""campaigns.maps and campaigns.region on synthetic results tables with a planted stable box."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from campaigns.maps import pair_grid, stability_maps
from campaigns.region import (
    box_of,
    conditioned_ranges,
    find_region,
    inside,
    mixture_weights,
    region_seed,
    region_specs,
    verification,
)
from campaigns.spec import spec_from_preset, spec_hash

PARAMS = ("M22", "D22", "D11", "K11")
RANGES = {p: (0.01, 100.0, "log") for p in PARAMS}
BOX = {"D22": (1.0, 30.0), "K11": (0.1, 10.0)}  # the planted stable box (M22, D11 free)


def planted(n: int = 4000, seed: int = 7, noise: float = 0.0) -> pd.DataFrame:
    """Stable inside ``BOX`` (but for a ``noise`` share flipped), unstable outside; ``mu_ts``
    grows with ``M22`` for the stable rows."""
    rng = np.random.default_rng(seed)
    df = pd.DataFrame({p: 10 ** rng.uniform(-2, 2, n) for p in PARAMS})
    df.insert(0, "index", np.arange(n))
    stable = inside(df, BOX) ^ (rng.random(n) < noise)
    df["stable"] = stable
    df["sim_ok"] = True
    df["failure_reason"] = np.where(stable, "", "eig_unstable")
    df["mu_ts"] = np.where(stable, df["M22"] * 1e-3, np.nan)
    return df


def test_pair_grid_counts_every_row_once_and_shares_match():
    df = planted()
    edges = np.geomspace(0.01, 100, 5)  # decades
    g = pair_grid(df, "D22", "K11", edges, edges)
    assert g["n"].shape == (4, 4) and g["n"].sum() == len(df)
    # D22 in [1, 10) x K11 in [0.1, 1): fully inside the box -> all stable
    assert g["share"][1, 2] == 1.0 and g["stable"][1, 2] == g["n"][1, 2] > 0
    # D22 below 0.1: outside -> none stable
    assert np.all(g["share"][:, 0] == 0.0)
    # the cells' stable counts add up to the stable rows
    assert g["stable"].sum() == int(df["stable"].sum())


def test_stability_maps_every_pair_and_the_stable_points():
    df = planted()
    m = stability_maps(df, RANGES, bins=8, max_points=100)
    json.dumps(m, allow_nan=False)
    pairs = [(p["x"], p["y"]) for p in m["pairs"]]
    assert len(pairs) == 6 and len(set(pairs)) == 6
    assert all(len(e["edges"]) == 9 for e in m["parameters"].values())
    for p in m["pairs"]:
        n, k = np.array(p["n"]), np.array(p["stable"])
        assert n.shape == (8, 8) and n.sum() == len(df) and k.sum() == int(df["stable"].sum())
        share = np.array([[np.nan if v is None else v for v in row] for row in p["share"]])
        np.testing.assert_allclose(share[n > 0], k[n > 0] / n[n > 0])
    pts = m["stable_points"]
    assert pts["total"] == int(df["stable"].sum()) and pts["returned"] == 100
    assert all(len(pts[p]) == 100 for p in PARAMS)
    assert set(pts["index"]) <= set(df.loc[df["stable"], "index"])


def test_prim_finds_the_planted_box():
    df = planted(noise=0.01)
    region = find_region(df, RANGES, alpha=0.05)
    assert region["found"] and len(region["boxes"]) == 1
    box = region["boxes"][0]
    assert box["share"] >= 0.95 and box["meets_target"] and box["n"] >= 20
    assert box["ci_low"] <= box["share"] <= box["ci_high"]
    b = box["bounds"]
    # the constrained parameters: close to the planted bounds (within a peel step, log scale)
    for p, (lo, hi) in BOX.items():
        assert lo / 2.5 <= b[p][0] <= lo * 2.5 and hi / 2.5 <= b[p][1] <= hi * 2.5, (p, b[p])
    # most of the planted box is covered: the free parameters stay wide
    for p in ("M22", "D11"):
        assert np.log10(b[p][1] / b[p][0]) > 2.5, (p, b[p])
    stable_in = df["stable"] & inside(df, b)
    assert box["stable"] == int(stable_in.sum())
    # best mu_ts in the box: the smallest M22 among its stable rows
    assert box["best_mu_ts"] == pytest.approx(df.loc[stable_in, "mu_ts"].min())


def test_no_region_when_nothing_is_stable_enough():
    df = planted()
    df["stable"] = np.random.default_rng(0).random(len(df)) < 0.5  # 50 % everywhere
    region = find_region(df, RANGES, alpha=0.05)
    assert not region["found"] and region["boxes"] == []
    assert conditioned_ranges(df, region, RANGES) == {}


def test_a_union_of_two_boxes():
    df = planted(n=6000)
    other = {"D22": (0.01, 0.1), "K11": (10.0, 100.0)}
    df["stable"] = inside(df, BOX) | inside(df, other)
    region = find_region(df, RANGES, alpha=0.05, max_boxes=2)
    assert len(region["boxes"]) == 2
    firsts = [b["bounds"]["D22"][0] for b in region["boxes"]]
    assert min(firsts) <= 0.011 and max(firsts) > 0.3  # one box each


def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match="alpha"):
        find_region(planted(), RANGES, alpha=1.5)
    with pytest.raises(ValueError, match="peel"):
        find_region(planted(), RANGES, peel=0.7)


def test_conditioned_ranges_use_the_other_bounds():
    df = planted()
    region = find_region(df, RANGES)
    cond = conditioned_ranges(df, region, RANGES, bins=4)
    assert set(cond) == set(PARAMS)
    # D22 given K11 (and the free ones) in the box: stable for D22 in [1, 30] only
    (lo, hi), = cond["D22"]["recommended"]
    assert lo >= 1.0 - 1e-9 and hi <= 100.0
    bounds = region["boxes"][0]["bounds"]
    for p in PARAMS:
        assert cond[p]["n"] == int(inside(df, bounds, skip=p).sum())


def test_region_specs_draw_inside_the_box_with_a_fresh_seed():
    spec = spec_from_preset("vsm", n_realisations=500, seed=1)
    region = find_region(planted(), RANGES)
    (check,) = region_specs(spec, "abc123", region, 64)
    assert check.n_realisations == 64 and check.seed == region_seed("abc123", 0, 1) != 1
    assert check.origin.campaign == "abc123" and check.origin.kind == "region"
    for p, b in region["boxes"][0]["bounds"].items():
        assert box_of(check)[p] == pytest.approx(b)
    assert check.to_json() != spec.to_json() and spec_hash(check) != spec_hash(spec)
    # a spec without origin keeps its canonical JSON (and so its hash) free of the new field
    assert '"origin"' not in spec.to_json() and '"origin"' in check.to_json()
    with pytest.raises(ValueError, match="n: must be >= 1"):
        region_specs(spec, "abc123", region, 0)
    with pytest.raises(ValueError, match="region"):
        region_specs(spec, "abc123", {"boxes": []}, 10)


def test_verification_counts_numeric_failures_as_unstable():
    df = planted(n=200)
    df["sim_ok"] = df["index"] % 50 != 0
    df.loc[~df["sim_ok"], "stable"] = False
    v = verification(df, alpha=0.05)
    assert v["n"] == 200 and v["stable"] + v["unstable"] == 200
    assert v["failed_numeric"] == 4 and v["share"] == v["stable"] / 200
    assert v["ci_low"] <= v["share"] <= v["ci_high"]
    assert v["meets_target"] == (v["share"] >= 0.95)


def test_mixture_weights_undo_the_extra_draws_inside_a_box():
    rng = np.random.default_rng(3)
    whole = pd.DataFrame({p: 10 ** rng.uniform(-2, 2, 2000) for p in PARAMS})
    box = {"D22": (0.01, 1.0)}
    extra = pd.DataFrame({p: 10 ** rng.uniform(-2, 2, 3000) for p in PARAMS})
    extra["D22"] = 10 ** rng.uniform(-2, 0, 3000)
    pooled = pd.concat([whole, extra], ignore_index=True)
    pooled["stable"] = pooled["D22"] < 1.0  # true share under the original draw: 1/2
    w = mixture_weights(pooled, [(2000, {}), (3000, box)], RANGES)
    assert w.mean() == pytest.approx(1.0)
    assert pooled["stable"].mean() > 0.75  # the pooled rows are biased towards the box
    assert np.average(pooled["stable"], weights=w) == pytest.approx(0.5, abs=0.03)
    # rows in the box weigh less: 2000 + 3000 * 2 (the box is half the log range) vs 2000
    ratio = w[pooled["D22"] >= 1.0].mean() / w[pooled["D22"] < 1.0].mean()
    assert ratio == pytest.approx((2000 + 3000 * 2) / 2000, rel=1e-9)
    region = find_region(pooled, RANGES, weights=w)
    b = region["boxes"][0]
    assert region["found"] and b["bounds"]["D22"][1] <= 1.0 and b["n_eff"] <= b["n"]
    with pytest.raises(ValueError, match="weights"):
        find_region(pooled, RANGES, weights=w[:-1])
