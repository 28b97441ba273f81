"""Linear-solver layer of the integrator: one interface, dense batched backend.

The integrator only calls :meth:`factorize` and :meth:`solve`; matrices arrive as Jacobian
blocks (see simcore.dae), so a sparse backend (one symbolic pattern, a factorisation per
realisation) can replace :class:`DenseBatchedSolver` without touching any model.
"""

from __future__ import annotations

import contextlib
from typing import Protocol

import numpy as np


class LinearSolver(Protocol):
    def factorize(self, A: np.ndarray) -> object: ...

    def solve(self, factor: object, rhs: np.ndarray) -> np.ndarray: ...


class DenseBatchedSolver:
    """Stores the inverse of each ``(N, N)`` matrix: for the small dense systems of a batch,
    ``inv`` + a batched matrix-vector product beats an LU solve per Newton iteration."""

    def factorize(self, A: np.ndarray) -> np.ndarray:
        """Inverse of ``A`` ``(b, N, N)``; singular matrices give NaN rows, not an exception."""
        try:
            return np.linalg.inv(A)
        except np.linalg.LinAlgError:
            out = np.full_like(A, np.nan)
            for k in range(A.shape[0]):
                with contextlib.suppress(np.linalg.LinAlgError):
                    out[k] = np.linalg.inv(A[k])
            return out

    def solve(self, factor: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``A^-1 rhs`` for ``rhs (b, N)``: a batched matrix-vector product (``factor`` may also
        be a wider operator, ``(b, N_r, N)``, see simcore.reduction)."""
        return np.einsum("bij,bj->bi", factor, rhs)
