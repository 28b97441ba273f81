"""simcore.klu: the ctypes binding to kvxopt's libklu against the kvxopt binding (same library,
same factors, bit for bit), the refactorisation, and singular matrices."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from simcore import klu
from simcore.cases import load_case
from simcore.network import build_network
from simcore.powerflow.controls import structure
from simcore.powerflow.jacobian import Assembler
from simcore.powerflow.solve import _Problem

pytestmark = pytest.mark.skipif(klu._LIB is None, reason="kvxopt's libklu does not load")


@pytest.fixture(scope="module")
def jacobians():
    """The power-flow Jacobian of ACTIVSg2000 at two points (one pattern)."""
    case = load_case("activsg2000")
    prob = _Problem(case, build_network(case))
    st = structure(prob.kinds, prob.units, np.zeros(prob.units.n, dtype=np.int8))
    asm = Assembler(prob.net, st)
    v, theta = case.arrays.bus_vm.copy(), np.deg2rad(case.arrays.bus_va_deg)
    j1 = asm.matrix(*prob.jacobian(v, theta))
    rng = np.random.default_rng(1)
    j2 = asm.matrix(*prob.jacobian(v * (1 + 0.01 * rng.standard_normal(v.size)),
                                   theta + 0.01 * rng.standard_normal(v.size)))
    return j1, j2


def _kvxopt_pattern(monkeypatch, j) -> klu.KLUPattern:
    """Where the library does not load, a refactorable pattern falls back to the binding."""
    monkeypatch.setattr(klu, "_LIB", None)
    pattern = klu.KLUPattern(j.indices, j.indptr, j.shape[0], refactorable=True)
    monkeypatch.undo()
    assert pattern._c is None
    return pattern


def test_ctypes_factors_equal_kvxopts_bit_for_bit(jacobians, monkeypatch):
    j1, _ = jacobians
    ours = klu.KLUPattern(j1.indices, j1.indptr, j1.shape[0], refactorable=True)
    assert ours._c is not None
    # by default (the integrator's loop of solves) the kvxopt binding
    assert klu.KLUPattern(j1.indices, j1.indptr, j1.shape[0])._c is None
    theirs = _kvxopt_pattern(monkeypatch, j1)
    rhs = np.cos(np.arange(j1.shape[0]))
    x_ours = ours.solve(ours.factor(j1.data), rhs)
    x_theirs = theirs.solve(theirs.factor(j1.data), rhs)
    assert np.array_equal(x_ours, x_theirs)
    assert np.max(np.abs(j1 @ x_ours - rhs)) < 1e-9
    many = np.stack([rhs, np.sin(np.arange(rhs.size)), np.ones(rhs.size)], axis=1)
    out = np.empty_like(rhs)
    assert ours.solve(ours.factor(j1.data), rhs, out) is out and np.array_equal(out, x_ours)
    np.testing.assert_array_equal(ours.solve_many(ours.factor(j1.data), many),
                                  theirs.solve_many(theirs.factor(j1.data), many))


def test_refactor_reuses_the_pivots_and_solves_the_new_matrix(jacobians, monkeypatch):
    j1, j2 = jacobians
    pattern = klu.KLUPattern(j1.indices, j1.indptr, j1.shape[0], refactorable=True)
    first = pattern.factor(j1.data)
    again = pattern.refactor(first, j2.data)
    assert again is first  # refactored in place
    rhs = np.cos(np.arange(j2.shape[0]))
    x = pattern.solve(again, rhs)
    fresh = pattern.solve(pattern.factor(j2.data), rhs)
    np.testing.assert_allclose(x, fresh, rtol=0, atol=1e-10 * np.max(np.abs(fresh)))
    assert np.max(np.abs(j2 @ x - rhs)) < 1e-9
    # the kvxopt binding has no refactorisation: a fresh factorisation, same answer
    theirs = _kvxopt_pattern(monkeypatch, j1)
    F = theirs.refactor(theirs.factor(j1.data), j2.data)
    assert np.array_equal(theirs.solve(F, rhs), fresh)


def test_refactor_factors_afresh_where_the_old_pivots_collapse():
    A = sp.csc_matrix(np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 2.0]]))
    pattern = klu.KLUPattern(A.indices, A.indptr, 3, refactorable=True)
    first = pattern.factor(A.data)
    B = A.copy()
    B[0, 0] = 1e-14  # the first pivot would be (almost) zero: KLU would have swapped rows
    B.sort_indices()
    F = pattern.refactor(first, B.data)
    assert F is not None and F is not first
    x = pattern.solve(F, np.ones(3))
    np.testing.assert_allclose(B @ x, np.ones(3), rtol=0, atol=1e-12)


def test_singular_or_non_finite_matrices_give_none():
    A = sp.csc_matrix(np.array([[1.0, 2.0], [2.0, 4.0]]))
    pattern = klu.KLUPattern(A.indices, A.indptr, 2, refactorable=True)
    assert pattern.factor(A.data) is None
    good = pattern.factor(np.array([1.0, 2.0, 2.0, 5.0]))
    assert good is not None
    assert pattern.refactor(good, np.array([1.0, np.nan, 2.0, 5.0])) is None
    assert pattern.refactor(good, A.data) is None
    assert pattern.factor(np.array([np.inf, 2.0, 2.0, 5.0])) is None
    assert klu.solve_columns(A, np.ones((2, 1))) is None
