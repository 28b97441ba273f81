"""The reduced power-flow Jacobian for one :class:`~simcore.powerflow.controls.Structure`,
assembled by one sparse product per iteration, and its linear solve.

The derivatives of the injections over the network pattern (``dS/dtheta``, ``dS/dv``, see
:func:`simcore.network.injection_jacobian`) are stacked as ``D = [Re dS/dtheta, Re dS/dv,
Im dS/dtheta, Im dS/dv]``; the Jacobian's CSC values are ``A @ D`` with ``A`` built once per
structure (one 1 per P and Q entry, two weights per entry of a sharing row). Systems with
fewer than ``SMALL_SYSTEM`` unknowns are solved by SuperLU (``scipy.sparse.linalg.spsolve``),
larger ones by KLU (:mod:`simcore.klu`: symbolic analysis once per structure, later
iterations refactor the first factorisation's pivots) when it is installed, else by SuperLU.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from simcore import klu
from simcore.network import Network
from simcore.powerflow.controls import Structure

SMALL_SYSTEM = 100

class SingularJacobianError(ArithmeticError):
    """The Jacobian could not be factorised."""


class Assembler:
    """Jacobian pattern, assembly operator and solver state for one structure."""

    def __init__(self, net: Network, st: Structure):
        n, nnz = net.n_bus, net.rows.size
        n_th, n_p, n_q = st.theta_cols.size, st.p_rows.size, st.q_rows.size
        m = n_p + n_q + st.share_bus.size
        self.shape = (m, n_th + st.v_cols.size)
        if self.shape[0] != self.shape[1]:
            raise SingularJacobianError(f"{self.shape[0]} equations for {self.shape[1]} unknowns")
        col_of_theta = np.full(n, -1)
        col_of_theta[st.theta_cols] = np.arange(n_th)
        col_of_v = np.full(n, -1)
        col_of_v[st.v_cols] = n_th + np.arange(st.v_cols.size)
        row_of_p = np.full(n, -1)
        row_of_p[st.p_rows] = np.arange(n_p)
        row_of_q = np.full(n, -1)
        row_of_q[st.q_rows] = n_p + np.arange(n_q)
        # the admittance pattern by column, then row: every list below is then in column order
        k = np.argsort(net.cols.astype(np.int64) * n + net.rows, kind="stable")
        bus_i, bus_j = net.rows[k], net.cols[k]
        rows, cols, src, coef = [], [], [], []

        def add(r: np.ndarray, col_map: np.ndarray, block: int, weight: float = 1.0,
                sel: np.ndarray | None = None) -> None:
            c = col_map[bus_j]
            ok = (r >= 0) & (c >= 0) if sel is None else sel & (c >= 0)
            rows.append(r[ok] if r.shape else np.full(np.count_nonzero(ok), r))
            cols.append(c[ok])
            src.append(block * nnz + k[ok])
            coef.append(np.full(np.count_nonzero(ok), weight))

        for row_map, block in ((row_of_p, 0), (row_of_q, 2)):
            add(row_map[bus_i], col_of_theta, block)
            add(row_map[bus_i], col_of_v, block + 1)
        if st.share_bus.size:  # row n_p + n_q + s: dQ_b - ratio dQ_0 over the Q blocks
            share_row = np.full(n, -1)
            share_row[st.share_bus] = n_p + n_q + np.arange(st.share_bus.size)
            for col_map, block in ((col_of_theta, 2), (col_of_v, 3)):
                add(share_row[bus_i], col_map, block)
                for s, (b0, ratio) in enumerate(zip(st.share_ref, st.share_ratio, strict=True)):
                    add(np.array(n_p + n_q + s), col_map, block, -float(ratio),
                        sel=bus_i == b0)
        rows_a, cols_a = np.concatenate(rows), np.concatenate(cols)
        # canonical CSC order: by column, then row (a stable sort of a few sorted runs);
        # duplicates (sharing rows) merge
        key = cols_a.astype(np.int64) * m + rows_a
        order = np.argsort(key, kind="stable")
        key_s = key[order]
        first = np.ones(key_s.size, dtype=bool)
        first[1:] = key_s[1:] != key_s[:-1]
        starts = np.nonzero(first)[0]
        self.indices = rows_a[order[starts]].astype(np.int32)
        self.indptr = np.zeros(self.shape[1] + 1, dtype=np.int32)
        np.cumsum(np.bincount(cols_a[order[starts]], minlength=self.shape[1]),
                  out=self.indptr[1:])
        self.assemble_op = sp.csr_matrix(
            (np.concatenate(coef)[order], np.concatenate(src)[order],
             np.append(starts, key_s.size)), shape=(starts.size, 4 * nnz))
        self.assemble_op.sort_indices()  # duplicates summed in source order
        self._klu: klu.KLUPattern | None = None  # symbolic analysis, made at the first solve
        self._numeric: object | None = None  # the last factors, refactored for the next

    def matrix(self, d_theta: np.ndarray, d_v: np.ndarray) -> sp.csc_matrix:
        """The Jacobian from the pattern derivatives ``(nnz,)`` complex."""
        flat = np.concatenate([d_theta.real, d_v.real, d_theta.imag, d_v.imag])
        return sp.csc_matrix((self.assemble_op @ flat, self.indices, self.indptr),
                             shape=self.shape)

    def solve(self, jac: sp.csc_matrix, rhs: np.ndarray) -> np.ndarray:
        """``jac^-1 rhs``; raises :class:`SingularJacobianError`."""
        if self.shape[0] < SMALL_SYSTEM or not klu.available():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", spla.MatrixRankWarning)
                try:
                    dx = spla.spsolve(jac, rhs)
                except RuntimeError as exc:  # "Factor is exactly singular"
                    raise SingularJacobianError(str(exc)) from None
        else:
            if self._klu is None:
                self._klu = klu.KLUPattern(self.indices, self.indptr, self.shape[0],
                                             refactorable=True)
            numeric = self._klu.factor(jac.data) if self._numeric is None else \
                self._klu.refactor(self._numeric, jac.data)
            self._numeric = numeric
            if numeric is None:
                raise SingularJacobianError("KLU: the Jacobian is singular or not finite")
            dx = self._klu.solve(numeric, rhs)
        if not np.all(np.isfinite(dx)):
            raise SingularJacobianError("the solution is not finite")
        return dx
