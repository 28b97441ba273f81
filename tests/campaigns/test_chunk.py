"""campaigns.chunk: a chunk is one batched run; the table does not depend on the chunking."""

from __future__ import annotations

import pickle

import numpy as np
import pandas as pd
import pytest

from campaigns.chunk import INVALID_PARAMETERS, RESULT_COLUMNS, prepare, run_chunk
from campaigns.spec import CampaignSpec, spec_from_preset
from simcore.gsc_presets import get_gsc_preset

VERDICT = [
    "cf_settled",
    "eig_stable",
    "eig_fast_ok",
    "sim_ok",
    "limits_ok",
    "simulated",
    "failure_reason",
    "stable",
    "paper_stable",
]
SHORT = {"t_end": 3.0}  # s: keeps the tests fast
LOOSE = {"eps_rho": 1e-3, "eps_omega": 1e-3}  # a few settle within 3 s: every verdict occurs


@pytest.fixture(scope="module")
def vsm():
    spec = spec_from_preset("vsm", n_realisations=100, simulation=SHORT, criteria=LOOSE)
    return spec, prepare(spec)


@pytest.fixture(scope="module")
def whole(vsm):
    spec, ctx = vsm
    return run_chunk(spec, ctx, np.arange(100))


def test_context_is_picklable_and_complete(vsm):
    _, ctx = vsm
    back = pickle.loads(pickle.dumps(ctx))
    assert back.gsc_buses == (1, 2, 3) and back.n_gsc == 3
    assert back.case == ctx.case
    np.testing.assert_array_equal(back.pf.v, ctx.pf.v)
    p = get_gsc_preset("vsm").matrices()
    np.testing.assert_array_equal(back.M, np.broadcast_to(p["M"], (3, 2, 2)))
    assert back.dual.shape == (3,) and not back.dual.any()


def test_table_columns(whole):
    assert list(whole.columns) == [
        "index",
        "M22",
        "D22",
        "D11",
        "K11",
        "sign",
        *RESULT_COLUMNS,
        "wall_time_s",
    ]
    np.testing.assert_array_equal(whole["index"], np.arange(100))
    assert (whole["wall_time_s"] > 0).all() and whole["wall_time_s"].nunique() == 1
    assert set(whole["sign"]) == {1.0, -1.0}
    # screened realisations: eigen verdicts only, the time-domain columns are unknown
    skipped = ~whole["simulated"]
    assert skipped.any() and not skipped.all()
    assert whole.loc[skipped, "cf_settled"].isna().all()
    assert whole.loc[skipped, "mu_ts"].isna().all()
    assert set(whole.loc[skipped, "failure_reason"]) <= {"eig_unstable", "eig_fast"}
    reasons = set(whole["failure_reason"])
    assert {"", "eig_unstable", "eig_fast", "cf_not_settled", "newton_divergence"} <= reasons
    assert whole["stable"].sum() == (whole["failure_reason"] == "").sum() > 0


def _bytes(s: pd.Series) -> bytes:
    arr = s.to_numpy()
    if arr.dtype == object:  # strings, nullable booleans
        return "\0".join(map(str, arr)).encode()
    return arr.tobytes()


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    a, b = a.reset_index(drop=True), b.reset_index(drop=True)
    assert list(a.columns) == list(b.columns)
    draws = ["index", "M22", "D22", "D11", "K11", "sign"]
    for col in [*draws, *VERDICT]:
        assert a[col].equals(b[col]), col
        assert _bytes(a[col]) == _bytes(b[col]), col
    for col in RESULT_COLUMNS:
        if col in VERDICT:
            continue
        if isinstance(a[col].dtype, pd.BooleanDtype):  # the grid-code / power-balance checks
            assert a[col].equals(b[col]), col
        elif col == "power_balance_residual_pct":  # a residual of Newton's noise (~1e-11 %)
            np.testing.assert_allclose(a[col], b[col], rtol=0, atol=1e-6, err_msg=col)
        else:  # Newton to 1e-12: the last bits depend on the batch
            np.testing.assert_allclose(a[col], b[col], rtol=1e-9, atol=1e-14, err_msg=col)


def test_rows_do_not_depend_on_chunking_or_order(vsm, whole):
    spec, ctx = vsm
    sevens = pd.concat(
        [run_chunk(spec, ctx, np.arange(i, min(i + 7, 100))) for i in range(0, 100, 7)],
        ignore_index=True,
    )
    _same(whole, sevens)
    # non-contiguous chunks, run in a shuffled order, indices shuffled within each chunk
    perm = np.random.default_rng(5).permutation(100)
    chunks = [perm[i : i + 25] for i in range(0, 100, 25)]
    parts = [run_chunk(spec, ctx, chunks[k]) for k in (2, 0, 3, 1)]
    for part, k in zip(parts, (2, 0, 3, 1), strict=True):
        np.testing.assert_array_equal(part["index"], np.sort(chunks[k]))
    shuffled = pd.concat(parts).sort_values("index", ignore_index=True)
    _same(whole, shuffled)


def test_context_must_match_the_spec(vsm):
    spec, ctx = vsm
    other = spec_from_preset("dvsm", n_realisations=10, simulation=SHORT)
    with pytest.raises(ValueError, match="context"):
        run_chunk(other, ctx, [0])
    with pytest.raises(ValueError, match="indices"):
        run_chunk(spec, ctx, [])
    with pytest.raises(ValueError, match="indices"):
        run_chunk(spec, ctx, [100])


def test_draws_the_simulator_cannot_take_are_marked():
    spec = CampaignSpec.model_validate(
        {
            "name": "m12",
            "gsc": {"preset": "vsm_extended"},  # M11 = 0.01, M22 = 10: |M12| <= 0.63 is PSD
            "parameters": [{"name": "M12", "distribution": "uniform", "low": -2.0, "high": 2.0}],
            "simulation": SHORT,
            "n_realisations": 12,
            "seed": 0,
        }
    )
    tab = run_chunk(spec, prepare(spec), range(12))
    bad = (tab["M12"] / 2) ** 2 > 0.01 * 10
    assert bad.any() and not bad.all()
    np.testing.assert_array_equal(tab["failure_reason"] == INVALID_PARAMETERS, bad)
    assert not tab.loc[bad, ["stable", "paper_stable", "simulated"]].any().any()
    assert tab.loc[bad, "mu_ts"].isna().all() and tab.loc[bad, "cf_settled"].isna().all()
    assert tab.loc[~bad, "failure_reason"].ne(INVALID_PARAMETERS).all()


def test_other_contingencies_run():
    spec = CampaignSpec.model_validate(
        {
            "name": "events",
            "gsc": {"preset": "vsm"},
            "parameters": [{"name": "D22", "distribution": "values", "values": [20.0, 30.0]}],
            "contingency": [
                {"type": "branch_outage", "branch": 3, "time": 0.5},
                {"type": "device_trip", "device": 3, "time": 1.0},
            ],
            "simulation": SHORT,
            "n_realisations": 4,
            "seed": 0,
        }
    )
    tab = run_chunk(spec, prepare(spec), range(4))
    assert tab["sign"].isna().all()
    assert tab["sim_ok"].all() and tab["eig_stable"].all()
