"""Linear-solver layer of the integrator: a dense batched backend and a sparse one.

The integrator only calls :meth:`factorize` and :meth:`solve`; matrices arrive as Jacobian
blocks (see simcore.dae), so a sparse backend (one symbolic pattern, a factorisation per
realisation) can replace :class:`DenseBatchedSolver` without touching any model.
"""

from __future__ import annotations

import contextlib
from typing import Protocol

import numpy as np

from simcore import klu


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


# ----------------------------------------------------------------------------- sparse
SPARSE_BACKENDS = ("klu", "superlu")


def klu_available() -> bool:
    return klu.available()


class SparseLUSolver:
    """LU factors of one sparse matrix per realisation, over a fixed CSC pattern
    (simcore.sparse.JacobianPattern).

    ``klu`` (default when kvxopt imports): one symbolic analysis (BTF + AMD ordering) per
    pattern, shared by every realisation and every refresh, then a numeric factorisation per
    realisation. ``superlu`` (scipy.sparse.linalg.splu, always there): a full factorisation per
    realisation (no symbolic reuse), three to five times slower on the grids measured in
    docs/model.md; the fallback when kvxopt does not import. Singular matrices give a ``None``
    factor and NaN solutions, as the dense backend."""

    def __init__(self, backend: str | None = None):
        backend = backend or ("klu" if klu_available() else "superlu")
        if backend not in SPARSE_BACKENDS:
            raise ValueError(f"backend: {backend!r} is not one of {SPARSE_BACKENDS}")
        if backend == "klu" and not klu_available():
            raise ValueError("backend: 'klu' needs kvxopt, which does not import")
        self.backend = backend
        self._pattern = None  # the pattern ``_klu`` belongs to
        self._klu: klu.KLUPattern | None = None

    def _prepare(self, pattern) -> None:
        if pattern is not self._pattern:
            self._klu = klu.KLUPattern(pattern.indices, pattern.indptr, pattern.n)
            self._pattern = pattern

    def factorize(self, pattern, data: np.ndarray) -> np.ndarray:
        """Factors ``(b,)`` (object array) of the matrices with CSC values ``data (b, nnz)``."""
        out = np.empty(data.shape[0], dtype=object)
        if self.backend == "superlu":
            import scipy.sparse.linalg as spla

            for k in range(data.shape[0]):
                try:
                    out[k] = spla.splu(pattern.csc(data[k]), permc_spec="COLAMD")
                except RuntimeError:  # exactly singular
                    out[k] = None
            return out
        self._prepare(pattern)
        for k in range(data.shape[0]):
            out[k] = self._klu.factor(data[k])
        return out

    def solve(self, factors: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``A_k^-1 rhs_k`` for every realisation ``k``: ``rhs (b, n)``."""
        out = np.empty_like(rhs)
        for k in range(rhs.shape[0]):
            F = factors[k]
            if F is None:
                out[k] = np.nan
            elif self.backend == "superlu":
                out[k] = F.solve(rhs[k])
            else:
                self._klu.solve(F, rhs[k], out[k])
        return out
