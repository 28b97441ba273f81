"""simcore.models.gsc: Jacobian, equilibrium at the power flow, filter, parameter checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore.build import FilterSpec, GSCSpec, build_system
from simcore.case import Generator, Load
from simcore.models.gsc import GSCParams, ModelError
from tests.helpers import assert_jacobian_matches_fd, perturbed_state, random_gsc_spec

B = 3


@pytest.mark.parametrize("singular_M", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_jacobian_matches_finite_differences(case, pf, seed, singular_M):
    rng = np.random.default_rng(seed)
    system = build_system(case, random_gsc_spec(rng, B, singular_M=singular_M), B=B, pf=pf)
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


@pytest.mark.parametrize("dual", [False, True])
def test_jacobian_for_each_ordering(case, pf, dual):
    rng = np.random.default_rng(21)
    system = build_system(case, random_gsc_spec(rng, B, dual=dual), B=B, pf=pf)
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


@pytest.mark.parametrize("dual_sign", [-1.0, "mixed"])
def test_jacobian_with_the_dual_sign(case, pf, dual_sign):
    """The dual voltage row with ``s (p_o - p)``: s = -1 everywhere, or drawn per device."""
    rng = np.random.default_rng(23)
    spec = random_gsc_spec(rng, B, dual=True)
    sign = rng.choice([-1.0, 1.0], (B, 3)) if dual_sign == "mixed" else dual_sign
    system = build_system(case, dataclasses.replace(spec, dual_sign=sign), B=B, pf=pf)
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


def test_dual_sign_flips_the_p_term_of_the_voltage_row_only(case, pf):
    """With the same D, K and state: VSM rows ``[dq - T1, dp - T2]``, dual ``[s dp - T1,
    dq - T2]``, ``T1 = D11 rho + D12 w + K11 dl + K12 dd``; so ``dq = f_vsm(rho) + T1``,
    ``dp = dq + f_vsm(w) - f+(w)`` and ``f+(rho) - f-(rho) = 2 dp``."""
    rng = np.random.default_rng(24)
    spec = random_gsc_spec(rng, 2, dual=True)
    systems = {name: build_system(case, dataclasses.replace(spec, **kw), B=2, pf=pf)
               for name, kw in (("plus", {}), ("minus", {"dual_sign": -1.0}),
                                ("vsm", {"dual": False}))}
    x, y = perturbed_state(systems["plus"], rng)
    f = {name: s.residual(x, y, np.arange(2))[0] for name, s in systems.items()}
    gsc = systems["plus"].model("gsc")
    rho, w = gsc.x_idx[:, 2], gsc.x_idx[:, 3]
    np.testing.assert_array_equal(f["plus"][:, w], f["minus"][:, w])  # frequency row as is
    sp = gsc.setpoints
    xl, xd, xr, xw = (x[:, gsc.x_idx[:, k]] for k in range(4))
    D, K = spec.D, spec.K
    T1 = (D[..., 0, 0] * xr + D[..., 0, 1] * (xw - 1) + K[..., 0, 0] * (xl - sp["l_o"])
          + K[..., 0, 1] * (xd - sp["delta_o"]))
    dq = f["vsm"][:, rho] + T1
    two_dp = 2 * (dq + f["vsm"][:, w] - f["plus"][:, w])
    np.testing.assert_allclose(f["plus"][:, rho] - f["minus"][:, rho], two_dp,
                               rtol=1e-10, atol=1e-12)
    assert np.abs(two_dp).max() > 1e-3  # the state is off the equilibrium: dp is not zero
    with pytest.raises(ModelError, match="dual_sign"):
        build_system(case, dataclasses.replace(spec, dual_sign=0.5), B=2, pf=pf)


def test_jacobian_on_a_subset_of_the_batch(case, pf):
    """``sel`` picks per-realisation parameters: realisations 2 and 0, in that order."""
    rng = np.random.default_rng(5)
    system = build_system(case, random_gsc_spec(rng, 4), B=4, pf=pf)
    x, y = perturbed_state(system, rng)
    sel = np.array([2, 0])
    assert_jacobian_matches_fd(system, x[sel], y[sel], sel)
    np.testing.assert_allclose(
        system.jacobian_dense(x[sel], y[sel], sel), system.jacobian_dense(x, y, np.arange(4))[sel]
    )


def test_jacobian_with_a_tripped_converter(case, pf):
    rng = np.random.default_rng(8)
    system = build_system(case, random_gsc_spec(rng, B), B=B, pf=pf)
    x, y = perturbed_state(system, rng)
    system.residual(x, y, np.arange(B))  # evaluated before the trip, as in a run
    system.model("gsc").status[:, 0] = 0.0  # in place, as simcore.events.DeviceTrip does
    assert_jacobian_matches_fd(system, x, y, np.arange(B))
    # the tripped converter injects nothing: its states do not enter the bus balances
    J = system.jacobian_dense(x, y, np.arange(B))
    cols = system.model("gsc").x_idx[0]
    assert np.all(J[:, system.layout.nx :, cols] == 0.0)


def test_trip_after_an_evaluation_takes_effect(case, pf):
    """Tripping in place between two evaluations removes the converter's injection."""
    rng = np.random.default_rng(10)
    system = build_system(case, random_gsc_spec(rng, 2), B=2, pf=pf)
    sel = np.arange(2)
    system.residual(system.x0, system.y0, sel)
    system.model("gsc").status[1, 0] = 0.0  # gsc_1 of realisation 1
    f, g = system.residual(system.x0, system.y0, sel)
    i1, n = case.bus_index(1), case.n_bus
    assert np.abs(g[0]).max() < 1e-12
    # the whole converter (filter capacitor included) is gone: the bus misses its generation
    assert g[1, i1] == pytest.approx(-pf.gen_p[0], abs=1e-12)
    assert g[1, n + i1] == pytest.approx(-pf.gen_q[0], abs=1e-12)
    assert np.abs(f).max() < 1e-12  # sigma is zeroed with it: the states stay at rest


def test_jacobian_with_a_branch_out_of_service(case, pf):
    rng = np.random.default_rng(9)
    system = build_system(case, random_gsc_spec(rng, B), B=B, pf=pf)
    status = system.branch_status.copy()
    status[5] = False  # line 5-7
    system.set_branch_status(status)
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))
    J = system.jacobian_dense(x, y, np.arange(B))
    lay = system.layout
    i5, i7 = case.bus_index(5), case.bus_index(7)
    assert np.all(J[:, lay.p_row(i5), lay.theta_col(i7)] == 0.0)


@pytest.mark.parametrize("dual", [False, True])
def test_initial_point_is_an_equilibrium(case, pf, dual):
    rng = np.random.default_rng(30 + int(dual))
    system = build_system(case, random_gsc_spec(rng, 4, dual=dual), B=4, pf=pf)
    f, g = system.residual(system.x0, system.y0, np.arange(4))
    assert np.abs(f).max() < 1e-12
    assert np.abs(g).max() < 1e-12
    # the power flow is reproduced: bus variables and the converters' internal set-points
    np.testing.assert_array_equal(system.y0[0], np.concatenate([pf.theta, pf.v]))
    gsc = system.model("gsc")
    ctx = system.context(system.x0, system.y0, np.arange(4))
    s_int = gsc.internal_power(ctx)
    np.testing.assert_allclose(s_int.real, np.broadcast_to(gsc.setpoints["p_o"], (4, 3)))
    np.testing.assert_allclose(s_int.imag, np.broadcast_to(gsc.setpoints["q_o"], (4, 3)))


def test_perturbed_point_is_not_an_equilibrium(case, pf):
    """Guards the equilibrium test: the residual does see a change of the states."""
    rng = np.random.default_rng(2)
    system = build_system(case, random_gsc_spec(rng, 2), B=2, pf=pf)
    x = system.x0.copy()
    x[:, system.model("gsc").x_idx[1, 1]] += 1e-3  # delta of gsc_2
    f, g = system.residual(x, system.y0, np.arange(2))
    assert max(np.abs(f).max(), np.abs(g).max()) > 1e-4


def test_filter_reactance_of_the_bus1_converter(case, pf):
    spec = GSCSpec(M=np.diag([0.0, 2.0]), D=np.diag([1.0, 10.0]), K=np.diag([5.0, 0.0]))
    gsc = build_system(case, spec, pf=pf).model("gsc")
    # 0.2 mH at 60 Hz on Z_n = 16.5^2 / 247.5 ohm
    expected = 2 * np.pi * 60 * 0.2e-3 / (16.5**2 / 247.5)
    assert gsc.filt.x[0] == pytest.approx(expected, rel=1e-12)
    assert gsc.filt.x[0] == pytest.approx(0.0685, abs=1e-4)
    assert gsc.filt.r[0] == 0.0
    assert gsc.filt.b[0] == pytest.approx(2 * np.pi * 60 * 0.265e-6 * 16.5**2 / 247.5)


def test_a_per_unit_filter_is_the_same_on_every_converter(case, pf):
    """``per_unit``: x_f, r_f, b_f in pu of each converter's rating, whatever its bus's kV;
    its defaults are the paper's filter on the 13.8 kV, 128 MVA converter (bus 3)."""
    M, D, K = np.diag([0.0, 2.0]), np.diag([1.0, 10.0]), np.diag([5.0, 0.0])
    paper = build_system(case, GSCSpec(M=M, D=D, K=K), pf=pf).model("gsc").filt
    flt = FilterSpec(per_unit=True)
    per_unit = build_system(case, GSCSpec(M=M, D=D, K=K, filter=flt), pf=pf).model("gsc").filt
    np.testing.assert_array_equal(per_unit.x, [0.05] * 3)
    np.testing.assert_array_equal(per_unit.b, [1.5e-4] * 3)
    np.testing.assert_array_equal(per_unit.r, [0.0] * 3)
    assert paper.x[2] == pytest.approx(0.05, rel=0.02) and paper.b[2] == pytest.approx(
        1.5e-4, rel=0.02)
    assert flt.to_dict() == {"kind": "per-unit", "x_pu": 0.05, "r_pu": 0.0, "b_pu": 1.5e-4}
    bad = GSCSpec(M=M, D=D, K=K, filter=FilterSpec(per_unit=True, x_pu=0.0))
    with pytest.raises(ModelError, match=r"^x_pu: "):
        build_system(case, bad, pf=pf)


@pytest.mark.parametrize("lf_mH", [0.0, -0.1])
def test_zero_filter_inductance_is_rejected(case, pf, lf_mH):
    spec = GSCSpec(
        M=np.diag([0.0, 2.0]),
        D=np.diag([1.0, 10.0]),
        K=np.diag([5.0, 0.0]),
        filter=FilterSpec(lf_mH=lf_mH),
    )
    with pytest.raises(ModelError, match="lf_mH"):
        build_system(case, spec, pf=pf)


def test_non_psd_M_is_rejected(case, pf):
    M = np.array([[1.0, 0.0], [0.0, -0.5]])
    spec = GSCSpec(M=M, D=np.diag([1.0, 10.0]), K=np.diag([5.0, 0.0]))
    with pytest.raises(ModelError, match=r"^M: "):
        build_system(case, spec, pf=pf)
    # indefinite through the coupling only
    with pytest.raises(ModelError, match=r"^M: "):
        GSCParams.broadcast(np.array([[1.0, 2.0], [2.0, 1.0]]), 0.0, 0.0, False, 1, 1)


def test_psd_checks_the_symmetric_part():
    """A skew part is allowed: x^T M x only sees the symmetric part."""
    M = np.array([[1.0, 3.0], [-3.0, 1.0]])
    prm = GSCParams.broadcast(M, 0.0, 0.0, False, 2, 3)
    assert prm.M.shape == (2, 3, 2, 2)
    np.testing.assert_array_equal(prm.M[1, 2], M)


def test_parameter_shape_errors_name_the_matrix():
    with pytest.raises(ModelError, match=r"^D: shape"):
        GSCParams.broadcast(np.eye(2), np.ones((5, 2, 2)), np.eye(2), False, 2, 3)
    with pytest.raises(ModelError, match=r"^K: entries must be finite"):
        GSCParams.broadcast(np.eye(2), np.eye(2), np.full((2, 2), np.nan), False, 1, 1)


def test_mass_matrix_holds_M_on_the_eta_rows(case, pf):
    rng = np.random.default_rng(4)
    spec = random_gsc_spec(rng, 2)
    system = build_system(case, spec, B=2, pf=pf)
    T = system.mass_matrix()
    idx = system.model("gsc").x_idx
    for k in range(3):
        np.testing.assert_array_equal(T[:, idx[k, 2:, None], idx[k, None, 2:]], spec.M[:, k])
        np.testing.assert_array_equal(
            T[:, idx[k, :2, None], idx[k, None, :2]], np.tile(np.eye(2), (2, 1, 1))
        )
    assert np.count_nonzero(T[0]) == np.count_nonzero(spec.M[0]) + 2 * 3


def test_angle_stiffness_flags(case, pf):
    K = np.zeros((2, 3, 2, 2))
    K[..., 0, 0] = 5.0
    K[1, 2, 1, 1] = 0.5  # realisation 1 has angle stiffness at gsc_3
    spec = GSCSpec(M=np.diag([0.0, 2.0]), D=np.diag([1.0, 10.0]), K=K)
    system = build_system(case, spec, B=2, pf=pf)
    np.testing.assert_array_equal(system.angle_stiff(), [False, True])
    system.model("gsc").status[1, 2] = 0.0  # tripping it removes the stiffness
    np.testing.assert_array_equal(system.angle_stiff(), [False, False])


def test_state_names(case, pf):
    spec = GSCSpec(M=np.diag([0.0, 2.0]), D=np.diag([1.0, 10.0]), K=np.diag([5.0, 0.0]))
    system = build_system(case, spec, pf=pf)
    names = system.layout.state_names
    assert names[:4] == ["gsc_1.l", "gsc_1.delta", "gsc_1.rho", "gsc_1.omega"]
    assert len(names) == 12 and len(set(names)) == 12


@pytest.mark.parametrize("dual", [False, True])
def test_sigma_ordering(case, pf, dual):
    """With ``D = K = 0`` the ``rho, omega`` rows are ``sigma``: ``[q_o - q, p_o - p]`` (VSM)
    or ``[p_o - p, q_o - q]`` (dual)."""
    spec = GSCSpec(M=np.eye(2), D=np.zeros((2, 2)), K=np.zeros((2, 2)), dual=dual)
    system = build_system(case, spec, B=2, pf=pf)
    x, y = perturbed_state(system, np.random.default_rng(6))
    f, _ = system.residual(x, y, np.arange(2))
    gsc = system.model("gsc")
    s = gsc.internal_power(system.context(x, y, np.arange(2)))
    dp, dq = gsc.setpoints["p_o"] - s.real, gsc.setpoints["q_o"] - s.imag
    expected = (dp, dq) if dual else (dq, dp)
    np.testing.assert_allclose(f[:, gsc.x_idx[:, 2]], expected[0], atol=1e-13)
    np.testing.assert_allclose(f[:, gsc.x_idx[:, 3]], expected[1], atol=1e-13)
    np.testing.assert_allclose(f[:, gsc.x_idx[:, 1]], system.omega_b * (x[:, gsc.x_idx[:, 3]] - 1))


def test_fd_check_detects_a_wrong_entry(case, pf, monkeypatch):
    """Guards the helper itself: a 1e-4 error in one Jacobian entry is caught and named."""
    rng = np.random.default_rng(12)
    system = build_system(case, random_gsc_spec(rng, 2), B=2, pf=pf)
    x, y = perturbed_state(system, rng)
    exact = system.jacobian_dense
    row, col = system.model("gsc").x_idx[1, 3], system.layout.v_col(case.bus_index(2))

    def wrong(*args):
        J = exact(*args)
        J[:, row, col] *= 1 + 1e-4
        return J

    monkeypatch.setattr(system, "jacobian_dense", wrong)
    with pytest.raises(AssertionError, match=r"row f\[gsc_2\.omega\], column v_2"):
        assert_jacobian_matches_fd(system, x, y, np.arange(2))


@pytest.mark.parametrize("load_model", ["p", "z"])
def test_two_converters_and_two_loads_on_one_bus(case, load_model):
    """Devices sharing a bus: their injections add, and their Jacobian blocks must too."""
    gens = list(case.generators)
    gens[1] = dataclasses.replace(gens[1], p=1.0)
    gens.append(Generator(bus=2, p=0.63, v_set=1.025, mbase=100.0))
    shared = dataclasses.replace(
        case, generators=tuple(gens), loads=(*case.loads, Load(bus=5, p=0.1, q=0.05))
    )
    rng = np.random.default_rng(60)
    system = build_system(shared, random_gsc_spec(rng, B, n=4), B=B, load_model=load_model)
    assert system.model("gsc").labels == ["gsc_1", "gsc_2_1", "gsc_3", "gsc_2_2"]
    f, g = system.residual(system.x0, system.y0, np.arange(B))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))
