"""simcore.smallsignal: a GSC against an infinite bus against its hand-derived polynomial and
its simulated response, the structural zero mode, participation, non-diagonal singular M."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment

from simcore.build import FilterSpec, GSCSpec, build_system
from simcore.case import Branch, Bus, Case, Generator
from simcore.cases import load_case
from simcore.events import LoadStep
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions
from simcore.powerflow import solve_power_flow
from simcore.run import Scenario, simulate
from simcore.smallsignal import analyse

X_LINE = 0.2  # pu on the 100 MVA system base
S_N = 200.0  # converter rating: the line reactance on the device base is X_LINE * 2
NO_CAP = FilterSpec(cf_uF=0.0)


def match_error(lam: np.ndarray, ref: np.ndarray) -> float:
    """Largest relative distance after a one-to-one pairing of two sets of eigenvalues."""
    assert lam.shape == ref.shape, (np.sort_complex(lam), np.sort_complex(ref))
    cost = np.abs(lam[:, None] - ref[None, :]) / np.maximum(np.abs(ref), 1e-12)[None, :]
    i, j = linear_sum_assignment(cost)
    return float(cost[i, j].max())


# ------------------------------------------------------------------ one GSC, infinite bus
@pytest.fixture(scope="module")
def smib():
    case = Case(
        "smib",
        100.0,
        60.0,
        buses=(Bus(1, "slack", 20.0, 1.0), Bus(2, "pv", 20.0, 1.02)),
        generators=(Generator(1, 0.0, 1.0, 500.0), Generator(2, 0.8, 1.02, S_N)),
        branches=(Branch(1, 2, 0.0, X_LINE),),
    )
    return case, solve_power_flow(case)


def smib_system(smib, M, D, K):
    case, pf = smib
    return build_system(case, GSCSpec(M=M, D=D, K=K, filter=NO_CAP), pf=pf, infinite_buses=(1,))


def hand_polynomial_roots(system, pf, M, D, K) -> np.ndarray:
    """Roots of ``det(s^2 M + s D + (K + Js) Omega)``, ``Omega = diag(1, Omega_b)``.

    Internal node ``E = e^l`` at angle ``d`` (relative to the infinite bus ``V``) behind
    ``X = x_f + x_line S_n / S_b`` (device base): ``p = E V sin d / X``,
    ``q = (E^2 - E V cos d) / X``, ``Js = [[dq/dl, dq/dd], [dp/dl, dp/dd]]`` (VSM ordering)."""
    gsc = system.model("gsc")
    E = np.exp(gsc.setpoints["l_o"][0])
    d = gsc.setpoints["delta_o"][0] - pf.theta[0]
    V = pf.v[0]
    X = gsc.filt.x[0] + X_LINE * S_N / 100.0
    # the operating point is the one of these formulas
    assert E * V * np.sin(d) / X == pytest.approx(gsc.setpoints["p_o"][0], rel=1e-10)
    assert (E**2 - E * V * np.cos(d)) / X == pytest.approx(gsc.setpoints["q_o"][0], rel=1e-10)
    Js = np.array(
        [
            [(2 * E**2 - E * V * np.cos(d)) / X, E * V * np.sin(d) / X],
            [E * V * np.sin(d) / X, E * V * np.cos(d) / X],
        ]
    )
    Kt = (K + Js) @ np.diag([1.0, system.omega_b])
    P = [[np.array([M[i, j], D[i, j], Kt[i, j]]) for j in range(2)] for i in range(2)]
    det = np.polysub(np.polymul(P[0][0], P[1][1]), np.polymul(P[0][1], P[1][0]))
    return np.roots(np.trim_zeros(det, "f"))


SMIB_PARAMS = {
    "vsm_full_M": (np.diag([0.2, 10.0]), np.diag([1.0, 20.0]), np.diag([20.0, 0.0])),
    "coupled_full_M": (
        np.array([[0.3, 0.1], [0.1, 4.0]]),
        np.array([[1.0, 0.3], [-0.2, 12.0]]),
        np.array([[15.0, 0.4], [0.5, 0.8]]),
    ),
    "vsm_singular_M": (np.diag([0.0, 10.0]), np.diag([1.0, 20.0]), np.diag([20.0, 0.0])),
    "coupled_singular_M": (
        np.diag([0.0, 4.0]),
        np.array([[1.0, 0.3], [-0.2, 12.0]]),
        np.array([[15.0, 0.4], [0.5, 0.8]]),
    ),
}


@pytest.mark.parametrize("name", list(SMIB_PARAMS))
def test_infinite_bus_modes_match_the_hand_polynomial(smib, name):
    M, D, K = SMIB_PARAMS[name]
    system = smib_system(smib, M, D, K)
    ss = analyse(system)
    lam = ss.valid(0)
    ref = hand_polynomial_roots(system, smib[1], M, D, K)
    assert lam.size == (4 if M[0, 0] > 0 else 3)  # the quartic drops to a cubic
    assert not ss.zero_mode_removed[0]
    assert match_error(lam, ref) < 1e-6


def test_simulated_response_follows_the_dominant_mode(smib):
    """Tiny load step at the converter bus: the decay rate and the damped frequency of the
    internal omega match the least-damped oscillatory eigenvalue (-1.01 +- 9.25j; the other
    mode is real, -22.5)."""
    case, _ = smib
    M, D, K = SMIB_PARAMS["vsm_singular_M"]
    dt, t_ev = 0.01, 0.5
    r = simulate(
        Scenario(
            case,
            GSCSpec(M=M, D=D, K=K, filter=NO_CAP),
            events=(LoadStep(t_ev, 2, 1e-3, 0.0),),
            integrator=IntegratorOptions(t_end=6.5, dt=dt),
            infinite_buses=(1,),
        )
    )
    lam = r.small_signal.valid(0)
    osc = lam[np.abs(lam.imag) > 1e-6]
    dom = osc[np.argmax(osc.real)]
    others = lam[(np.abs(lam - dom) > 1e-9) & (np.abs(lam - np.conj(dom)) > 1e-9)]
    assert others.size == 1 and np.all(others.real < 5 * dom.real)  # well separated
    t = r.trajectory.t
    y = r.trajectory.column("gsc_2.omega")[0] - 1.0  # the infinite bus holds 1 pu
    keep = t > t_ev + 0.5  # the fast real mode has gone (e^-11)
    t, y = t[keep], y[keep]
    k = np.nonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]))[0] + 1
    a, b, c = y[k - 1], y[k], y[k + 1]
    off = 0.5 * (a - c) / (a - 2 * b + c)  # parabolic peak interpolation
    t_pk, y_pk = t[k] + off * dt, b - 0.25 * (a - c) * off
    assert t_pk.size >= 5 and np.all(y_pk > 0)
    omega_d = 2 * np.pi / np.mean(np.diff(t_pk))
    decay = np.polyfit(t_pk, np.log(y_pk), 1)[0]
    assert abs(omega_d / abs(dom.imag) - 1) < 0.02
    assert abs(decay / dom.real - 1) < 0.02


# ------------------------------------------------------------------ structural zero mode
@pytest.fixture(scope="module")
def wscc9():
    case = load_case("wscc9")
    return case, solve_power_flow(case)


def n_differential(system) -> np.ndarray:
    """Rank of the mass matrix per realisation: the differential coordinates."""
    return np.array([np.linalg.matrix_rank(t) for t in system.mass_matrix()])


def test_zero_mode_removed_without_angle_stiffness(wscc9):
    case, pf = wscc9
    mats = get_gsc_preset("vsm").matrices()
    assert mats["K"][1, 1] == 0 and mats["K"][0, 1] == 0
    system = build_system(case, GSCSpec(**mats), pf=pf)
    ss = analyse(system)
    nd = n_differential(system)
    assert nd[0] == 9  # l, delta, omega per converter (M11 = 0)
    assert ss.zero_mode_removed[0]
    assert ss.n_modes[0] == nd[0] - 1
    lam = ss.valid(0)
    assert np.all(np.abs(lam) >= 1e-6)
    coi = -mats["D"][1, 1] / mats["M"][1, 1]
    assert np.min(np.abs(lam - coi)) < 1e-9 * abs(coi)


def test_tiny_centre_of_inertia_mode_is_kept(wscc9):
    """``-D22/M22 = -1e-5`` sits next to the removed zero: it must stay, exactly."""
    case, pf = wscc9
    mats = get_gsc_preset("vsm").matrices()
    mats["D"][1, 1] = 1e-4
    ss = analyse(build_system(case, GSCSpec(**mats), pf=pf))
    lam = ss.valid(0)
    assert ss.zero_mode_removed[0] and ss.n_modes[0] == 8
    smallest = lam[np.argmin(np.abs(lam))]
    assert smallest == pytest.approx(-1e-5, rel=1e-6)


def test_zero_mode_kept_with_angle_stiffness(wscc9):
    case, pf = wscc9
    mats = get_gsc_preset("vsm").matrices()
    mats["K"][1, 1] = 0.1
    system = build_system(case, GSCSpec(**mats), pf=pf)
    ss = analyse(system)
    assert not ss.zero_mode_removed[0]
    assert ss.n_modes[0] == n_differential(system)[0] == 9
    assert np.all(ss.valid(0).real < 0)


def test_mixed_batch_removes_the_zero_mode_only_where_it_exists(wscc9):
    case, pf = wscc9
    mats = get_gsc_preset("vsm").matrices()
    B = 4
    K = np.broadcast_to(mats["K"], (B, 3, 2, 2)).copy()
    K[1, :, 1, 1] = 0.1  # every converter stiff
    K[3, 0, 1, 1] = 0.1  # one converter stiff is enough
    M = np.broadcast_to(mats["M"], (B, 3, 2, 2)).copy()
    M[2, :, 0, 0] = 0.05  # another rank pattern, still no stiffness
    system = build_system(case, GSCSpec(M=M, D=mats["D"], K=K), B=B, pf=pf)
    ss = analyse(system)
    nd = n_differential(system)
    assert list(nd) == [9, 9, 12, 9]
    assert list(ss.zero_mode_removed) == [True, False, True, False]
    np.testing.assert_array_equal(ss.n_modes, nd - ss.zero_mode_removed)
    for b in (0, 2):
        assert np.all(np.abs(ss.valid(b)) >= 1e-6)
        assert np.all(np.isnan(ss.eigenvalues[b, ss.n_modes[b] :]))
    # each realisation equals its own B = 1 analysis
    for b in range(B):
        one = analyse(build_system(case, GSCSpec(M=M[b], D=mats["D"], K=K[b]), pf=pf))
        assert one.zero_mode_removed[0] == ss.zero_mode_removed[b]
        assert match_error(ss.valid(b), one.valid(0)) < 1e-9


# ------------------------------------------------------------------ participation
def test_participation_columns_sum_to_one_and_fast_modes_are_voltage_modes(wscc9):
    case, pf = wscc9
    system = build_system(case, GSCSpec(**get_gsc_preset("vsm").matrices()), pf=pf)
    ss = analyse(system)
    m = ss.n_modes[0]
    P = ss.participation[0, :, :m]
    assert np.all(P >= 0)
    np.testing.assert_allclose(P.sum(axis=0), 1.0, atol=1e-12)
    lam = ss.valid(0)
    l_rows = [i for i, name in enumerate(ss.state_names) if name.endswith(".l")]
    fast = np.nonzero(lam.real < -10)[0]
    assert fast.size == 3  # one voltage (D11, K11) mode per converter
    assert np.all(P[l_rows][:, fast].sum(axis=0) > 0.5)
    slow = np.nonzero(lam.real > -10)[0]
    assert np.all(P[l_rows][:, slow].sum(axis=0) < 0.5)


# ------------------------------------------------------------------ non-diagonal singular M
def test_non_diagonal_singular_M_matches_the_descriptor_pencil(wscc9):
    case, pf = wscc9
    mats = get_gsc_preset("vsm").matrices()
    M = np.array([[1.0, 1.0], [1.0, 1.0]]) * 5.0
    system = build_system(case, GSCSpec(M=M, D=mats["D"], K=mats["K"]), pf=pf)
    ss = analyse(system)
    nx = system.layout.nx
    z = np.concatenate([system.x0, system.y0], axis=1)
    J = system.jacobian_dense(z[:, :nx], z[:, nx:], np.arange(1))[0]
    E = np.zeros_like(J)
    E[:nx, :nx] = system.mass_matrix()[0]
    (alpha, beta), _ = sla.eig(J, E, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-10 * np.abs(alpha)
    ref = alpha[finite] / beta[finite]
    zero = np.abs(ref) < 1e-8
    assert zero.sum() == 1  # the uniform angle shift
    ref = ref[~zero]
    assert ss.zero_mode_removed[0]
    assert ss.n_modes[0] == ref.size == 8
    assert match_error(ss.valid(0), ref) < 1e-6


def test_state_matrix_is_returned_and_gives_the_eigenvalues():
    """The reduced (and deflated) state matrix is part of the result; a mixed batch pads it."""
    mats = get_gsc_preset("vsm").matrices()
    K = np.broadcast_to(mats["K"], (2, 3, 2, 2)).copy()
    K[1, :, 1, 1] = 0.1  # realisation 1 has angle stiffness: one mode more
    res = analyse(build_system(load_case("wscc9"), GSCSpec(mats["M"], mats["D"], K), B=2))
    assert list(res.n_modes) == [8, 9]
    for b in range(2):
        m = res.n_modes[b]
        A = res.state_matrix[b, :m, :m]
        assert np.all(np.isfinite(A))
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A)),
                                   np.sort_complex(res.valid(b)), rtol=1e-10, atol=1e-10)
    assert np.all(np.isnan(res.state_matrix[0, 8, :]))
