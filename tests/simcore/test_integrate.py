"""simcore.integrate through simcore.run: equilibrium, analytic steady states, both orderings,
batch independence and failure masking, convergence order, adaptive steps, events."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.build import GSCSpec, build_system
from simcore.cases import load_case
from simcore.events import BranchOutage, DeviceTrip, EventError, LoadStep
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import (
    FAIL_ECEIL,
    FAIL_NEWTON,
    FAIL_VFLOOR,
    IntegratorOptions,
    TrapezoidIntegrator,
)
from simcore.network import branch_admittances, build_network, injections
from simcore.run import Scenario, simulate

S_N = np.array([247.5, 192.0, 128.0])  # WSCC 9-bus generator ratings (MVA)
S_B = 100.0


@pytest.fixture(scope="module")
def lossless(case):
    return case.lossless()


def preset(name: str) -> dict[str, np.ndarray]:
    return get_gsc_preset(name).matrices()


def fast_vsm() -> dict[str, np.ndarray]:
    """The VSM preset with ``M22 = 2`` (slowest mode about -5 1/s): settles within seconds."""
    mats = preset("vsm")
    mats["M"][1, 1] = 2.0
    return mats


def per_device(mats: dict[str, np.ndarray], B: int, n: int = 3) -> dict[str, np.ndarray]:
    return {k: np.broadcast_to(v, (B, n, 2, 2)).copy() for k, v in mats.items()}


def final_states(result):
    """``(x, y)`` of the final point and the GSC model."""
    nx = result.system.layout.nx
    z = result.integration.z
    return z[:, :nx], z[:, nx:], result.system.model("gsc")


def gsc_law_residuals(result) -> tuple[np.ndarray, np.ndarray]:
    """``K11 (l - l_o) - sigma_1`` and ``D22 (omega - 1) - sigma_2`` at the final point,
    ``(B, n)``, with ``sigma`` ordered per ``dual``."""
    x, y, gsc = final_states(result)
    ctx = result.system.context(x, y, np.arange(result.system.B))
    s = gsc.internal_power(ctx)
    sp = gsc.setpoints
    dp, dq = sp["p_o"] - s.real, sp["q_o"] - s.imag
    dual = gsc.params.dual
    sigma1 = np.where(dual, dp, dq)
    sigma2 = np.where(dual, dq, dp)
    l, omega = x[:, gsc.x_idx[:, 0]], x[:, gsc.x_idx[:, 3]]
    K11, D22 = gsc.params.K[..., 0, 0], gsc.params.D[..., 1, 1]
    return K11 * (l - sp["l_o"]) - sigma1, D22 * (omega - 1.0) - sigma2


# ------------------------------------------------------------------ equilibrium
def test_vsm_initial_point_is_an_equilibrium(case):
    r = simulate(Scenario(case, GSCSpec(**preset("vsm")), integrator=IntegratorOptions(t_end=5.0)))
    vals = r.trajectory.values
    assert r.trajectory.t[-1] == pytest.approx(5.0)
    assert np.max(np.abs(vals - vals[:, :1])) < 1e-9


def test_random_couplings_initial_point_is_an_equilibrium(case):
    """Full ``M`` (one realisation singular), ``D`` and ``K`` with every coupling, both
    orderings: the power-flow point stays put for 5 s."""
    rng = np.random.default_rng(7)
    B = 4
    A = rng.normal(size=(B, 3, 2, 2))
    M = A @ np.swapaxes(A, -1, -2)
    M[0, :, 0, :] = 0.0
    M[0, :, :, 0] = 0.0
    D = 0.3 * rng.normal(size=(B, 3, 2, 2)) + np.diag([1.0, 10.0])
    K = 0.3 * rng.normal(size=(B, 3, 2, 2)) + np.diag([10.0, 0.5])
    dual = np.zeros((B, 3), dtype=bool)
    dual[3, 1] = True  # one dual device
    assert np.all(K[..., 0, 1] != 0) and np.all(D[..., 1, 0] != 0) and np.all(M[1:, :, 0, 1] != 0)
    r = simulate(
        Scenario(
            case, GSCSpec(M=M, D=D, K=K, dual=dual), B=B, integrator=IntegratorOptions(t_end=5.0)
        )
    )
    assert not r.integration.failed.any()
    vals = r.trajectory.values
    dev = np.max(np.abs(vals - vals[:, :1]), axis=(1, 2))
    assert np.all(dev < 1e-9), dev


# ------------------------------------------------------------------ analytic steady states
@pytest.mark.parametrize("q", [0.0, 0.5])
def test_common_frequency_without_angle_stiffness_matches_droop_sharing(lossless, q):
    """Lossless grid, K22 = 0: every converter settles at ``1 - dP / sum(D22 S_n / S_b)``."""
    B = 3
    mats = per_device(fast_vsm(), B)
    D22 = np.array([[10.0, 20.0, 40.0], [20.0, 20.0, 20.0], [40.0, 15.0, 25.0]])
    mats["D"][..., 1, 1] = D22
    dP = 0.5
    r = simulate(
        Scenario(
            lossless,
            GSCSpec(**mats),
            B=B,
            events=(LoadStep(1.0, 5, dP, q),),
            integrator=IntegratorOptions(t_end=6.0),
        ),
        record=False,
    )
    assert not r.integration.failed.any()
    x, y, gsc = final_states(r)
    omega = x[:, gsc.x_idx[:, 3]]
    expected = 1.0 - dP / np.sum(D22 * S_N / S_B, axis=1)
    np.testing.assert_allclose(omega, np.broadcast_to(expected[:, None], (B, 3)), rtol=0, atol=1e-8)
    # the converters pick up exactly the step (lossless network and filter)
    s = gsc.internal_power(r.system.context(x, y, np.arange(B)))
    picked = np.sum((s.real - gsc.setpoints["p_o"]) * gsc.scale, axis=1)
    np.testing.assert_allclose(picked, dP, atol=1e-8)


def test_integral_frequency_control_restores_nominal_frequency(lossless):
    mats = preset("vsm_extended")
    assert mats["K"][1, 1] > 0
    r = simulate(
        Scenario(
            lossless,
            GSCSpec(**mats),
            B=2,
            events=(LoadStep(1.0, 5, 0.5, 0.0, sign=np.array([1.0, -1.0])),),
            integrator=IntegratorOptions(t_end=12.0),
        ),
        record=False,
    )
    assert not r.integration.failed.any()
    x, _, gsc = final_states(r)
    assert np.max(np.abs(x[:, gsc.x_idx[:, 3]] - 1.0)) < 1e-6


# ------------------------------------------------------------------ both orderings
def test_vsm_law_holds_at_steady_state(case):
    """VSM, K12 = K21 = K22 = 0, D12 = D21 = 0 (M coupled in one realisation):
    ``K11 (ln e - ln e_o) = q_o - q`` and ``D22 (omega - 1) = p_o - p``."""
    M = np.array([[[0.0, 0.0], [0.0, 2.0]], [[0.05, 0.02], [0.02, 2.0]]])[:, None]
    D = np.array([np.diag([1.0, 20.0]), np.diag([0.5, 30.0])])[:, None]
    K = np.array([np.diag([20.0, 0.0]), np.diag([10.0, 0.0])])[:, None]
    r = simulate(
        Scenario(
            case,
            GSCSpec(M=M, D=D, K=K),
            B=2,
            events=(LoadStep(1.0, 5, 0.5, 0.1, sign=np.array([1.0, -1.0])),),
            integrator=IntegratorOptions(t_end=7.0),
        ),
        record=False,
    )
    assert not r.integration.failed.any()
    r1, r2 = gsc_law_residuals(r)
    assert np.max(np.abs(r1)) < 1e-8 and np.max(np.abs(r2)) < 1e-8, (r1, r2)
    # the law is not trivially satisfied: the mismatches are far from zero
    x, _, gsc = final_states(r)
    assert np.min(np.abs(x[:, gsc.x_idx[:, 3]] - 1.0)) > 1e-3


def test_dual_law_holds_at_steady_state(case):
    """dVSM with K22 = 0 (and K12 = K21 = D12 = D21 = 0): ``K11 (ln e - ln e_o) = p_o - p``,
    ``D22 (omega - 1) = q_o - q``.

    The dual without angle stiffness is only stable with a large voltage stiffness K11 (a
    search over M11, M22, D11, D22, K11 found about 2 % linearly stable). The point below settles
    after +-0.2 pu steps; with -0.5 pu every K22 = 0 dual point tried loses synchronism."""
    mats = {"M": np.diag([0.6, 0.4]), "D": np.diag([30.0, 3.5]), "K": np.diag([500.0, 0.0])}
    r = simulate(
        Scenario(
            case,
            GSCSpec(**mats, dual=True),
            B=2,
            events=(LoadStep(1.0, 5, 0.2, 0.0, sign=np.array([1.0, -1.0])),),
            integrator=IntegratorOptions(t_end=6.0),
        ),
        record=False,
    )
    assert not r.integration.failed.any()
    assert np.all(r.small_signal.max_real < 0)
    r1, r2 = gsc_law_residuals(r)
    assert np.max(np.abs(r1)) < 1e-8 and np.max(np.abs(r2)) < 1e-8, (r1, r2)
    x, _, gsc = final_states(r)
    sigma1 = 500.0 * np.abs(x[:, gsc.x_idx[:, 0]] - gsc.setpoints["l_o"])
    assert np.all(sigma1.max(axis=1) > 1e-3)  # the law is not trivially satisfied


# ------------------------------------------------------------------ batch independence
def _batch_parameters():
    """Seven realisations: six different (diagonal/coupled/singular/non-singular M, with and
    without K22, one dual) and, at position 3, negative damping that diverges."""
    rng = np.random.default_rng(3)
    base = per_device(preset("vsm"), 7)
    f = 10 ** rng.uniform(-0.3, 0.3, size=(7, 3, 2, 2))
    off = 1.0 - np.eye(2)
    M = base["M"] * f
    D = base["D"] * f + 0.05 * rng.normal(size=(7, 3, 2, 2)) * off
    K = base["K"] * f + 0.05 * rng.normal(size=(7, 3, 2, 2)) * off
    K[[1, 4, 5], :, 0, 1] = 0.0  # no angle stiffness in 1, 4 and 5
    K[[0, 2], :, 1, 1] = 0.1
    M[2, :, 0, 0] = 0.05  # non-singular M
    M[4, :, 0, 1] = M[4, :, 1, 0] = 0.01
    M[4, :, 0, 0] = 0.02  # coupled M
    dual = np.zeros((7, 3), dtype=bool)
    dual[6] = True
    M[6], D[6], K[6] = np.diag([0.6, 0.4]), np.diag([30.0, 3.5]), np.diag([500.0, 0.0])
    D[3, :, 1, 1] = -60.0  # diverges
    sign = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 0.4])
    return M, D, K, dual, sign


def _batch_scenario(case, M, D, K, dual, sign, backend="auto"):
    return Scenario(
        case,
        GSCSpec(M=M, D=D, K=K, dual=dual),
        B=len(sign),
        events=(LoadStep(1.0, 5, 0.5, 0.2, sign=sign),),
        integrator=IntegratorOptions(t_end=4.0, backend=backend),
    )


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
def test_batch_matches_single_runs_and_masks_a_diverging_realisation(case, backend):
    M, D, K, dual, sign = _batch_parameters()
    if backend == "compiled":  # the kernel needs a diagonal M
        M[4, :, 0, 1] = M[4, :, 1, 0] = 0.0
    batch = simulate(_batch_scenario(case, M, D, K, dual, sign, backend), record=False)
    tab = batch.table()
    bad = 3
    assert batch.integration.failed[bad]
    assert batch.integration.reason[bad] != ""
    assert tab.loc[bad, "failure_reason"] == batch.integration.reason[bad]
    assert not tab.loc[bad, "stable"] and not tab.loc[bad, "sim_ok"]
    assert np.isnan(tab.loc[bad, "mu_ts"])
    good = [b for b in range(len(sign)) if b != bad]
    assert not batch.integration.failed[good].any()
    num = [c for c in tab.columns if tab[c].dtype.kind == "f"]
    other = [c for c in tab.columns if c not in num]
    for b in good:
        sl = slice(b, b + 1)
        single = simulate(
            _batch_scenario(case, M[sl], D[sl], K[sl], dual[sl], sign[sl], backend),
            record=False,
        )
        row = single.table().loc[0]
        for c in other:
            assert tab.loc[b, c] == row[c], (b, c)
        np.testing.assert_allclose(
            tab.loc[b, num].to_numpy(float),
            row[num].to_numpy(float),
            rtol=1e-10,
            atol=1e-14,
            err_msg=f"realisation {b}",
        )
        z_b, z_1 = batch.integration.z[b], single.integration.z[0]
        assert np.all(np.abs(z_b - z_1) <= 1e-10 * np.maximum(1.0, np.abs(z_1))), b


def test_single_realisation_failing_before_the_settling_window(case):
    """Regression: every realisation failed before the criteria window opened (simulate()
    used to raise ValueError from SettlingWindow.deviations)."""
    r = simulate(
        Scenario(
            case,
            GSCSpec(**preset("vsm")),
            events=(LoadStep(1.0, 5, 10.0, 0.0),),
            integrator=IntegratorOptions(t_end=4.0),
        ),
        record=False,
    )
    assert r.integration.failed[0] and r.integration.fail_time[0] < 3.0
    assert r.integration.reason[0] in (FAIL_VFLOOR, FAIL_NEWTON)
    assert not r.verdict.stable[0] and not r.verdict.cf_settled[0]
    assert r.verdict.failure_reason[0] == r.integration.reason[0]
    assert np.isnan(r.mu["total"]["ts"][0])


# ------------------------------------------------------------------ order and adaptive steps
T_EVENT = 1.36  # a multiple of every fixed step below, not of the adaptive initial step
ORDER_STEPS = (0.02, 0.01, 0.005)


def _order_scenario(case, **opts):
    return Scenario(
        case,
        GSCSpec(**fast_vsm()),
        events=(LoadStep(T_EVENT, 5, 0.5, 0.0),),
        integrator=IntegratorOptions(t_end=6.0, **opts),
    )


@pytest.fixture(scope="module")
def fixed_step_mu(case):
    return {
        h: simulate(_order_scenario(case, dt=h), record=False).mu["total"]["ts"][0]
        for h in ORDER_STEPS
    }


def test_trapezoidal_rule_is_second_order_in_mu(fixed_step_mu):
    """Smooth case (M22 = 2) that has settled by t_end. With an unsettled end (the VSM preset
    at 6 s) the ratio drifts towards 2: the final values ``omega_f, rho_f`` are the last
    interval's, i.e. at ``t_end - h/2``, which adds an O(h) term while ``omega' != 0``."""
    a, b, c = (fixed_step_mu[h] for h in ORDER_STEPS)
    ratio = (a - b) / (b - c)
    assert 3.0 < ratio < 5.0, ratio


def test_adaptive_steps_land_on_the_event_and_match_fixed_steps(case, fixed_step_mu):
    r = simulate(_order_scenario(case, dt=0.01, adaptive=True, rtol=1e-4))
    t = r.trajectory.t
    assert not r.integration.failed[0]
    assert np.sum(np.abs(t - T_EVENT) < 1e-12) == 2  # before and after the jump
    assert t[-1] == pytest.approx(6.0, abs=1e-12)
    h = np.diff(t)
    assert np.all(h >= 0)
    h = h[h > 0]
    assert h.max() / h.min() > 2.0  # the step did adapt
    assert r.integration.stats.steps < 6.0 / ORDER_STEPS[-1]
    ref = fixed_step_mu[ORDER_STEPS[-1]]
    assert abs(r.mu["total"]["ts"][0] / ref - 1.0) < 1e-3


# ------------------------------------------------------------------ events
def _bus_state(result, z):
    lay = result.system.layout
    idx = np.arange(lay.n_bus)
    return z[..., lay.v_col(idx)], z[..., lay.theta_col(idx)]


def test_branch_outage_removes_the_branch_flow(case):
    br = 5
    assert (case.branches[br].from_bus, case.branches[br].to_bus) == (5, 7)
    mats = fast_vsm()
    r = simulate(
        Scenario(
            case,
            GSCSpec(**mats),
            events=(BranchOutage(1.0, br),),
            integrator=IntegratorOptions(t_end=3.0),
        )
    )
    assert not r.integration.failed[0]
    sys_ = r.system
    assert not sys_.branch_status[br] and sys_.branch_status.sum() == len(case.branches) - 1
    np.testing.assert_array_equal(sys_.network.Y, build_network(case.without_branch(br)).dense())
    nx = sys_.layout.nx
    z = r.integration.z
    v, th = _bus_state(r, z)
    V = v * np.exp(1j * th)
    f, t, yff, yft, _, _ = branch_admittances(case, in_service=sys_.branch_status)
    flow = V[:, f] * np.conj(yff * V[:, f] + yft * V[:, t])
    assert np.abs(flow[0, br]) == 0.0
    # the final point balances with an independently built post-outage network ...
    after = build_system(case.without_branch(br), GSCSpec(**mats), pf=r.power_flow)
    _, g = after.residual(z[:, :nx], z[:, nx:], np.arange(1))
    assert np.max(np.abs(g)) < 1e-9
    # ... and not with the intact one, where the branch carried power before the event
    intact = build_system(case, GSCSpec(**mats), pf=r.power_flow)
    _, g = intact.residual(z[:, :nx], z[:, nx:], np.arange(1))
    assert np.max(np.abs(g)) > 0.1
    z0 = np.concatenate([intact.x0, intact.y0], axis=1)
    v0, th0 = _bus_state(r, z0)
    V0 = v0 * np.exp(1j * th0)
    f, t, yff, yft, _, _ = branch_admittances(case)
    assert np.abs(V0[0, f[br]] * np.conj(yff[br] * V0[0, f[br]] + yft[br] * V0[0, t[br]])) > 0.5


def test_device_trip_zeroes_the_converter_injection(case):
    dev, t_trip = 2, 1.0
    r = simulate(
        Scenario(
            case,
            GSCSpec(**fast_vsm()),
            events=(DeviceTrip(t_trip, dev),),
            integrator=IntegratorOptions(t_end=3.0),
        )
    )
    assert not r.integration.failed[0]
    gsc = r.system.model("gsc")
    bus = r.gen_buses[dev]
    assert bus == 3 and not any(ld.bus == bus for ld in case.loads)
    assert gsc.status[0, dev] == 0.0 and np.all(gsc.status[0, :dev] == 1.0)
    x, y, _ = final_states(r)
    s = gsc.internal_power(r.system.context(x, y, np.arange(1)))
    assert s[0, dev] == 0 and np.all(np.abs(s[0, :dev]) > 0.1)
    # nothing flows from the converter's bus into the network after the trip (every row)
    tr = r.trajectory
    k = case.bus_index(bus)
    vall = np.stack([tr.column(f"v_{b.number}")[0] for b in case.buses], -1)
    thall = np.stack([tr.column(f"theta_{b.number}")[0] for b in case.buses], -1)
    inj = injections(r.system.network.network, vall, thall)[:, k]
    first_after = np.nonzero(tr.t >= t_trip)[0][1]  # the post-jump row at the event
    assert np.max(np.abs(inj[first_after:])) < 1e-9
    assert np.abs(inj[0].real - 0.85) < 1e-6  # it generated 0.85 pu before
    # the tripped converter leaves the metric
    per_bus = r.mu["per_bus"]["ts"][0]
    assert r.mu["total"]["ts"][0] == pytest.approx(
        per_bus[:dev].sum() + per_bus[dev + 1 :].sum(), rel=1e-14
    )


@pytest.mark.parametrize(
    "event, field",
    [
        (BranchOutage(0.1, 9), "branch"),
        (BranchOutage(0.1, -1), "branch"),
        (DeviceTrip(0.1, 3), "device"),
        (DeviceTrip(0.1, -1), "device"),
    ],
)
def test_invalid_event_targets_raise(case, event, field):
    with pytest.raises(EventError, match=field):
        simulate(
            Scenario(
                case,
                GSCSpec(**preset("vsm")),
                events=(event,),
                integrator=IntegratorOptions(t_end=0.2),
            ),
            record=False,
        )


@pytest.mark.parametrize("time", [0.0, -0.5, 0.2, 0.7])
def test_event_time_outside_the_run_raises(case, time):
    with pytest.raises(EventError, match="time"):
        simulate(
            Scenario(
                case,
                GSCSpec(**preset("vsm")),
                events=(LoadStep(time, 5, 0.1, 0.0),),
                integrator=IntegratorOptions(t_end=0.2),
            ),
            record=False,
        )


# ------------------------------------------------------------------ failure masking
def test_huge_load_step_fails_while_the_normal_realisation_is_stable(case):
    r = simulate(
        Scenario(
            case,
            GSCSpec(**fast_vsm()),
            B=2,
            events=(LoadStep(1.0, 5, 0.5, 0.0, sign=np.array([20.0, 1.0])),),
            integrator=IntegratorOptions(t_end=7.0),
        ),
        record=False,
    )
    integ, v = r.integration, r.verdict
    assert list(integ.failed) == [True, False]
    assert integ.reason[0] in (FAIL_VFLOOR, FAIL_NEWTON)
    assert integ.reason[1] == ""
    assert 1.0 <= integ.fail_time[0] <= 7.0 and np.isnan(integ.fail_time[1])
    assert v.failure_reason[0] == integ.reason[0]
    assert not v.stable[0] and not v.sim_ok[0]
    assert v.stable[1] and v.failure_reason[1] == ""
    assert np.isnan(r.mu["total"]["ts"][0]) and np.isfinite(r.mu["total"]["ts"][1])


@pytest.mark.parametrize(
    "p, q, sign, opts, reason",
    [
        (1.0, 0.5, 1.0, {"v_floor": 0.9}, FAIL_VFLOOR),
        (0.0, 1.0, -1.0, {"e_ceiling": 1.05}, FAIL_ECEIL),
    ],
)
def test_bounds_fail_with_their_reason(case, p, q, sign, opts, reason):
    r = simulate(
        Scenario(
            case,
            GSCSpec(**fast_vsm()),
            B=2,
            events=(LoadStep(0.5, 5, p, q, sign=np.array([sign, 0.0])),),
            integrator=IntegratorOptions(t_end=2.0, **opts),
        ),
        record=False,
    )
    assert list(r.integration.reason) == [reason, ""]
    assert list(r.integration.failed) == [True, False]
    assert r.verdict.failure_reason[0] == reason


def test_load_step_size_per_realisation_and_chosen_recording():
    """Size and sign of the step may differ per realisation; only chosen variables recorded."""
    mats = get_gsc_preset("vsm").matrices()
    case = load_case("wscc9").lossless()
    p = np.array([0.2, 0.4])
    step = LoadStep(0.5, 5, p=p, q=0.0, sign=np.array([1.0, -1.0]))
    sc = Scenario(case, GSCSpec(mats["M"], mats["D"], mats["K"]), B=2, events=(step,),
                  integrator=IntegratorOptions(t_end=12.0))
    r = simulate(sc, record=["gsc_1.omega", "v_5"])
    assert r.trajectory.names == ["gsc_1.omega", "v_5"]
    assert r.trajectory.values.shape[2] == 2
    d_total = sum(20.0 * mb / 100.0 for mb in (247.5, 192.0, 128.0))
    expected = 1.0 - np.array([0.2, -0.4]) / d_total
    np.testing.assert_allclose(r.trajectory.column("gsc_1.omega")[:, -1], expected, atol=1e-8)
    with pytest.raises(ValueError, match="record"):
        simulate(sc, record=["no_such_variable"])
    bad = Scenario(case, GSCSpec(mats["M"], mats["D"], mats["K"]), B=2,
                   events=(LoadStep(0.5, 5, p=np.ones(3), q=0.0),),
                   integrator=IntegratorOptions(t_end=1.0))
    with pytest.raises(EventError, match="p"):
        simulate(bad, record=False)


@pytest.mark.parametrize("backend", ["compiled", "numpy"])
@pytest.mark.parametrize("max_refresh", [1, 3])
def test_newton_gives_up_after_max_refresh_fresh_matrices(case, max_refresh, backend):
    """A hopeless guess (voltages near collapse, scrambled angles) for realisation 0 fails
    after ``max_refresh`` matrices refreshed in the step; realisation 1 (the equilibrium)
    converges. Without the cap the same guess wanders until ``max_newton``."""
    system = build_system(case, GSCSpec(**preset("vsm")), B=2)
    z = np.concatenate([system.x0, system.y0], axis=1)
    guess = z.copy()
    lay = system.layout
    guess[0, lay.v_col(np.arange(lay.n_bus))] = 0.05
    guess[0, lay.theta_col(np.arange(lay.n_bus))] += np.random.default_rng(0).uniform(-3, 3, 9)

    def solve(**opts):
        integ = TrapezoidIntegrator(system, IntegratorOptions(backend=backend, **opts))
        nx = integ.nx
        _, _, ok = integ._newton(guess, z[:, :nx], np.zeros((2, nx)), 0.01, np.arange(2))
        return ok, integ.stats

    ok, stats = solve(max_refresh=max_refresh)
    assert list(ok) == [False, True]
    assert stats.jacobian_updates == 2 + max_refresh  # the two initial matrices, then the cap
    ok, stats = solve(max_refresh=100, max_newton=25)
    assert list(ok) == [False, True] and stats.newton_iterations > 25
