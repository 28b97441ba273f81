"""KLU (SuiteSparse's sparse LU for circuit matrices) through kvxopt, the binding ANDES uses.

One :class:`KLUPattern` per compressed-sparse-column (CSC) pattern holds the symbolic analysis
(BTF + AMD ordering), done once; :meth:`KLUPattern.factor` makes a numeric factorisation for
each matrix of that pattern and :meth:`KLUPattern.solve` solves with it. Used by the sparse
integrator path (simcore.linsolve), the power flow (simcore.powerflow.jacobian) and the dense
state matrix of the small-signal analysis (simcore.eigs_sparse, :func:`solve_columns`); all
fall back to SuperLU (scipy) where kvxopt does not import (:func:`available`).
"""

from __future__ import annotations

import numpy as np

try:
    from kvxopt import klu as _klu
    from kvxopt import matrix as _matrix
    from kvxopt import spmatrix as _spmatrix
except ImportError:  # pragma: no cover - kvxopt is a dependency; exercised by a forced test
    _klu = None


def available() -> bool:
    """Whether the kvxopt binding imports."""
    return _klu is not None


class KLUPattern:
    """The symbolic analysis of one square CSC pattern (``indices``, ``indptr``: sorted rows
    per column, no duplicates), and a right-hand-side buffer shared by its solves."""

    def __init__(self, indices: np.ndarray, indptr: np.ndarray, n: int):
        if _klu is None:
            raise RuntimeError("KLU needs kvxopt, which does not import")
        cols = np.repeat(np.arange(n), np.diff(indptr))
        self._K = _spmatrix(1.0, np.asarray(indices).tolist(), cols.tolist(), (n, n))
        self._symbolic = _klu.symbolic(self._K)
        self._rhs = _matrix(0.0, (n, 1))
        self._rhs_view = np.asarray(self._rhs).reshape(n)  # shares kvxopt's buffer

    def factor(self, values: np.ndarray) -> object | None:
        """Numeric factors of the matrix with CSC ``values (nnz,)``; None where it is singular
        or not finite."""
        if not np.all(np.isfinite(values)):
            return None
        self._K.V = _matrix(np.ascontiguousarray(values, dtype=float))
        try:
            return _klu.numeric(self._K, self._symbolic)
        except ArithmeticError:  # singular
            return None

    def solve_many(self, numeric: object, rhs: np.ndarray) -> np.ndarray:
        """``A^-1 rhs`` for ``rhs (n, m)``: every column in one call (KLU solves them four at
        a time)."""
        B = _matrix(np.asfortranarray(rhs, dtype=float))
        _klu.solve(self._K, self._symbolic, numeric, B)
        return np.asarray(B)

    def solve(self, numeric: object, rhs: np.ndarray, out: np.ndarray | None = None
              ) -> np.ndarray:
        """``A^-1 rhs`` with the factors ``numeric`` of ``A``, into ``out`` (a new array when
        None)."""
        self._rhs_view[:] = rhs
        _klu.solve(self._K, self._symbolic, numeric, self._rhs)
        if out is None:
            return self._rhs_view.copy()
        out[...] = self._rhs_view
        return out


def solve_columns(A, rhs: np.ndarray) -> np.ndarray | None:
    """``A^-1 rhs`` for a square scipy sparse ``A`` and a dense ``rhs (n, m)`` (one KLU
    factorisation, every column in one call); None where ``A`` is singular."""
    A = A.tocsc(copy=True)
    A.sum_duplicates()
    A.sort_indices()
    pattern = KLUPattern(A.indices, A.indptr, A.shape[0])
    numeric = pattern.factor(A.data)
    return None if numeric is None else pattern.solve_many(numeric, rhs)
