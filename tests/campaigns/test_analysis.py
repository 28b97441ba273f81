"""campaigns.analysis on synthetic results tables with known rates and known best rows."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from campaigns import analysis
from campaigns.analysis import (
    bin_edges,
    parameter_columns,
    recommended_ranges,
    summarise,
    top_configurations,
    unstable_rate_bins,
    wilson_interval,
)

N = 20_000
PLANTED = 5  # rows with planted minimal mu_ts
REASONS = ("eig_unstable", "eig_fast", "cf_not_settled", "limits", "newton_divergence")


def synthetic_table(
    n: int = N, seed: int = 12345, p_low: float = 0.9, p_high: float = 0.1
) -> pd.DataFrame:
    """A results table shaped like the campaign's: ``M22, D22, D11, K11`` log-uniform on
    [0.01, 100]; unstable with probability ``p_low`` below ``M22 = 1`` and ``p_high`` above;
    the unstable rows fail one of ``REASONS`` (eigen failures are not simulated, as with eigen
    screening); ``mu_ts`` grows with ``D22`` for the stable rows, and rows ``PLANTED``..ones
    have planted minimal values ``1e-3 * rank``; one unstable (unsettled) row has ``mu_ts = 0``.
    """
    rng = np.random.default_rng(seed)
    params = {p: 10 ** rng.uniform(-2, 2, n) for p in ("M22", "D22", "D11", "K11")}
    unstable = rng.random(n) < np.where(params["M22"] < 1, p_low, p_high)
    reason = np.where(unstable, rng.choice(REASONS, n), "")
    eig_fail = np.isin(reason, ("eig_unstable", "eig_fast"))
    simulated = ~eig_fail
    numeric = reason == "newton_divergence"

    def na_where_not_simulated(values):
        arr = pd.array(values, dtype="boolean")
        arr[~simulated] = pd.NA
        return arr

    mu_ts = 1.0 + np.log10(params["D22"]) + 2 + rng.random(n)  # in [1, 6)
    mu_ts = np.where(simulated & ~numeric, mu_ts, np.nan)
    df = pd.DataFrame(
        {
            "index": np.arange(n),
            **params,
            "sign": rng.choice([-1.0, 1.0], n),
            "cf_settled": na_where_not_simulated(
                ~np.isin(reason, ("cf_not_settled", "newton_divergence"))
            ),
            "eig_stable": reason != "eig_unstable",
            "eig_fast_ok": reason != "eig_fast",
            "sim_ok": na_where_not_simulated(~numeric),
            "limits_ok": na_where_not_simulated(~np.isin(reason, ("limits", "newton_divergence"))),
            "simulated": simulated,
            "failure_reason": reason,
            "stable": ~unstable,
            "paper_stable": ~unstable | (reason == "limits"),
            "max_real_eig": np.where(reason == "eig_unstable", 0.5, -0.1),
            "fastest_decay": rng.uniform(1, 50, n),
            "fastest_oscillation": rng.uniform(0, 50, n),
            "mu_t_rho": mu_ts / 4,
            "mu_t_omega": mu_ts / 4,
            "mu_s_omega": mu_ts / 4,
            "mu_s_v": mu_ts / 4,
            "mu_ts": mu_ts,
            "final_frequency": np.where(simulated, 1.0, np.nan),
            "frequency_nadir": np.where(simulated, 0.99, np.nan),
            "frequency_zenith": np.where(simulated, 1.01, np.nan),
            "max_rocof_hz_s": np.where(simulated, 0.5, np.nan),
            "min_voltage": np.where(simulated, 0.95, np.nan),
            "max_voltage": np.where(simulated, 1.05, np.nan),
            "wall_time_s": np.full(n, 1e-3),
        }
    )
    stable_rows = np.flatnonzero(~unstable)
    best = rng.choice(stable_rows, PLANTED, replace=False)
    df.loc[best, "mu_ts"] = 1e-3 * np.arange(1, PLANTED + 1)
    df.attrs["best"] = tuple(int(i) for i in best)  # in rank order
    worst_unstable = np.flatnonzero(reason == "cf_not_settled")[0]
    df.loc[worst_unstable, "mu_ts"] = 0.0
    df.attrs["unstable_zero"] = int(worst_unstable)
    return df


@pytest.fixture(scope="module")
def table() -> pd.DataFrame:
    return synthetic_table()


def _truth(bins: pd.DataFrame) -> np.ndarray:
    centre = np.sqrt(bins["low"] * bins["high"])
    return np.where(centre < 1, 0.9, 0.1)


# ----------------------------------------------------------------------------- columns, edges


def test_parameter_columns(table):
    assert parameter_columns(table) == ["M22", "D22", "D11", "K11"]
    extra = table.assign(**{"M22@bus3": 1.0, "note": "x", "flag": True, "sign_2": 1.0})
    assert parameter_columns(extra) == ["M22", "D22", "D11", "K11", "M22@bus3"]


def test_bin_edges_log_spaced_and_cover_range(table):
    bins = unstable_rate_bins(table, "M22", bins=20, low=0.01, high=100)
    assert len(bins) == 20
    assert bins["low"].iloc[0] == 0.01 and bins["high"].iloc[-1] == 100
    np.testing.assert_allclose(bins["low"].iloc[1:].to_numpy(), bins["high"].iloc[:-1])
    steps = np.diff(np.log10(np.r_[bins["low"].to_numpy(), 100]))
    np.testing.assert_allclose(steps, 0.2)
    assert list(bins.columns) == [
        "low",
        "high",
        "n",
        "unstable",
        "rate",
        "ci_low",
        "ci_high",
        "eig_unstable",
        "eig_fast",
        "cf_not_settled",
        "limits",
        "numeric",
        "invalid_parameters",
    ]


def test_bin_edges_linear_and_errors():
    np.testing.assert_allclose(bin_edges(0, 10, 5, "linear"), [0, 2, 4, 6, 8, 10])
    assert len(bin_edges(3.0, 3.0, 20, "log")) == 2  # a fixed value: one bin
    for args in (
        (0.0, 1.0, 5, "log"),
        (2.0, 1.0, 5, "log"),
        (1.0, 2.0, 0, "log"),
        (1.0, 2.0, 5, "cubic"),
    ):
        with pytest.raises(ValueError):
            bin_edges(*args)


def test_counts_sum_to_n(table):
    bins = unstable_rate_bins(table, "M22", low=0.01, high=100)
    assert bins["n"].sum() == len(table)
    assert bins["unstable"].sum() == (~table["stable"]).sum()
    # every unstable synthetic row fails exactly one named criterion except numeric failures,
    # which the simulator also marks as unsettled and out of limits
    numeric = (table["failure_reason"] == "newton_divergence").sum()
    crit = bins[list(analysis.CRITERIA_FAILURES)].to_numpy().sum()
    assert crit == bins["unstable"].sum() + 2 * numeric


def test_rates_match_truth(table):
    bins = unstable_rate_bins(table, "M22", bins=20, low=0.01, high=100)
    truth = _truth(bins)
    assert np.all(bins["n"] > 800)  # ~1000 per bin
    assert np.all(np.abs(bins["rate"] - truth) < 0.04)  # ~4 standard deviations
    covered = (bins["ci_low"] <= truth) & (truth <= bins["ci_high"])
    assert covered.sum() >= 16  # 95 % intervals: ~19 of 20 expected
    wide = unstable_rate_bins(table, "M22", low=0.01, high=100, confidence=0.999)
    assert np.all((wide["ci_low"] <= truth) & (truth <= wide["ci_high"]))
    assert np.all(wide["ci_high"] - wide["ci_low"] > bins["ci_high"] - bins["ci_low"])


def test_unrelated_parameter_has_flat_rate(table):
    bins = unstable_rate_bins(table, "D22", low=0.01, high=100)
    overall = (~table["stable"]).mean()  # ~0.5
    assert np.all(np.abs(bins["rate"] - overall) < 0.06)


def test_wilson_interval_known_values():
    lo, hi = wilson_interval([0, 5, 10], [10, 10, 10])
    np.testing.assert_allclose(lo, [0.0, 0.23659, 0.72246], atol=1e-4)
    np.testing.assert_allclose(hi, [0.27754, 0.76341, 1.0], atol=1e-4)
    lo, hi = wilson_interval(0, 0)
    assert np.isnan(lo) and np.isnan(hi)


def test_default_range_and_outside_values(table):
    sub = table.iloc[:1000]
    bins = unstable_rate_bins(sub, "M22")  # data's min/max
    assert bins["low"].iloc[0] == sub["M22"].min() and bins["high"].iloc[-1] == sub["M22"].max()
    assert bins["n"].sum() == 1000
    narrow = unstable_rate_bins(sub, "M22", bins=4, low=0.1, high=10)
    inside = ((sub["M22"] >= 0.1) & (sub["M22"] <= 10)).sum()
    assert narrow["n"].sum() == inside
    lin = sub.assign(X=np.linspace(-1, 1, 1000))
    assert analysis.default_range(lin["X"]) == (-1.0, 1.0, "linear")
    assert analysis.resolve_ranges(lin)["M22"][2] == "log"
    bins = unstable_rate_bins(lin, "X", bins=4, scale="linear")
    np.testing.assert_allclose(bins["low"], [-1, -0.5, 0, 0.5])
    assert bins["n"].tolist() == [250, 250, 250, 250]


def test_empty_bins_have_nan_rate(table):
    bins = unstable_rate_bins(table, "M22", bins=30, low=1e-3, high=100)  # 1e-3..1e-2 empty
    empty = bins["n"] == 0
    assert empty.sum() == 6
    assert bins.loc[empty, ["rate", "ci_low", "ci_high"]].isna().all().all()


# ----------------------------------------------------------------------------- recommended


def test_recommended_range_matches_truth(table):
    bins = unstable_rate_bins(table, "M22", low=0.01, high=100)
    rec = recommended_ranges(bins, threshold=0.15)
    assert len(rec) == 1
    assert rec[0] == pytest.approx((1.0, 100.0), rel=1e-9)
    assert recommended_ranges(bins, threshold=0.01) == []


def test_recommended_ranges_merging_rules():
    bins = pd.DataFrame(
        {
            "low": [1.0, 2, 3, 4, 5, 6, 7],
            "high": [2.0, 3, 4, 5, 6, 7, 8],
            "n": [100, 100, 100, 0, 100, 3, 100],
            "rate": [0.0, 0.02, 0.5, np.nan, 0.01, 0.0, 0.04],
            "ci_high": [0.03, 0.06, 0.6, np.nan, 0.04, 0.5, 0.09],
        }
    )
    assert recommended_ranges(bins, 0.05) == [(1.0, 2.0), (5.0, 6.0)]
    assert recommended_ranges(bins, 0.05, statistic="rate") == [(1.0, 3.0), (5.0, 8.0)]
    assert recommended_ranges(bins, 0.05, statistic="rate", min_n=10) == [
        (1.0, 3.0),
        (5.0, 6.0),
        (7.0, 8.0),
    ]
    with pytest.raises(ValueError):
        recommended_ranges(bins, 0.05, statistic="median")


# ----------------------------------------------------------------------------- top


def test_top_configurations_returns_planted_best(table):
    top = top_configurations(table, n=5)
    assert top["index"].tolist() == list(table.attrs["best"])
    assert top["rank"].tolist() == [1, 2, 3, 4, 5]
    np.testing.assert_allclose(top["mu_ts"], 1e-3 * np.arange(1, 6))
    assert top["stable"].all()
    assert table.attrs["unstable_zero"] not in top["index"].tolist()
    assert len(top_configurations(table, n=0)) == 0


def test_top_configurations_ties_and_nan():
    df = pd.DataFrame(
        {
            "index": [7, 3, 5, 1, 2],
            "M22": 1.0,
            "stable": [True, True, True, False, True],
            "mu_ts": [1.0, 1.0, 0.5, 0.1, np.nan],
        }
    )
    top = top_configurations(df, n=10)
    assert top["index"].tolist() == [5, 3, 7]


# ----------------------------------------------------------------------------- criteria, NA


def _hand_table() -> pd.DataFrame:
    """Six realisations: 0 stable; 1 eigen-unstable (not simulated); 2 too fast and unstable
    (not simulated); 3 unsettled; 4 numeric failure (also unsettled, out of limits); 5 out of
    limits only (paper-stable)."""
    b = lambda *v: pd.array(v, dtype="boolean")  # noqa: E731
    return pd.DataFrame(
        {
            "index": range(6),
            "M22": [0.1, 0.2, 0.3, 1.0, 2.0, 3.0],
            "cf_settled": b(True, pd.NA, pd.NA, False, False, True),
            "eig_stable": [True, False, False, True, True, True],
            "eig_fast_ok": [True, True, False, True, True, True],
            "sim_ok": b(True, pd.NA, pd.NA, True, False, True),
            "limits_ok": b(True, pd.NA, pd.NA, True, False, False),
            "simulated": [True, False, False, True, True, True],
            "failure_reason": [
                "",
                "eig_unstable",
                "eig_unstable",
                "cf_not_settled",
                "nan",
                "limits",
            ],
            "stable": [True, False, False, False, False, False],
            "paper_stable": [True, False, False, False, False, True],
            "mu_ts": [1.0, np.nan, np.nan, 2.0, np.nan, 3.0],
        }
    )


def test_by_criterion_hand_table():
    df = _hand_table()
    s = summarise(df, ranges={"M22": (0.1, 10.0, "log")}, bins=2)
    assert s["by_criterion"] == {
        "eig_unstable": 2,
        "eig_fast": 1,
        "cf_not_settled": 2,
        "limits": 2,
        "numeric": 1,
        "invalid_parameters": 0,
    }
    assert s["counts"] == {
        "total": 6,
        "stable": 1,
        "unstable": 5,
        "failed_numeric": 1,
        "not_simulated": 2,
        "unstable_rate": 5 / 6,
    }
    b0, b1 = s["parameters"]["M22"]["bins"]  # [0.1, 1) and [1, 10]
    assert (b0["n"], b0["unstable"], b1["n"], b1["unstable"]) == (3, 2, 3, 3)
    assert b0["by_criterion"] == {
        "eig_unstable": 2,
        "eig_fast": 1,
        "cf_not_settled": 0,
        "limits": 0,
        "numeric": 0,
        "invalid_parameters": 0,
    }
    assert b1["by_criterion"] == {
        "eig_unstable": 0,
        "eig_fast": 0,
        "cf_not_settled": 2,
        "limits": 2,
        "numeric": 1,
        "invalid_parameters": 0,
    }


def test_invalid_parameters_counted_apart():
    """campaigns.chunk marks draws it cannot simulate: eigen criteria False (not computed),
    the others NA, reason "invalid_parameters"; they must not inflate eig_unstable/eig_fast."""
    df = _hand_table()
    df.loc[0, ["eig_stable", "eig_fast_ok", "simulated", "stable", "paper_stable"]] = False
    df.loc[0, ["cf_settled", "sim_ok", "limits_ok"]] = pd.NA
    df.loc[0, "failure_reason"] = "invalid_parameters"
    s = summarise(df)
    assert s["by_criterion"]["invalid_parameters"] == 1
    assert (s["by_criterion"]["eig_unstable"], s["by_criterion"]["eig_fast"]) == (2, 1)
    assert analysis.primary_reason(df)[0] == "invalid_parameters"


def test_not_simulated_na_is_never_a_failure():
    df = _hand_table()
    fails = analysis.criterion_failures(df)
    for name in ("cf_not_settled", "limits", "numeric"):
        assert not fails[name][[1, 2]].any()  # NA rows
    # the same table with plain bools where NA was: False would count
    plain = df.assign(cf_settled=df["cf_settled"].fillna(False).astype(bool))
    assert analysis.criterion_failures(plain)["cf_not_settled"].sum() == 4


def test_paper_stable_verdict_and_primary_reason():
    df = _hand_table()
    assert analysis.counts(df, verdict="paper_stable")["stable"] == 2
    # row 5 (limits only) is not a failing realisation under the paper's verdict
    assert summarise(df, verdict="paper_stable")["by_criterion"]["limits"] == 1
    assert analysis.primary_reason(df).tolist() == [
        "",
        "eig_unstable",
        "eig_unstable",
        "cf_not_settled",
        "numeric",
        "limits",
    ]
    parts = analysis.primary_reason_bins(df, "M22", bins=2, low=0.1, high=10)
    rates = unstable_rate_bins(df, "M22", bins=2, low=0.1, high=10)
    assert parts[list(analysis.PRIMARY_REASONS)].sum(axis=1).tolist() == rates["unstable"].tolist()


def test_primary_reasons_stack_to_unstable(table):
    parts = analysis.primary_reason_bins(table, "K11", low=0.01, high=100)
    rates = unstable_rate_bins(table, "K11", low=0.01, high=100)
    np.testing.assert_array_equal(
        parts[list(analysis.PRIMARY_REASONS)].sum(axis=1), rates["unstable"]
    )
    assert parts["other"].sum() == 0


# ----------------------------------------------------------------------------- summary


def test_summarise_is_json_ready(table):
    ranges = {"M22": (1e-3, 100.0, "log")}  # the first bins are empty: NaN rates -> null
    s = summarise(table, ranges=ranges, bins=20, top_n=5, threshold=0.15)
    text = json.dumps(s, allow_nan=False)
    back = json.loads(text)
    assert set(back) >= {"counts", "by_criterion", "parameters", "top"}
    assert set(back["parameters"]) == {"M22", "D22", "D11", "K11"}
    m22 = back["parameters"]["M22"]
    assert m22["bins"][0]["rate"] is None and m22["bins"][0]["n"] == 0
    assert set(m22["bins"][-1]) == {
        "low",
        "high",
        "n",
        "unstable",
        "rate",
        "ci_low",
        "ci_high",
        "by_criterion",
    }
    assert sum(b["n"] for b in m22["bins"]) == N
    assert m22["recommended"] == [pytest.approx([1.0, 100.0], rel=1e-9)]
    assert back["parameters"]["D22"]["scale"] == "log"
    assert [r["rank"] for r in back["top"]] == [1, 2, 3, 4, 5]
    assert back["top"][0]["mu_ts"] == pytest.approx(1e-3)
    assert isinstance(back["top"][0]["index"], int)
    assert back["counts"]["total"] == N
    assert back["counts"]["stable"] + back["counts"]["unstable"] == N
    assert back["counts"]["not_simulated"] == (~table["simulated"]).sum()
    total = back["by_criterion"]
    for name in analysis.CRITERIA_FAILURES:
        assert sum(b["by_criterion"][name] for b in m22["bins"]) == total[name]


def test_summarise_handles_all_nan_parameter_and_no_stable():
    df = _hand_table().assign(X=np.nan, stable=False)
    s = summarise(df)
    json.dumps(s, allow_nan=False)
    assert s["parameters"]["X"]["bins"] == [] and s["top"] == []
