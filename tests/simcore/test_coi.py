"""simcore.coi, simcore.gridcode, simcore.powerbalance, simcore.monitor: analytic checks and
the quantities a run reports (CoI frequency, windowed RoCoF, grid-code worst values, power
balance on a load step and a generator trip, representative buses)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from simcore.build import GSCSpec
from simcore.build_machines import MachineSpec
from simcore.case import Bus, Case, CaseError
from simcore.cases import load_case
from simcore.coi import CoiWeights, coi_summary, coi_weights, instant_rocof, windowed_rocof
from simcore.events import GeneratorTrip, LoadStep
from simcore.gridcode import GridCode, GridCodeError, band_check, grid_code_results
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions
from simcore.metrics import MetricsAccumulator
from simcore.monitor import representative_buses
from simcore.powerbalance import PowerBalance
from simcore.run import Scenario, simulate

SHORT = IntegratorOptions(t_end=3.0, dt=0.01)


@dataclass
class _Unit:
    """A unit as CoiWeights reads it: its live ``status (B, n)``."""

    status: np.ndarray


def _gsc(preset: str = "vsm", B: int = 1, m22: np.ndarray | None = None) -> GSCSpec:
    m = get_gsc_preset(preset).matrices()
    mats = {k: np.tile(v, (B, 3, 1, 1)) for k, v in m.items()}
    if m22 is not None:
        mats["M"][..., 1, 1] = m22
    return GSCSpec(mats["M"], mats["D"], mats["K"], dual=get_gsc_preset(preset).dual)


def test_two_unit_coi_is_the_inertia_weighted_mean_and_a_trip_leaves_it():
    unit = _Unit(np.ones((1, 2)))
    w = CoiWeights(np.array([0, 1]), np.array([[2.0 * 1.0, 6.0 * 3.0]]), np.array([1.0, 3.0]),
                   (unit,))
    omega = np.array([[1.0, 0.99]])
    assert w.frequency(omega)[0] == pytest.approx((2 * 1.0 + 18 * 0.99) / 20, abs=1e-15)
    unit.status[0, 1] = 0.0  # the heavy unit trips: the light one alone
    assert w.frequency(omega)[0] == pytest.approx(1.0, abs=1e-15)
    no_inertia = CoiWeights(np.array([0, 1]), np.zeros((1, 2)), np.array([1.0, 3.0]),
                            (_Unit(np.ones((1, 2))),))  # ratings weigh instead
    assert no_inertia.frequency(omega)[0] == pytest.approx((1.0 + 3 * 0.99) / 4, abs=1e-15)


def test_coi_weights_of_converters_and_machines():
    case = load_case("wscc9")
    gsc = simulate(Scenario(case, _gsc(B=2, m22=np.array([[2.0], [8.0]])), B=2,
                            integrator=SHORT, events=(LoadStep(1.0, 5, 0.5, 0.5),)),
                   record=False)
    w = coi_weights(gsc.system)
    s_n = np.array([g.mbase for g in case.generators]) / case.base_mva
    np.testing.assert_array_equal(w.inertia, np.array([[1.0], [4.0]]) * s_n)  # H = M22 / 2
    # final_frequency is the CoI of the final internal omega with these weights
    z = gsc.integration.z
    omega = z[:, w.omega_cols]
    expected = (w.inertia * omega).sum(axis=1) / w.inertia.sum(axis=1)
    np.testing.assert_allclose(gsc.metrics["final_frequency"], expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(gsc.coi["final_hz"], case.f_hz * gsc.series["omega_coi"][:, -1])
    sm = simulate(Scenario(case, None, integrator=SHORT, machines=MachineSpec("classical"),
                           events=(LoadStep(1.0, 5, 0.5, 0.5),)), record=False)
    wm = coi_weights(sm.system)
    h = np.array([m.p["H"][0] for m in wm.units]).ravel()
    np.testing.assert_allclose(wm.inertia[0], h * wm.rating)
    assert wm.inertia[0].min() > 0


def test_windowed_rocof_on_a_ramp():
    t = np.linspace(0.0, 4.0, 401)
    f = np.where(t < 1.0, 50.0, 50.0 - 2.0 * (t - 1.0))  # 2 Hz/s from t = 1 s for 2 s
    f = np.where(t > 3.0, 46.0, f)[None, :]
    rate, end = windowed_rocof(t, f, 0.5, t_from=1.0)
    assert rate[0] == pytest.approx(2.0, rel=1e-12)
    assert 1.5 - 1e-9 <= end[0] <= 3.0 + 1e-9
    short = np.where(t < 1.0, 50.0, np.maximum(50.0 - 2.0 * (t - 1.0), 49.4))[None, :]
    rate, _ = windowed_rocof(t, short, 0.5, t_from=1.0)  # 0.6 Hz over 0.3 s, seen over 0.5 s
    assert rate[0] == pytest.approx(0.6 / 0.5, rel=1e-9)
    assert instant_rocof(t, short, 1.0)[0] == pytest.approx(2.0, rel=1e-9)
    # an event row (same time twice) is read right-continuously and does not divide by zero
    te = np.insert(t, 100, 1.0)
    fe = np.insert(short, 100, 50.0, axis=1)
    assert windowed_rocof(te, fe, 0.5, 1.0)[0][0] == pytest.approx(1.2, rel=1e-9)


def test_coi_summary_nadir_final_and_times():
    t = np.linspace(0.0, 5.0, 501)
    omega = (1.0 - 0.01 * np.sin(np.pi * np.clip(t - 1.0, 0.0, 1.0)) * (t < 2.0))[None, :]
    out = coi_summary(t, omega, 50.0, 1.0, 0.5)
    assert out["nadir_hz"][0] == pytest.approx(49.5, abs=1e-12)
    assert out["nadir_time_s"][0] == pytest.approx(1.5, abs=1e-12)
    assert out["final_hz"][0] == pytest.approx(50.0, abs=1e-12)
    # steepest 0.5 s window: from the start of the dip to its bottom, 0.5 Hz / 0.5 s
    assert out["rocof_hz_s"][0] == pytest.approx(1.0, abs=1e-9)


def test_grid_code_band_check_and_defaults():
    code = GridCode()
    assert code.frequency_band(50.0) == (48.0, 52.0)
    assert code.frequency_band(60.0) == pytest.approx((57.6, 62.4))
    assert code.voltage_band_pu() == pytest.approx((200 / 220, 245 / 220))
    r = band_check(np.array([47.5, 49.0]), np.array([1.2, 1.3]), np.array([50.1, 52.5]),
                   np.array([2.0, 2.5]), (48.0, 52.0))
    assert r["ok"].tolist() == [False, False]
    assert r["worst"].tolist() == [47.5, 52.5] and r["time"].tolist() == [1.2, 2.5]
    with pytest.raises(GridCodeError, match="frequency_hz"):
        GridCode(frequency_hz=(52.0, 48.0))
    with pytest.raises(GridCodeError, match="rocof_window_s"):
        GridCode(rocof_window_s=0.0)


def test_voltage_extremes_worst_value_time_and_bus():
    case = load_case("wscc9")
    run = simulate(Scenario(case, _gsc(), integrator=SHORT), record=False)  # no event: t_d 0
    lay = run.system.layout
    gen_pos = np.array([case.bus_index(b) for b in (1, 2, 3)])
    obs = MetricsAccumulator(lay, gen_pos, run.system.omega_b, case.f_hz, t_d=1.0)
    z = np.tile(run.integration.z, (2, 1))
    obs.start(0.0, z, np.zeros(2))
    alive = np.ones(2, dtype=bool)
    for t in np.arange(0.5, 3.01, 0.5):
        z1 = z.copy()
        if t == 2.0:  # bus 5 sags to 0.85 pu in realisation 1; a sag before t_d is ignored
            z1[1, lay.v_col(np.array([case.bus_index(5)]))] = 0.85
        if t == 0.5:
            z1[:, lay.v_col(np.array([case.bus_index(7)]))] = 0.5
        if t == 2.5:  # a swell at bus 8 in realisation 0
            z1[0, lay.v_col(np.array([case.bus_index(8)]))] = 1.2
        obs.step(t - 0.5, t, z, z1, np.zeros(2), alive)
    assert obs.v_min[1] == 0.85 and obs.v_min_t[1] == 2.0
    assert case.buses[obs.v_min_bus[1]].number == 5
    assert obs.v_max[0] == 1.2 and obs.v_max_t[0] == 2.5
    assert case.buses[obs.v_max_bus[0]].number == 8
    assert obs.v_min[0] > 0.9 and obs.v_min_t[0] == 1.0  # first post-t_d point
    gc = grid_code_results(GridCode(), case.f_hz, run.coi, obs,
                           np.array([b.base_kv for b in case.buses]), np.array(case.bus_numbers))
    v = gc["voltage"]
    assert v["ok"].tolist() == [False, False]
    assert v["bus"].tolist() == [8, 5] and v["time_s"].tolist() == [2.5, 2.0]
    assert v["worst_kv"][1] == pytest.approx(0.85 * 230.0)


def test_run_grid_code_keys_rocof_over_the_window():
    run = simulate(Scenario(load_case("wscc9"), _gsc("dvsm"), integrator=SHORT,
                            events=(LoadStep(1.0, 5, 0.5, 0.5),)), record=False)
    gc = run.grid_code
    # the windowed RoCoF is far below the steepest step (the old instantaneous measure)
    assert run.coi["rocof_hz_s"][0] < 0.1 * run.coi["rocof_instant_hz_s"][0]
    assert gc["rocof"]["ok"][0] == (run.coi["rocof_hz_s"][0] <= 1.0)
    assert gc["frequency"]["worst_hz"][0] == run.coi["nadir_hz"][0]
    v = gc["voltage"]
    assert v["worst_kv"][0] == pytest.approx(v["worst_pu"][0] * 230.0)
    assert v["worst_pu"][0] == pytest.approx(run.metrics["min_voltage"][0], abs=1e-15)
    table = run.table()
    assert table["coi_rocof_hz_s"][0] == run.coi["rocof_hz_s"][0]
    assert table["coi_nadir_hz"][0] == run.coi["nadir_hz"][0]


def test_power_balance_load_step():
    run = simulate(Scenario(load_case("wscc9"), _gsc(), integrator=SHORT,
                            events=(LoadStep(1.0, 5, 0.5, 0.5),)), record=False)
    pb = {k: v[0] for k, v in run.power_balance.items()}
    assert pb["lost_infeed_mw"] == 0.0
    assert pb["load_change_mw"] == pytest.approx(50.0, abs=1e-9)  # constant-power load
    assert pb["loss_change_mw"] > 0  # more flow, more loss
    assert pb["generation_change_mw"] == pytest.approx(50.0 + pb["loss_change_mw"], rel=1e-9)
    assert pb["ok"] and pb["residual_pct"] < 1e-6


def test_power_balance_generator_trip_and_a_wrong_lost_infeed_fails():
    case = load_case("wscc9")
    scenario = Scenario(case, None, integrator=SHORT, machines=MachineSpec("classical"),
                        events=(GeneratorTrip(1.0, 3),))
    run = simulate(scenario, record=False)
    pb = {k: v[0] for k, v in run.power_balance.items()}
    p3 = run.power_flow.gen_p[[g.bus for g in case.generators].index(3)] * case.base_mva
    assert pb["lost_infeed_mw"] == pytest.approx(p3, rel=1e-12) and p3 > 50
    assert pb["generation_change_mw"] == pytest.approx(p3 + pb["loss_change_mw"], rel=1e-8)
    assert pb["load_change_mw"] == pytest.approx(0.0, abs=1e-8)
    assert pb["ok"]
    # the same end state against a start that misstates the tripped unit's output: fails
    wrong = PowerBalance(run.system, run.power_flow.gen_p * 0.5)
    models = [m for m in run.system.models if hasattr(m, "status")]
    saved = [m.status.copy() for m in models]
    for m in models:  # back to the pre-trip state for the start point
        m.status[:] = 1.0
    wrong.start(0.0, np.concatenate([run.system.x0, run.system.y0], axis=1), None)
    for m, st in zip(models, saved, strict=True):
        m.status[:] = st
    bad = wrong.result(run.integration.z, case.base_mva)
    assert not bad["ok"][0] and bad["residual_pct"][0] > 10


def test_bus_area_read_validated_and_representative_buses():
    ieee39 = load_case("tests/data/ieee39.raw")
    areas = {b.area for b in ieee39.buses}
    assert areas == {1, 2}
    reps = representative_buses(ieee39)
    assert len(reps) == 2
    for area, bus in zip(sorted(areas), reps, strict=True):
        in_area = [b for b in ieee39.buses if b.area == area]
        top = max(b.base_kv for b in in_area)
        chosen = ieee39.buses[ieee39.bus_index(bus)]
        assert chosen.area == area and chosen.base_kv == top
    assert {b.area for b in load_case("tests/data/wscc9_matpower.m").buses} == {1}
    assert representative_buses(load_case("wscc9")) == [4]  # 230 kV, no area: lowest number
    with pytest.raises(CaseError, match="area"):
        Case("x", 100.0, 60.0, (Bus(1, "slack", 230.0, area=-1),), (), (), (), ())


def test_raw_negative_area_is_an_error(tmp_path):
    text = Path("tests/data/wscc9_v33.raw").read_text().splitlines()
    for i, line in enumerate(text):
        if line.strip().startswith("1,") or line.strip().startswith("1 ,"):
            fields = line.split(",")
            fields[4] = " -3"
            text[i] = ",".join(fields)
            break
    path = tmp_path / "bad.raw"
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(CaseError, match="AREA"):
        load_case(str(path))


def test_static_generators_are_not_units_and_no_inertia_weighs_zero():
    from simcore.build import build_system
    from simcore.powerflow import solve_power_flow

    case = load_case("wscc9")
    m = get_gsc_preset("vsm").matrices()
    mats = {k: np.tile(v, (1, 2, 1, 1)) for k, v in m.items()}
    mats["M"][0, 1, 1, 1] = 0.0  # the second converter has no inertia
    system = build_system(case, GSCSpec(mats["M"], mats["D"], mats["K"]), B=1,
                          pf=solve_power_flow(case), static_generators=(2,))
    w = coi_weights(system)
    assert w.n == 2  # the static generator at bus 3 has no frequency
    weights = w.weights()[0]
    assert weights[1] == 0.0 and weights[0] == pytest.approx(10.0 / 2 * w.rating[0])
    omega = np.array([[1.01, 0.5]])
    assert w.frequency(omega)[0] == pytest.approx(1.01, abs=1e-15)
