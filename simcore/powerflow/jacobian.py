"""The reduced power-flow Jacobian for one :class:`~simcore.powerflow.controls.Structure`,
assembled by one sparse product per iteration, and its linear solve.

The derivatives of the injections over the network pattern (``dS/dtheta``, ``dS/dv``, see
:func:`simcore.network.injection_jacobian`) are stacked as ``D = [Re dS/dtheta, Re dS/dv,
Im dS/dtheta, Im dS/dv]``; the Jacobian's CSC values are ``A @ D`` with ``A`` built once per
structure (one 1 per P and Q entry, two weights per entry of a sharing row). Systems with
fewer than ``SMALL_SYSTEM`` unknowns are solved by SuperLU (``scipy.sparse.linalg.spsolve``),
larger ones by KLU (``kvxopt``, symbolic factorisation reused across iterations) when it is
installed, else by SuperLU.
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
        col_of_theta = np.full(n, -1)
        col_of_theta[st.theta_cols] = np.arange(n_th)
        col_of_v = np.full(n, -1)
        col_of_v[st.v_cols] = n_th + np.arange(st.v_cols.size)
        row_of_p = np.full(n, -1)
        row_of_p[st.p_rows] = np.arange(n_p)
        row_of_q = np.full(n, -1)
        row_of_q[st.q_rows] = n_p + np.arange(n_q)
        k = np.arange(nnz)
        rows, cols, src, coef = [], [], [], []

        def add(row_map, col_map, offset, sel=None, rows_out=None, weight=1.0):
            r = row_map[net.rows] if rows_out is None else rows_out
            c = col_map[net.cols]
            ok = (r >= 0) & (c >= 0) if sel is None else sel & (c >= 0)
            rows.append(r[ok])
            cols.append(c[ok])
            src.append(offset * nnz + k[ok])
            coef.append(np.broadcast_to(weight, k.shape)[ok])

        for row_map, block in ((row_of_p, 0), (row_of_q, 2)):
            add(row_map, col_of_theta, block)
            add(row_map, col_of_v, block + 1)
        if st.share_bus.size:  # row n_p + n_q + s: dQ_b - ratio dQ_0 over the Q blocks
            share_row = np.full(n, -1)
            ref_rows: dict[int, list[tuple[int, float]]] = {}
            for s, (b, b0, ratio) in enumerate(zip(st.share_bus, st.share_ref,
                                                   st.share_ratio, strict=True)):
                share_row[b] = n_p + n_q + s
                ref_rows.setdefault(int(b0), []).append((n_p + n_q + s, -float(ratio)))
            for col_map, block in ((col_of_theta, 2), (col_of_v, 3)):
                r = share_row[net.rows]
                add(share_row, col_map, block, sel=r >= 0, rows_out=r)
                for b0, targets in ref_rows.items():
                    for row, weight in targets:
                        sel = net.rows == b0
                        add(share_row, col_map, block, sel=sel,
                            rows_out=np.full(nnz, row), weight=weight)
        rows_a, cols_a = np.concatenate(rows), np.concatenate(cols)
        src_a, coef_a = np.concatenate(src), np.concatenate(coef)
        m = n_p + n_q + st.share_bus.size
        self.shape = (m, n_th + st.v_cols.size)
        if self.shape[0] != self.shape[1]:
            raise SingularJacobianError(f"{self.shape[0]} equations for {self.shape[1]} unknowns")
        # canonical CSC order: by column, then row; duplicates (sharing rows) merge
        key = cols_a.astype(np.int64) * m + rows_a
        uniq, entry = np.unique(key, return_inverse=True)
        self.indices = (uniq % m).astype(np.int32)
        self.indptr = np.searchsorted(uniq // m, np.arange(self.shape[1] + 1)).astype(np.int32)
        self.assemble_op = sp.csr_matrix((coef_a, (entry, src_a)), shape=(uniq.size, 4 * nnz))
        self._klu: klu.KLUPattern | None = None  # symbolic analysis, made at the first solve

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
                self._klu = klu.KLUPattern(self.indices, self.indptr, self.shape[0])
            numeric = self._klu.factor(jac.data)
            if numeric is None:
                raise SingularJacobianError("KLU: the Jacobian is singular or not finite")
            dx = self._klu.solve(numeric, rhs)
        if not np.all(np.isfinite(dx)):
            raise SingularJacobianError("the solution is not finite")
        return dx
