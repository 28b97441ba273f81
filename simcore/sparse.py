"""Sparse Jacobians over a fixed pattern: positions computed once, values assembled in place.

The models return their Jacobian as :class:`~simcore.dae.Block` s whose positions
``(rows, cols)`` do not change between evaluations (only their values do). A
:class:`JacobianPattern` computes, once per pattern, the compressed-sparse-column (CSC) structure
of ``[[fx, fy], [gx, gy]]`` (the union of every block's positions plus the whole diagonal, so
that the iteration matrix ``T - h/2 fx`` and the pivots of an LU factorisation always have a
slot) and, for each block, the indices of its entries in the CSC value array. Assembling is
then one scatter-add per block into ``data (b, nnz)``: no COO -> CSC conversion per refresh.

Values equal :func:`simcore.system.assemble_dense` bit for bit: the same additions in the same
order (blocks in order, starting from zero).

The pattern is shared by every realisation of a batch and by every refresh; an event that
changes the blocks' positions (rare: outages keep the network's pattern) gives a new pattern,
detected by :meth:`JacobianPattern.matches`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

if TYPE_CHECKING:  # annotations only: simcore.dae imports this module (sparse networks)
    from simcore.dae import Block


class JacobianPattern:
    """CSC structure of an ``n x n`` Jacobian and each block's positions in its value array."""

    def __init__(self, blocks: list[Block], n: int, row_pairs: np.ndarray | None = None):
        """``row_pairs (p, 2)`` (optional): pairs of rows ``(a, b)`` that get the union of both
        patterns and the slots ``(a, b), (b, a)`` (for a 2x2 rotation of the two rows)."""
        keys = [blk.cols.astype(np.int64) * n + blk.rows.astype(np.int64) for blk in blocks]
        diag = np.arange(n, dtype=np.int64) * (n + 1)
        uniq = np.unique(np.concatenate([*keys, diag]))
        pairs = np.zeros((0, 2), dtype=np.int64) if row_pairs is None else np.asarray(
            row_pairs, dtype=np.int64).reshape(-1, 2)
        if pairs.size:
            partner = np.full(n, -1, dtype=np.int64)
            partner[pairs[:, 0]], partner[pairs[:, 1]] = pairs[:, 1], pairs[:, 0]
            rows, cols = uniq % n, uniq // n
            hit = partner[rows] >= 0
            cross = np.concatenate([pairs[:, 1] * n + pairs[:, 0], pairs[:, 0] * n + pairs[:, 1]])
            uniq = np.unique(np.concatenate([uniq, cols[hit] * n + partner[rows[hit]], cross]))
        self.row_pairs = pairs
        self.n = n
        self.nnz = int(uniq.size)
        self.indices = (uniq % n).astype(np.int32)  # row of each stored entry
        cols = uniq // n
        self.indptr = np.searchsorted(cols, np.arange(n + 1)).astype(np.int32)
        self.positions = [np.searchsorted(uniq, k) for k in keys]  # per block, into data
        self.diagonal = np.searchsorted(uniq, diag)  # (n,) position of entry (i, i)
        self._uniq = uniq
        self._rows = [blk.rows for blk in blocks]
        self._cols = [blk.cols for blk in blocks]

    def position(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Positions in the value array of entries ``(rows, cols)`` (all in the pattern)."""
        key = np.asarray(cols, dtype=np.int64) * self.n + np.asarray(rows, dtype=np.int64)
        pos = np.searchsorted(self._uniq, key)
        if not np.array_equal(self._uniq[np.minimum(pos, self.nnz - 1)], key):
            raise KeyError("entries outside the pattern")
        return pos

    def matches(self, blocks: list[Block], row_pairs: np.ndarray | None = None) -> bool:
        """Whether ``blocks`` have the positions this pattern was built from (same arrays:
        a cheap identity test; else an element-wise comparison), with the same row pairs."""
        pairs = np.zeros((0, 2), dtype=np.int64) if row_pairs is None else np.asarray(
            row_pairs, dtype=np.int64).reshape(-1, 2)
        if len(blocks) != len(self._rows) or not np.array_equal(pairs, self.row_pairs):
            return False
        for blk, r, c in zip(blocks, self._rows, self._cols, strict=True):
            if blk.rows is r and blk.cols is c:
                continue
            if not (np.array_equal(blk.rows, r) and np.array_equal(blk.cols, c)):
                return False
        return True

    def assemble(self, blocks: list[Block], b: int) -> np.ndarray:
        """The CSC values ``(b, nnz)`` of the Jacobian given by ``blocks`` (same order)."""
        data = np.zeros((b, self.nnz))
        for blk, pos in zip(blocks, self.positions, strict=True):
            data[:, pos] += blk.values  # positions never repeat within a block
        return data

    def csc(self, data: np.ndarray) -> sp.csc_matrix:
        """One realisation's values ``(nnz,)`` as a scipy CSC matrix (sorted, no duplicates)."""
        A = sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
        A.has_sorted_indices = True
        return A

    def dense(self, data: np.ndarray) -> np.ndarray:
        """``(b, n, n)`` from ``data (b, nnz)`` (for tests and small systems)."""
        out = np.zeros((data.shape[0], self.n * self.n))
        rows = self.indices.astype(np.int64)
        cols = np.repeat(np.arange(self.n), np.diff(self.indptr))
        out[:, rows * self.n + cols] = data
        return out.reshape(data.shape[0], self.n, self.n)


@dataclass
class SparseJacobian:
    """Jacobians of ``b`` realisations over one pattern: ``data[k]`` are the CSC values of
    realisation ``k``."""

    pattern: JacobianPattern
    data: np.ndarray  # (b, nnz)

    def matrix(self, k: int) -> sp.csc_matrix:
        return self.pattern.csc(self.data[k])


class IterationPattern:
    """The trapezoidal iteration matrix ``[[U^T (T - c fx), -c U^T fy], [gx, gy]]`` over a
    Jacobian pattern. ``U`` rotates the rows of the pattern's row pairs by 2x2 blocks
    (identity elsewhere), ``U^T T`` is given by its diagonal ``(b, nx)`` and, on the pairs,
    its 2x2 blocks; ``c (b, nx)`` is the weight of ``f`` per (rotated) row (``h/2`` or 1, see
    simcore.integrate.MassRows). Without pairs this is the dense integrator's arithmetic (each
    ``f`` entry times ``-c``, then ``T`` added on the diagonal), bit for bit."""

    def __init__(self, pattern: JacobianPattern, nx: int):
        self.pattern = pattern
        self.f_entries = np.nonzero(pattern.indices < nx)[0]  # entries in the f rows
        self.f_rows = pattern.indices[self.f_entries].astype(np.intp)
        self.t_pos = pattern.diagonal[:nx]
        pairs = pattern.row_pairs
        self.pairs = pairs
        if pairs.size:  # every entry of a row a, and the entry of its partner b in that column
            n = pattern.n
            partner = np.full(n, -1, dtype=np.int64)
            partner[pairs[:, 0]] = pairs[:, 1]
            which = np.full(n, -1, dtype=np.int64)
            which[pairs[:, 0]] = np.arange(pairs.shape[0])
            rows = pattern.indices.astype(np.int64)
            cols = np.repeat(np.arange(n), np.diff(pattern.indptr))
            first = np.nonzero(partner[rows] >= 0)[0]  # entries (a, c)
            self.pos_a = first
            self.pos_b = pattern.position(partner[rows[first]], cols[first])  # (b, c)
            self.pair_of = which[rows[first]]
            self.pos_ab = pattern.position(pairs[:, 0], pairs[:, 1])
            self.pos_ba = pattern.position(pairs[:, 1], pairs[:, 0])

    def assemble(self, data: np.ndarray, neg_cf: np.ndarray, T: np.ndarray,
                 Ut: np.ndarray | None = None, T_pairs: np.ndarray | None = None
                 ) -> np.ndarray:
        """In place on the Jacobian values ``data (b, nnz)``: ``neg_cf = -c`` and the diagonal
        of ``U^T T`` both ``(b, nx)``; with row pairs also ``U^T (b, p, 2, 2)`` and ``U^T T`` on
        the pairs ``(b, p, 2, 2)``. Returns ``data``."""
        if self.pairs.size:
            U = Ut[:, self.pair_of]
            ja, jb = data[:, self.pos_a], data[:, self.pos_b]
            data[:, self.pos_a] = U[..., 0, 0] * ja + U[..., 0, 1] * jb
            data[:, self.pos_b] = U[..., 1, 0] * ja + U[..., 1, 1] * jb
        data[:, self.f_entries] *= neg_cf[:, self.f_rows]
        data[:, self.t_pos] += T
        if self.pairs.size:
            data[:, self.pos_ab] += T_pairs[..., 0, 1]
            data[:, self.pos_ba] += T_pairs[..., 1, 0]
        return data
