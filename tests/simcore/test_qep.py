"""simcore.qep: coefficients against the numerical determinant, roots, result object."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.qep import QEPResult, adjugate, device_qep, qep_coefficients, qep_roots


def _det_q(M, D, K, lam):
    """Numerical ``det(l^2 M + l D + K)`` for complex ``l``."""
    return np.linalg.det(lam**2 * M + lam * D + K)


def _fitted_coefficients(M, D, K, rng):
    """Degree-4 polynomial through the determinant at 7 random points, ``[a0..a4]``."""
    pts = rng.uniform(-2.0, 2.0, 7)
    vals = np.array([_det_q(M, D, K, p) for p in pts])
    return np.polyfit(pts, vals, 4)[::-1]


def _random_psd(rng, rank=2):
    A = rng.normal(size=(2, rank))
    return A @ A.T


@pytest.mark.parametrize("seed", range(5))
def test_coefficients_equal_the_numerical_determinant(seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(2, 2))  # any full matrix: the identity is algebraic
    D = rng.normal(size=(2, 2))
    K = rng.normal(size=(2, 2))
    a = qep_coefficients(M, D, K)
    assert a.shape == (5,)
    np.testing.assert_allclose(a, _fitted_coefficients(M, D, K, rng), rtol=1e-8, atol=1e-10)


def test_coefficients_with_singular_M():
    rng = np.random.default_rng(11)
    M = np.array([[0.0, 0.0], [0.0, 3.0]])  # M11 = M12 = M21 = 0
    D, K = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    a = qep_coefficients(M, D, K)
    assert a[4] == 0.0
    np.testing.assert_allclose(a, _fitted_coefficients(M, D, K, rng), rtol=1e-8, atol=1e-10)
    # a3 = tr(adj(M) D) = M22 D11 for this M
    assert a[3] == pytest.approx(3.0 * D[0, 0])


def test_coefficients_vectorised_over_leading_axes():
    rng = np.random.default_rng(3)
    M, D, K = (rng.normal(size=(4, 3, 2, 2)) for _ in range(3))
    a = qep_coefficients(M, D, K)
    assert a.shape == (4, 3, 5)
    for i in range(4):
        for j in range(3):
            np.testing.assert_array_equal(a[i, j], qep_coefficients(M[i, j], D[i, j], K[i, j]))
    # broadcasting a shared K
    np.testing.assert_allclose(
        qep_coefficients(M, D, K[0, 0]), qep_coefficients(M, D, np.broadcast_to(K[0, 0], K.shape))
    )


def test_diagonal_M_D_gives_cross_products_not_the_papers_formula():
    M = np.diag([2.0, 5.0])
    D = np.diag([3.0, 7.0])
    K = np.diag([11.0, 13.0])
    a = qep_coefficients(M, D, K)
    assert a[3] == pytest.approx(5.0 * 3.0 + 2.0 * 7.0)  # M22 D11 + M11 D22
    assert a[3] != pytest.approx(2.0 * 3.0 + 5.0 * 7.0)  # the paper's tr(adj(M D))
    # diagonal: the product of the two scalar quadratics
    expected = np.polymul([2.0, 3.0, 11.0], [5.0, 7.0, 13.0])[::-1]
    np.testing.assert_allclose(a, expected)


def test_adjugate():
    A = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(adjugate(A), [[4.0, -2.0], [-3.0, 1.0]])
    np.testing.assert_allclose(adjugate(A) @ A, np.linalg.det(A) * np.eye(2))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("singular", [False, True])
def test_roots_are_eigenvalues(seed, singular):
    rng = np.random.default_rng(100 + seed)
    M = _random_psd(rng, rank=1 if singular else 2)
    if singular and seed % 2:
        M = np.array([[0.0, 0.0], [0.0, abs(rng.normal()) + 0.5]])
    D, K = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    result = device_qep(M, D, K)
    assert len(result.roots) == (3 if singular else 4)
    assert np.all(np.isfinite(result.roots))
    a = result.coefficients
    for lam in result.roots:
        scale = np.sum(np.abs(a) * np.abs(lam) ** np.arange(5))
        assert abs(_det_q(M, D, K, lam)) <= 1e-10 * scale, lam


def test_roots_match_the_linearised_state_matrix():
    """With invertible M the QEP roots are the eigenvalues of [[0, I], [-M^-1 K, -M^-1 D]]."""
    rng = np.random.default_rng(7)
    M = _random_psd(rng) + np.eye(2)
    D, K = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ D]])
    expected = np.sort_complex(np.linalg.eigvals(A))
    np.testing.assert_allclose(np.sort_complex(device_qep(M, D, K).roots), expected, atol=1e-9)


def test_roots_drop_leading_zeros():
    # (l + 1)(l + 2) = l^2 + 3 l + 2, given with zero l^3, l^4 coefficients
    roots = qep_roots(np.array([2.0, 3.0, 1.0, 0.0, 0.0]))
    np.testing.assert_allclose(np.sort(roots.real), [-2.0, -1.0])
    assert qep_roots(np.array([5.0, 0.0, 0.0, 0.0, 0.0])).size == 0


def test_zero_polynomial_raises():
    with pytest.raises(ValueError, match="identically zero"):
        qep_roots(np.zeros(5))
    with pytest.raises(ValueError, match="identically zero"):
        device_qep(np.zeros((2, 2)), np.diag([1.0, 0.0]), np.diag([1.0, 0.0]))


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="coefficients"):
        qep_roots(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="D"):
        device_qep(np.eye(2), np.eye(3), np.eye(2))


def test_to_dict_round_trip():
    result = device_qep(np.diag([0.0, 2.0]), np.diag([1.0, 3.0]), np.diag([4.0, 0.0]))
    assert isinstance(result, QEPResult)
    out = result.to_dict()
    assert out["coefficients"] == pytest.approx(list(result.coefficients))
    assert len(out["coefficients"]) == 5
    assert all(isinstance(c, float) for c in out["coefficients"])
    roots = np.array([complex(re, im) for re, im in out["roots"]])
    np.testing.assert_allclose(roots, result.roots)
    with pytest.raises(AttributeError):
        result.roots = np.zeros(0)  # frozen
