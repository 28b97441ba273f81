"""Eigenvalues from the swing equations' position-velocity structure (simcore.eig_second_order)
against LAPACK's eig of the whole matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simcore.eig_second_order import second_order_eigvals
from validation.activsg2000_eig import matched_deviation

DATA = Path(__file__).resolve().parents[1] / "data"


def _structured(rng, n_p: int, n_v: int, alpha: float, parts: int = 1) -> np.ndarray:
    """``[[0, C], [G, alpha I]]`` with ``parts`` independent blocks, coordinates shuffled."""
    blocks = []
    for _ in range(parts):
        C = rng.standard_normal((n_p, n_v))
        G = rng.standard_normal((n_v, n_p))
        blocks.append(np.block([[np.zeros((n_p, n_p)), C], [G, alpha * np.eye(n_v)]]))
    n = sum(b.shape[0] for b in blocks)
    A = np.zeros((n, n))
    k = 0
    for b in blocks:
        m = b.shape[0]
        A[k:k + m, k:k + m] = b
        k += m
    perm = rng.permutation(n)
    return A[np.ix_(perm, perm)]


@pytest.mark.parametrize("n_p, n_v, alpha, parts", [
    (11, 12, 0.0, 1),    # classical machines, D = 0, angle reference deflated
    (12, 12, -0.35, 1),  # uniform D / M, reference kept
    (9, 5, -1.2, 1),     # more positions than velocities: G C is the smaller product
    (6, 7, 0.0, 3),      # three unconnected parts, each oriented on its own
    (4, 4, 0.25, 2),     # a positive alpha (growing): the sign is not assumed
])
def test_every_eigenvalue_equals_the_full_eig(n_p, n_v, alpha, parts):
    rng = np.random.default_rng(n_p * 100 + n_v)
    A = _structured(rng, n_p, n_v, alpha, parts)
    ours = second_order_eigvals(A)
    assert ours is not None
    assert matched_deviation(ours, np.linalg.eigvals(A)) < 1e-10


def test_an_isolated_coordinate_and_a_zero_product():
    """An isolated position (its own zero eigenvalue) and ``C = 0`` (every ``mu`` zero: the
    roots ``0`` and ``alpha`` without a division by zero)."""
    rng = np.random.default_rng(3)
    A = np.zeros((7, 7))
    A[:6, :6] = _structured(rng, 3, 3, -0.5)
    assert matched_deviation(second_order_eigvals(A), np.linalg.eigvals(A)) < 1e-10
    B = np.block([[np.zeros((2, 2)), np.zeros((2, 3))],
                  [rng.standard_normal((3, 2)), -0.5 * np.eye(3)]])
    assert matched_deviation(second_order_eigvals(B), np.linalg.eigvals(B)) < 1e-12


def test_anything_else_is_left_to_the_full_eig():
    rng = np.random.default_rng(5)
    base = _structured(rng, 5, 6, -0.4)
    P = np.flatnonzero(np.diag(base) == 0.0)
    V = np.flatnonzero(np.diag(base) != 0.0)
    cases = {}
    cases["position row with a position"] = base.copy()
    cases["position row with a position"][P[0], P[1]] = 1e-3
    cases["velocity row with another velocity"] = base.copy()
    cases["velocity row with another velocity"][V[0], V[1]] = 1e-3
    cases["non-uniform damping"] = base.copy()
    cases["non-uniform damping"][V[0], V[0]] = -0.41
    cases["not finite"] = base.copy()
    cases["not finite"][V[0], P[0]] = np.nan
    triangle = np.ones((3, 3)) - np.eye(3)  # alpha = 0 and an odd cycle: no two-colouring
    cases["odd cycle"] = triangle
    for what, A in cases.items():
        assert second_order_eigvals(A) is None, what


def test_classical_machines_undamped_use_it_and_equal_the_dense_path():
    """A grid of classical machines with D = 0 (every mode on the imaginary axis): the
    criteria's eigenvalues-only path (sparse method, half-size problem) gives every mode of the
    dense path; with D = 2 (the H differ: non-uniform D / M) the structure is absent."""
    from simcore.build import build_system
    from simcore.build_machines import MachineSpec
    from simcore.cases import load_case
    from simcore.eigs_sparse import Pencil, to_csc
    from simcore.powerflow import solve_power_flow
    from simcore.smallsignal import analyse, limits_inactive

    case = load_case(DATA / "wecc179.raw", dyr=DATA / "wecc179_gencls.dyr")
    pf = solve_power_flow(case)
    for damping, structured in ((0.0, True), (2.0, False)):
        system = build_system(case, None, pf=pf, load_model="z",
                              machines=MachineSpec("from-data", damping=damping))
        nx, n = system.layout.nx, system.layout.n
        z = np.concatenate([system.x0, system.y0], axis=1)
        with limits_inactive(system):
            blocks = system.jacobian_blocks(z[:, :nx], z[:, nx:], np.arange(1))
        mass = [blk for m in system.models for blk in m.mass_blocks(1)]
        pen = Pencil(to_csc(blocks, 0, n), to_csc(mass, 0, nx), system.angle_vector(), True)
        assert (second_order_eigvals(pen.dense_a()) is not None) == structured
        sparse = analyse(system, method="sparse", vectors=False)
        dense = analyse(system, method="dense")
        m = int(dense.n_modes[0])
        assert int(sparse.n_modes[0]) == m
        dev = matched_deviation(sparse.eigenvalues[0, :m], dense.eigenvalues[0, :m])
        assert dev < 1e-9, (damping, dev)
