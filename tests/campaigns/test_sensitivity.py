"""The saltelli design (campaigns.sampling) and Sobol' indices (campaigns.sensitivity) against a
function with known indices."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from pydantic import ValidationError

from campaigns.sampling import draw, saltelli_blocks
from campaigns.sensitivity import outputs, sobol
from campaigns.spec import CampaignSpec


def make(n_base: int = 256, seed: int = 5, **over) -> CampaignSpec:
    data = {
        "name": "salt",
        "parameters": [
            {"name": "M22", "distribution": "uniform", "low": 1.0, "high": 2.0},
            {"name": "D22", "distribution": "uniform", "low": 1.0, "high": 2.0},
            {"name": "D11", "distribution": "log_uniform", "low": 0.1, "high": 10.0},
        ],
        "sampling": {"method": "saltelli"},
        "n_realisations": n_base * 5,
        "seed": seed,
    }
    data.update(over)
    return CampaignSpec.model_validate(data)


def test_design_blocks_are_a_b_and_the_mixed_matrices():
    spec = make(64)
    n, d = saltelli_blocks(spec)
    assert (n, d) == (64, 3)
    x = draw(spec, range(spec.n_realisations))
    cols = ["M22", "D22", "D11"]
    A, B = x[cols].to_numpy()[:n], x[cols].to_numpy()[n:2 * n]
    assert not np.allclose(A, B)
    for j in range(d):
        AB = x[cols].to_numpy()[(2 + j) * n:(3 + j) * n]
        expect = A.copy()
        expect[:, j] = B[:, j]
        np.testing.assert_array_equal(AB, expect)
    # the sign is shared by the d + 2 runs of a base row
    signs = x["sign"].to_numpy().reshape(d + 2, n)
    assert np.all(signs == signs[0]) and set(np.unique(signs)) == {-1.0, 1.0}
    # per-realisation determinism: any chunking gives the same rows
    part = draw(spec, [3, 200, 130])
    pd.testing.assert_frame_equal(part, x.iloc[[3, 130, 200]].reset_index(drop=True))


def test_design_size_is_checked_and_named():
    with pytest.raises(ValidationError, match="n_realisations: saltelli with 3 parameters"):
        make(n_realisations=1000)
    with pytest.raises(ValidationError, match="n_realisations"):
        make(n_realisations=3 * 5)  # n = 3 is not a power of 2


def synthetic(spec: CampaignSpec, stable_rule) -> pd.DataFrame:
    x = draw(spec, range(spec.n_realisations))
    # log10(mu_ts) = M22 + 2 D22 (uniform on [1, 2]): first = total = 1/5 and 4/5, D11: 0
    x["mu_ts"] = 10 ** (x["M22"] + 2 * x["D22"])
    x["stable"] = stable_rule(x)
    x["sim_ok"] = True
    return x


def test_indices_of_a_known_function():
    spec = make(1024)
    df = synthetic(spec, lambda x: np.ones(len(x), dtype=bool))
    s = sobol(df, spec, n_boot=100)
    assert s["available"] and s["parameters"] == ["M22", "D22", "D11"]
    idx = s["outputs"]["mu_ts"]["indices"]
    for p, exact in (("M22", 0.2), ("D22", 0.8), ("D11", 0.0)):
        for kind in ("first", "total"):
            lo, hi = idx[p][f"{kind}_ci"]
            assert idx[p][kind] == pytest.approx(exact, abs=0.05), (p, kind)
            assert lo - 0.02 <= exact <= hi + 0.02, (p, kind, lo, hi)
    # a constant verdict: no variance, every index 0
    assert all(v["first"] == 0 and v["total"] == 0
               for v in s["outputs"]["stable"]["indices"].values())


def test_verdict_indices_find_the_parameter_that_decides():
    spec = make(512)
    df = synthetic(spec, lambda x: (x["D11"] < 1.0).to_numpy())
    idx = sobol(df, spec, n_boot=50)["outputs"]["stable"]["indices"]
    assert idx["D11"]["first"] == pytest.approx(1.0, abs=0.05)
    assert idx["D11"]["total"] == pytest.approx(1.0, abs=0.05)
    assert abs(idx["M22"]["total"]) < 0.05 and abs(idx["D22"]["first"]) < 0.05


def test_unstable_rows_take_the_worst_mu_ts_and_incomplete_designs_say_so():
    spec = make(64)
    df = synthetic(spec, lambda x: (x["M22"] < 1.5).to_numpy())
    y = outputs(df)
    worst = np.log10(df["mu_ts"]).max()
    assert np.all(y["mu_ts"][~df["stable"].to_numpy()] == worst)
    part = sobol(df.iloc[:-1], spec)
    assert part["available"] is False and "need all" in part["reason"]
    with pytest.raises(ValueError, match="saltelli"):
        sobol(df, make(64, sampling={"method": "random"}))
    # reproducible: the bootstrap is seeded by the campaign seed
    assert sobol(df, spec, n_boot=30) == sobol(df, spec, n_boot=30)
