"""campaigns.chunk: the grid-code and power-balance columns of a campaign's rows follow the
spec's ``grid_code`` bands and agree with ``gsc simulate``'s ``grid_code`` and
``power_balance`` keys (service.summary) for the same realisation run alone."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from campaigns.chunk import build_events, check_columns, prepare, run_chunk, scenario_options
from campaigns.columns import GRID_CODE_COLUMNS, POWER_BALANCE_COLUMNS, SIMULATED_COLUMNS
from campaigns.sampling import parameter_arrays
from campaigns.spec import spec_from_preset
from service.summary import grid_code_section
from simcore.build import GSCSpec
from simcore.run import Scenario, simulate

# bands away from the defaults, so that the spec's section is what the rows are checked against
BANDS = {"frequency_hz": [59.5, 60.5], "voltage_kv": [210.0, 240.0],
         "voltage_nominal_kv": 220.0, "rocof_hz_s": 0.5, "rocof_window_s": 0.25}


@pytest.fixture(scope="module")
def campaign():
    spec = spec_from_preset("vsm", n_realisations=4, grid_code=BANDS,
                            simulation={"t_end": 3.0, "screen_eigen": False})
    context = prepare(spec)
    return spec, context, run_chunk(spec, context, np.arange(4))


def alone(spec, context, row: pd.DataFrame):
    """The realisation of ``row`` simulated on its own (B = 1), as gsc simulate does."""
    M, D, K, dual = parameter_arrays(spec, row, context.n_gsc, context.gsc_buses,
                                     base=context.base)
    scenario = Scenario(context.case, GSCSpec(M, D, K, dual, dual_sign=spec.gsc.sign), B=1,
                        events=build_events(spec, context, row), **scenario_options(spec))
    return simulate(scenario, record=False, pf=context.pf)


def test_rows_carry_the_columns_in_order(campaign):
    _, _, table = campaign
    names = (*GRID_CODE_COLUMNS, *POWER_BALANCE_COLUMNS)
    assert set(names) <= set(SIMULATED_COLUMNS)
    cols = list(table.columns)
    assert [c for c in cols if c in names] == list(names)
    for name in names:
        kind = "boolean" if name.endswith("_ok") else "float64"
        assert str(table[name].dtype) == kind, name
    assert table["simulated"].all()


def test_rows_follow_the_spec_bands(campaign):
    """Per check: pass exactly when the worst value lies in the spec's band (the worst value
    is the extreme with the smaller margin, so any violation shows in it)."""
    _, _, table = campaign
    t = table[table["grid_code_frequency_worst_hz"].notna()]
    assert len(t) >= 3
    ok = {c: t[f"grid_code_{c}_ok"].astype(bool) for c in ("frequency", "voltage", "rocof")}
    f = t["grid_code_frequency_worst_hz"]
    np.testing.assert_array_equal(ok["frequency"], (f >= 59.5) & (f <= 60.5))
    assert ((f == t["coi_nadir_hz"]) | (f >= t["coi_final_hz"])).all()
    v = t["grid_code_voltage_worst_pu"]
    np.testing.assert_array_equal(ok["voltage"], (v >= 210 / 220) & (v <= 240 / 220))
    assert ((v == t["min_voltage"]) | (v == t["max_voltage"])).all()
    r = t["grid_code_rocof_worst_hz_s"]
    np.testing.assert_array_equal(ok["rocof"], r <= 0.5)
    np.testing.assert_array_equal(r, t["coi_rocof_hz_s"])
    np.testing.assert_array_equal(t["grid_code_ok"].astype(bool),
                                  ok["frequency"] & ok["voltage"] & ok["rocof"])
    assert ok["frequency"].any() and not ok["voltage"].all()  # the bands bite both ways
    assert (t["power_balance_residual_pct"] < 1e-6).all() and t["power_balance_ok"].all()


@pytest.mark.parametrize("index", [0, 3])
def test_rows_agree_with_gsc_simulate_for_the_realisation(campaign, index):
    spec, context, table = campaign
    row = table[table["index"] == index]
    result = alone(spec, context, row)
    gc = grid_code_section(result)
    assert gc["frequency"]["band_hz"] == BANDS["frequency_hz"]
    assert gc["rocof"]["limit_hz_s"] == 0.5 and gc["rocof"]["window_s"] == 0.25
    r = row.iloc[0]
    for check, key in (("frequency", "worst_hz"), ("voltage", "worst_pu"),
                       ("voltage", "worst_kv"), ("rocof", "worst_hz_s")):
        name = f"grid_code_{check}_{key}"
        assert r[name] == pytest.approx(float(gc[check][key]), rel=1e-9, abs=1e-12), name
        assert bool(r[f"grid_code_{check}_ok"]) is bool(gc[check]["ok"])
    assert bool(r["grid_code_ok"]) is gc["ok"]
    pb = result.power_balance
    assert r["power_balance_residual_pct"] == pytest.approx(float(pb["residual_pct"][0]),
                                                            rel=1e-6, abs=1e-9)
    assert bool(r["power_balance_ok"]) is bool(pb["ok"][0])


def test_no_value_is_na_not_false(campaign):
    """A realisation without a time domain has NA checks and NaN values."""
    spec, context, table = campaign
    result = alone(spec, context, table[table["index"] == 0])
    for check in result.grid_code.values():
        for key, value in check.items():
            if value.dtype.kind == "f":
                check[key] = np.full_like(value, np.nan)
    result.power_balance["residual_pct"] = np.full(1, np.nan)
    cols = check_columns(result)
    assert all(pd.isna(cols[c][0]) for c in (*GRID_CODE_COLUMNS, *POWER_BALANCE_COLUMNS))


def test_columns_survive_parquet(campaign, tmp_path):
    from storage import parquet

    _, _, table = campaign
    names = [*GRID_CODE_COLUMNS, *POWER_BALANCE_COLUMNS]
    parquet.write_chunk(tmp_path, "c1", 0, table)
    back = parquet.read_results(tmp_path, "c1", columns=names)
    pd.testing.assert_frame_equal(back.reset_index(drop=True),
                                  table[names].reset_index(drop=True))
