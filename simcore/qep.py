"""Quadratic eigenvalue problem (QEP) of one GSC device in isolation.

The swing law ``M eta' = sigma - D eta - K u`` with ``u' = eta`` (``u = [l, delta]``, ``eta``
its derivative, both per unit of the device base and 1/s) has the characteristic polynomial

    det(l^2 M + l D + K) = a4 l^4 + a3 l^3 + a2 l^2 + a1 l + a0

with, for 2x2 matrices (``adj([[a, b], [c, d]]) = [[d, -b], [-c, a]]``)::

    a4 = det M
    a3 = tr(adj(M) D)
    a2 = det D + tr(adj(M) K)
    a1 = tr(adj(D) K)
    a0 = det K

The paper prints ``tr(adj(M D))``, ``tr(adj(M K))`` and ``tr(adj(D K))``; that is wrong: for
diagonal ``M, D`` it gives ``M11 D11 + M22 D22`` instead of the correct ``M22 D11 + M11 D22``.
The formulas above follow from ``det(A + B) = det A + det B + tr(adj(A) B)`` for 2x2 matrices.

Roots are in 1/s (``l`` is the Laplace variable). A singular ``M`` (``a4 = 0``) lowers the degree:
the corresponding eigenvalues are infinite and are not returned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# det M is taken as exactly zero when it is within this many ulps of its own rounding error:
# a rank-deficient M (e.g. A A^T with A of rank 1) then gives no spurious ~1e16 root.
_DET_ROUNDING_ULPS = 4.0


def adjugate(A: np.ndarray) -> np.ndarray:
    """Adjugate of 2x2 matrices ``(..., 2, 2)``: ``[[d, -b], [-c, a]]``."""
    A = np.asarray(A, dtype=float)
    out = np.empty_like(A)
    out[..., 0, 0] = A[..., 1, 1]
    out[..., 0, 1] = -A[..., 0, 1]
    out[..., 1, 0] = -A[..., 1, 0]
    out[..., 1, 1] = A[..., 0, 0]
    return out


def _det(A: np.ndarray) -> np.ndarray:
    return A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]


def _tr_adj_prod(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``tr(adj(A) B)`` without forming the product."""
    return np.einsum("...ij,...ji->...", adjugate(A), B)


def qep_coefficients(M: np.ndarray, D: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Coefficients ``[a0, a1, a2, a3, a4]`` of ``det(l^2 M + l D + K)``, shape ``(..., 5)``.

    ``M, D, K``: ``(..., 2, 2)``, pu on the device base as in
    :class:`simcore.models.gsc.GSCParams`; leading axes broadcast. ``a4`` is set to exactly zero
    when ``det M`` is below its rounding error (a numerically singular ``M``).
    """
    M, D, K = np.broadcast_arrays(
        np.asarray(M, dtype=float), np.asarray(D, dtype=float), np.asarray(K, dtype=float)
    )
    if M.shape[-2:] != (2, 2):
        raise ValueError(f"M, D, K: expected shape (..., 2, 2), got {M.shape}")
    det_m = _det(M)
    scale = np.abs(M[..., 0, 0] * M[..., 1, 1]) + np.abs(M[..., 0, 1] * M[..., 1, 0])
    a4 = np.where(np.abs(det_m) <= _DET_ROUNDING_ULPS * np.finfo(float).eps * scale, 0.0, det_m)
    a3 = _tr_adj_prod(M, D)
    a2 = _det(D) + _tr_adj_prod(M, K)
    a1 = _tr_adj_prod(D, K)
    a0 = _det(K)
    return np.stack([a0, a1, a2, a3, a4], axis=-1)


def qep_roots(coefficients: np.ndarray) -> np.ndarray:
    """Finite roots (1/s, complex) of one device's polynomial ``[a0, a1, a2, a3, a4]``.

    Leading (highest-degree) zero coefficients are dropped, so a singular ``M`` gives fewer
    roots, all finite. Roots are sorted by real part, then imaginary part.
    Raises ``ValueError`` for a non-finite or identically zero polynomial.
    """
    a = np.asarray(coefficients, dtype=float)
    if a.shape != (5,):
        raise ValueError(f"coefficients: expected shape (5,) for one device, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"coefficients: entries must be finite, got {a.tolist()}")
    nonzero = np.nonzero(a)[0]
    if nonzero.size == 0:
        raise ValueError(
            "coefficients: det(l^2 M + l D + K) is identically zero (M, D, K share a null "
            "vector), so every l is an eigenvalue"
        )
    degree = int(nonzero[-1])
    roots = np.roots(a[: degree + 1][::-1]).astype(complex)
    return roots[np.lexsort((roots.imag, roots.real))]


@dataclass(frozen=True)
class QEPResult:
    """Characteristic polynomial ``[a0, a1, a2, a3, a4]`` and its finite roots (1/s)."""

    coefficients: np.ndarray  # (5,) [a0, a1, a2, a3, a4]
    roots: np.ndarray  # (n_roots,) complex, n_roots <= 4

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly: ``{"coefficients": [a0..a4], "roots": [[re, im], ...]}``."""
        return {
            "coefficients": [float(c) for c in self.coefficients],
            "roots": [[float(r.real), float(r.imag)] for r in self.roots],
        }


def device_qep(M: np.ndarray, D: np.ndarray, K: np.ndarray) -> QEPResult:
    """QEP of one device: ``M, D, K`` of shape ``(2, 2)``, pu on the device base."""
    for name, A in (("M", M), ("D", D), ("K", K)):
        if np.shape(A) != (2, 2):
            raise ValueError(f"{name}: expected shape (2, 2) for one device, got {np.shape(A)}")
    coefficients = qep_coefficients(M, D, K)
    return QEPResult(coefficients=coefficients, roots=qep_roots(coefficients))
