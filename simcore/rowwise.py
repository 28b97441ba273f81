"""Row-wise min/max over the few columns of a batch ``(b, k)``, faster than numpy's own.

numpy reduces along a short last axis row by row (tens of ns per row, ~50 us for b = 1024 and
any small k); reducing the transposed copy along its first axis vectorises over the rows.
Min, max and the logical reductions are exact, so the values (NaN included) are those of
``np.min(a, axis=1)`` etc.
"""

from __future__ import annotations

import numpy as np

TRANSPOSE_ABOVE = 32  # rows: below, numpy's own reduction is as fast


def row_reduce(ufunc: np.ufunc, a: np.ndarray) -> np.ndarray:
    """``ufunc.reduce(a, axis=1)`` for ``a (b, k)``; ``ufunc`` must be exact and order-free
    (``np.minimum``, ``np.maximum``, ``np.logical_and``, ``np.logical_or``)."""
    if a.shape[0] < TRANSPOSE_ABOVE:
        return ufunc.reduce(a, axis=1)
    return ufunc.reduce(np.ascontiguousarray(a.T), axis=0)


def row_max(a: np.ndarray) -> np.ndarray:
    """``np.max(a, axis=1)``."""
    return row_reduce(np.maximum, a)


def row_min(a: np.ndarray) -> np.ndarray:
    """``np.min(a, axis=1)``."""
    return row_reduce(np.minimum, a)


def row_all(a: np.ndarray) -> np.ndarray:
    """``np.all(a, axis=1)`` of a boolean ``a``."""
    return row_reduce(np.logical_and, a)
