"""simcore.metrics: the streaming mu against the recorded trajectory, and against a closed form."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.build import GSCSpec
from simcore.events import DeviceTrip, LoadStep
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions
from simcore.metrics import MU_KEYS, MetricWeights, combine_mu, mu_from_trajectory
from simcore.run import Scenario, simulate
from simcore.units import omega_base

OMEGA_B = omega_base(60.0)


def _recorded_mu(r, weights):
    tr = r.trajectory
    v = np.stack([tr.column(f"v_{b}") for b in r.gen_buses], -1)
    th = np.stack([tr.column(f"theta_{b}") for b in r.gen_buses], -1)
    include = r.system.model("gsc").status > 0
    return mu_from_trajectory(
        tr.t, v, th, r.system.omega_b, r.scenario.t_disturbance, weights, include
    )


@pytest.mark.parametrize("scenario", ["step", "drift", "trip"])
def test_streaming_mu_equals_mu_from_the_trajectory(case, scenario):
    """``drift``: D22 = 0.5 settles far off nominal, so the angles drift by several turns and
    are wrapped by the integrator (the recorder unwraps them)."""
    mats = get_gsc_preset("vsm").matrices()
    mats["M"][1, 1] = 2.0
    D = np.broadcast_to(mats["D"], (2, 3, 2, 2)).copy()
    events = (LoadStep(1.0, 5, 0.5, 0.2, sign=np.array([1.0, -1.0])),)
    if scenario == "drift":
        D[1, :, 1, 1] = 0.5
    if scenario == "trip":
        events = (LoadStep(0.6, 5, 0.5, 0.2, sign=np.array([1.0, -1.0])), DeviceTrip(1.2, 1))
    weights = MetricWeights(t_omega=0.7, t_rho=1.3, s_omega=2.0, s_v=0.5)
    r = simulate(
        Scenario(
            case,
            GSCSpec(M=mats["M"], D=D, K=mats["K"]),
            B=2,
            events=events,
            integrator=IntegratorOptions(t_end=3.0),
            weights=weights,
        )
    )
    assert not r.integration.failed.any()
    if scenario == "drift":
        th = r.trajectory.column("theta_1")[1]
        assert abs(th[-1] - th[0]) > 6 * np.pi
    ref = _recorded_mu(r, weights)
    for part in ("per_bus", "total"):
        for key in MU_KEYS:
            np.testing.assert_allclose(
                r.mu[part][key], ref[part][key], rtol=1e-10, atol=0, err_msg=f"{part}.{key}"
            )
    assert np.all(r.mu["total"]["ts"] > 0)


def _synthetic(h: float, A: np.ndarray, beta: np.ndarray, tau: float, t_d: float, L: float):
    """Pre-disturbance ``v = 1, omega = 1`` on ``[0, t_d]``; at ``t_d`` the voltage jumps and
    then ``ln v = ln v_f + beta e^{-s/tau}``, ``omega = 1 + A e^{-s/tau}`` (``s = t - t_d``),
    recorded like the integrator does (the event as two rows with the same time)."""
    pre = np.arange(0.0, t_d + h / 2, h)
    post = t_d + np.arange(0.0, L + h / 2, h)
    t = np.concatenate([pre, post])
    s = np.concatenate([np.zeros_like(pre), post - t_d])[None, :, None]
    after = np.concatenate([np.zeros_like(pre), np.ones_like(post)])[None, :, None] > 0
    v_f = 0.98
    lnv = np.where(after, np.log(v_f) + beta[:, None, :] * np.exp(-s / tau), 0.0)
    theta = np.where(after, OMEGA_B * A[:, None, :] * tau * (1 - np.exp(-s / tau)), 0.0)
    return t, np.exp(lnv), theta


def test_mu_of_a_closed_form_trajectory_is_second_order():
    A = np.array([[0.01, -0.02], [0.005, 0.03]])
    beta = np.array([[-0.01, 0.02], [0.015, -0.005]])
    tau, t_d, L = 0.5, 1.0, 15.0  # e^{-L/tau}: the end has settled
    exact = {
        "t_omega": A**2 * tau / 2,
        "t_rho": beta**2 / (2 * tau),
        "s_omega": np.zeros_like(A),
        "s_v": np.full_like(A, (1.0 - 0.98) ** 2),
    }
    exact["ts"] = sum(exact[k] for k in ("t_omega", "t_rho", "s_omega", "s_v"))
    errors = []
    for h in (0.04, 0.02, 0.01):
        t, v, theta = _synthetic(h, A, beta, tau, t_d, L)
        mu = mu_from_trajectory(t, v, theta, OMEGA_B, t_d)
        for key in ("s_omega", "s_v"):
            np.testing.assert_allclose(mu["per_bus"][key], exact[key], rtol=1e-9, atol=1e-18)
        err = {k: np.max(np.abs(mu["per_bus"][k] / exact[k] - 1)) for k in ("t_omega", "t_rho")}
        np.testing.assert_allclose(mu["total"]["ts"], exact["ts"].sum(axis=1), rtol=20 * h**2)
        errors.append(err)
    for k in ("t_omega", "t_rho"):
        e = [err[k] for err in errors]
        assert e[0] < 0.1 * 0.04  # already small at h = 0.04
        assert 3.5 < e[0] / e[1] < 4.5 and 3.5 < e[1] / e[2] < 4.5, (k, e)


def test_weights_scale_the_terms_and_include_masks_buses():
    parts = {
        "int_rho": np.array([[1.0, 2.0]]),
        "int_omega": np.array([[3.0, 4.0]]),
        "d_omega": np.array([[0.5, -1.0]]),
        "d_v": np.array([[2.0, 0.1]]),
    }
    w = MetricWeights(t_omega=2.0, t_rho=3.0, s_omega=4.0, s_v=5.0)
    mu = combine_mu(parts, np.array([[True, False]]), w)
    assert mu["per_bus"]["ts"][0, 0] == pytest.approx(3 * 1 + 2 * 3 + 4 * 0.25 + 5 * 4)
    assert mu["total"]["ts"][0] == pytest.approx(mu["per_bus"]["ts"][0, 0])
    assert mu["total"]["s_v"][0] == pytest.approx(20.0)


@pytest.mark.parametrize("field", ["t_omega", "t_rho", "s_omega", "s_v"])
def test_negative_weight_is_rejected_naming_the_field(field):
    with pytest.raises(ValueError, match=f"weights.{field}"):
        MetricWeights(**{field: -1.0})
