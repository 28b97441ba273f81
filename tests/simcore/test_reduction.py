"""The kinematic reduction of the iteration matrix gives the full Newton step."""

import numpy as np
import pytest

from simcore.build import GSCSpec, build_system
from simcore.cases import load_case
from simcore.gsc_presets import get_gsc_preset
from simcore.reduction import KinematicReduction


def _system(B=3):
    return build_system(load_case("wscc9"), GSCSpec(**get_gsc_preset("vsm").matrices()), B=B)


def _iteration_matrix(system, z, h):
    """``[T, 0] - h/2 [J_f] ; J_g`` of a diagonal-``T`` system, full order."""
    nx = system.layout.nx
    J = system.jacobian_dense(z[:, :nx], z[:, nx:], np.arange(z.shape[0]))
    T = system.mass_matrix()
    A = J.copy()
    A[:, :nx, :] *= -0.5 * h
    A[:, :nx, :nx] += T
    return A


def test_gsc_declares_its_kinematic_rows_and_they_are_eliminated():
    system = _system()
    red = KinematicReduction(*system.kinematic_states(), system.mass_matrix(), system.layout.n)
    gsc = system.model("gsc")
    assert list(red.rows) == sorted(np.concatenate([gsc.x_idx[:, 0], gsc.x_idx[:, 1]]))
    assert red.size == system.layout.n - 2 * gsc.n


def test_reduced_step_equals_the_full_solve():
    rng = np.random.default_rng(3)
    system = _system()
    z = np.concatenate([system.x0, system.y0], axis=1)
    z += rng.normal(0, 1e-2, z.shape)
    h = 0.01
    A = _iteration_matrix(system, z, h)
    red = KinematicReduction(*system.kinematic_states(), system.mass_matrix(), system.layout.n)
    A_r, A_k = red.reduce_matrix(A, h)
    G = red.operator(np.linalg.inv(A_r), A_k)
    r = rng.normal(0, 1.0, z.shape)  # kinematic residuals non-zero: the first iteration
    step = red.expand_step(np.einsum("bij,bj->bi", G, r), r, h)
    full = np.linalg.solve(A, r[..., None])[..., 0]
    np.testing.assert_allclose(step, full, rtol=1e-9, atol=1e-11)


def test_a_wrong_declaration_is_refused():
    system = _system()
    rows, drivers, coef = system.kinematic_states()
    red = KinematicReduction(rows, drivers, coef * 2.0, system.mass_matrix(), system.layout.n)
    z = np.concatenate([system.x0, system.y0], axis=1)
    with pytest.raises(RuntimeError, match="declared kinematic"):
        red.reduce_matrix(_iteration_matrix(system, z, 0.01), 0.01)


def test_rows_with_a_non_unit_mass_are_kept():
    system = _system()
    rows, drivers, coef = system.kinematic_states()
    T = system.mass_matrix()
    T[:, rows[0], rows[0]] = 2.0
    red = KinematicReduction(rows, drivers, coef, T, system.layout.n)
    assert rows[0] not in red.rows and red.rows.size == rows.size - 1
