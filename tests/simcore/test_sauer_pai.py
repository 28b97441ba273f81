"""Validation against Sauer & Pai, *Power System Dynamics and Stability*: the WSCC 3-machine
9-bus system with two-axis machines and IEEE DC1 exciters (Example 7.1 initial conditions,
Example 8.3 eigenvalues; constant-power loads, D = 0)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore.build import build_system
from simcore.build_machines import MachineSpec, machine_models
from simcore.smallsignal import analyse

SPEC = MachineSpec("two-axis", exciter="dc1", damping=0.0)

# Example 7.1, printed digits: delta (deg), E'q, E'd, Efd of machines 1, 2, 3
BOOK_IC = {
    "delta_deg": ([3.58, 61.1, 54.2], [0.01, 0.1, 0.1]),
    "eq1": ([1.056, 0.788, 0.768], [0.001] * 3),
    "ed1": ([0.0, 0.622, 0.624], [0.001] * 3),
    "efd": ([1.082, 1.789, 1.403], [0.001] * 3),
}
# Example 8.3 (upper half-plane and real modes listed in the issue)
BOOK_EIG = [-0.7209 + 12.7486j, -0.1908 + 8.3672j, -5.4875 + 7.9487j, -3.3995 + 0j,
            -0.4445 + 1.2104j, -0.4260 + 0.4960j]


def _book_power_flow(pf):
    """The power flow as printed in Example 7.1 (generator buses): 1.04 /0, 1.025 /9.3 deg,
    1.025 /4.7 deg; P + jQ = 0.716 + j0.27, 1.63 + j0.067, 0.85 - j0.109."""
    v, theta = pf.v.copy(), pf.theta.copy()
    v[:3] = [1.04, 1.025, 1.025]
    theta[:3] = np.deg2rad([0.0, 9.3, 4.7])
    return dataclasses.replace(pf, v=v, theta=theta, gen_p=np.array([0.716, 1.63, 0.85]),
                               gen_q=np.array([0.27, 0.067, -0.109]))


@pytest.fixture(params=["book", "ours"])
def system(request, case, pf):
    flow = _book_power_flow(pf) if request.param == "book" else pf
    return build_system(case, None, pf=flow, machines=SPEC)


def test_initial_conditions_match_example_7_1(system):
    """Each value agrees with the book to within one unit of its last printed digit (the
    book's hand calculation rounds its intermediate results)."""
    ic = machine_models(system)[0].initial_conditions(system.x0[0])
    for key, (book, unit) in BOOK_IC.items():
        np.testing.assert_array_less(np.abs(ic[key] - np.array(book)), np.array(unit),
                                     err_msg=key)


def test_exciter_initial_values(case, pf):
    """The book's exciter initialisation: VR = (KE + SE(Efd)) Efd, Rf = KF/TF Efd,
    Vref = V + VR/KA, with SE(Efd) = 0.0039 exp(1.555 Efd)."""
    system = build_system(case, None, pf=pf, machines=SPEC)
    exc = system.model("exciter_dc1")
    vm, vr, rf, efd = system.x0[0][exc.x_idx].T
    np.testing.assert_allclose(efd, machine_models(system)[0].setpoints["vf_0"])
    np.testing.assert_allclose(vr, (1.0 + 0.0039 * np.exp(1.555 * efd)) * efd, rtol=1e-14)
    np.testing.assert_allclose(rf, 0.063 / 0.35 * efd, rtol=1e-14)
    np.testing.assert_allclose(exc.setpoints["vref_0"], vm + vr / 20.0, rtol=1e-14)
    np.testing.assert_allclose(vm, [1.04, 1.025, 1.025], rtol=1e-12)


def test_initial_point_is_an_equilibrium(case, pf):
    system = build_system(case, None, pf=pf, machines=SPEC)
    f, g = system.residual(system.x0, system.y0, np.arange(1))
    assert np.abs(f).max() < 1e-12
    assert np.abs(g).max() < 1e-12


def test_eigenvalues_match_example_8_3(case, pf):
    """At our own (exact) power flow: the book's rounded one is not an equilibrium."""
    system = build_system(case, None, pf=pf, machines=SPEC)
    ss = analyse(system)
    lam = ss.valid(0)
    assert ss.zero_mode_removed[0]  # the uniform angle shift
    assert lam.size == 20  # 21 states, one zero mode removed
    # D = 0: the uniform speed change is the second zero mode of the book (a Jordan chain)
    assert np.min(np.abs(lam)) < 1e-8
    for ref in BOOK_EIG:
        near = lam[np.argmin(np.abs(lam - ref))]
        assert abs(near - ref) / abs(ref) < 1e-3, (ref, near)  # the issue asks 0.5 %
    assert ss.active_limits == [[]]
