"""simcore.network: Ybus against a hand assembly, injections and their polar Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.case import Branch, Bus, Case, Generator, Shunt
from simcore.cases import load_case
from simcore.network import build_network, injection_jacobian, injections

ZS = complex(0.02, 0.25)  # series impedance of the line
BC = 0.3  # total line charging
TAP, SHIFT_DEG = 1.05, 10.0  # transformer ratio and phase shift at the from side
ZT = complex(0.0, 0.1)
SH = complex(0.01, 0.2)  # shunt at bus 20


def _two_bus(line_in_service=True):
    return Case(
        name="two",
        base_mva=100.0,
        f_hz=50.0,
        buses=(Bus(10, "slack"), Bus(20)),
        generators=(Generator(10, 0.0, 1.0, 100.0),),
        shunts=(Shunt(20, SH.real, SH.imag),),
        branches=(
            Branch(10, 20, ZS.real, ZS.imag, b=BC, in_service=line_in_service),
            Branch(10, 20, ZT.real, ZT.imag, ratio=TAP, shift_deg=SHIFT_DEG),
        ),
    )


def _hand_ybus(line_in_service=True):
    """Pi-section line plus an ideal transformer ``t:1`` at the from side of a series ``z_t``.

    Transformer: ``V_10 = t V'``, ``I_10 = I' / conj(t)``, ``I' = (V' - V_20) / z_t``."""
    y = np.zeros((2, 2), dtype=complex)
    if line_in_service:
        ys = 1 / ZS
        y += [[ys + 0.5j * BC, -ys], [-ys, ys + 0.5j * BC]]
    t = TAP * np.exp(1j * np.deg2rad(SHIFT_DEG))
    yt = 1 / ZT
    y += [[yt / abs(t) ** 2, -yt / np.conj(t)], [-yt / t, yt]]
    y[1, 1] += SH
    return y


def test_ybus_equals_the_hand_assembly():
    np.testing.assert_allclose(build_network(_two_bus()).dense(), _hand_ybus(), rtol=1e-14)


def test_transformer_ybus_reproduces_the_ideal_transformer_currents():
    """Terminal currents of the tap-changer branch computed from physics, not from Ybus."""
    case = Case(
        name="t",
        base_mva=100.0,
        f_hz=50.0,
        buses=(Bus(1, "slack"), Bus(2)),
        generators=(Generator(1, 0.0, 1.0, 100.0),),
        branches=(Branch(1, 2, ZT.real, ZT.imag, ratio=TAP, shift_deg=SHIFT_DEG),),
    )
    V = np.array([1.02 * np.exp(0.1j), 0.97 * np.exp(-0.2j)])
    t = TAP * np.exp(1j * np.deg2rad(SHIFT_DEG))
    i_inner = (V[0] / t - V[1]) / ZT  # current through z_t, towards bus 2
    currents = np.array([i_inner / np.conj(t), -i_inner])  # lossless ideal transformer
    np.testing.assert_allclose(build_network(case).dense() @ V, currents, rtol=1e-13)


def test_out_of_service_branch_keeps_the_pattern():
    on = build_network(_two_bus())
    off = build_network(_two_bus(line_in_service=False))
    np.testing.assert_allclose(off.dense(), _hand_ybus(line_in_service=False), rtol=1e-14)
    np.testing.assert_array_equal(on.rows, off.rows)
    np.testing.assert_array_equal(on.cols, off.cols)
    # in_service overrides the case's own status
    forced = build_network(_two_bus(), in_service=np.array([False, True]))
    np.testing.assert_allclose(forced.dense(), off.dense())


def test_sparse_form_and_diagonal_positions():
    net = build_network(_two_bus())
    np.testing.assert_allclose(net.dense(), _hand_ybus())
    np.testing.assert_allclose(net.sparse().toarray(), net.dense())
    pos = net.diagonal_positions
    np.testing.assert_array_equal(net.rows[pos], [0, 1])
    np.testing.assert_array_equal(net.cols[pos], [0, 1])


def test_injections_are_v_conj_yv():
    net = build_network(load_case("wscc9"))
    rng = np.random.default_rng(0)
    v = 1 + 0.05 * rng.normal(size=(3, 9))
    theta = 0.2 * rng.normal(size=(3, 9))
    V = v * np.exp(1j * theta)
    expected = V * np.conj(V @ net.dense().T)
    np.testing.assert_allclose(injections(net, v, theta), expected, rtol=1e-13)
    np.testing.assert_allclose(injections(net, v[0], theta[0]), expected[0], rtol=1e-13)


@pytest.mark.parametrize("batched", [False, True])
def test_injection_jacobian_matches_finite_differences(batched):
    case = load_case("wscc9").without_branch(4)
    net = build_network(case)
    n = case.n_bus
    rng = np.random.default_rng(1)
    shape = (2, n) if batched else (n,)
    v = 1 + 0.05 * rng.normal(size=shape)
    theta = 0.3 * rng.normal(size=shape)
    d_theta, d_v, S = injection_jacobian(net, v, theta)
    np.testing.assert_allclose(S, injections(net, v, theta))

    def dense(vals):
        out = np.zeros((*vals.shape[:-1], n, n), dtype=complex)
        out[..., net.rows, net.cols] = vals
        return out

    h = 1e-6
    fd_theta = np.zeros((*shape[:-1], n, n), dtype=complex)
    fd_v = np.zeros_like(fd_theta)
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        fd_theta[..., :, j] = (injections(net, v, theta + e) - injections(net, v, theta - e)) / (
            2 * h
        )
        fd_v[..., :, j] = (injections(net, v + e, theta) - injections(net, v - e, theta)) / (2 * h)
    np.testing.assert_allclose(dense(d_theta), fd_theta, rtol=0, atol=1e-7)
    np.testing.assert_allclose(dense(d_v), fd_v, rtol=0, atol=1e-7)
    # entries outside the pattern are structurally zero
    mask = np.ones((n, n), dtype=bool)
    mask[net.rows, net.cols] = False
    assert np.all(np.abs(fd_theta[..., mask]) < 1e-9)
