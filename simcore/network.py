"""Bus admittance matrix and the network's power injections with their polar Jacobian.

Convention: ``S_i = V_i conj(sum_j Y_ij V_j)`` is the complex power flowing from bus ``i`` into
the network (pu, system base), with ``V_i = v_i exp(j theta_i)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from simcore.case import Case
from simcore.jit import kernel, njit


@dataclass(frozen=True)
class Network:
    """Admittance matrix in COO form over a fixed pattern (outages keep the pattern)."""

    n_bus: int
    rows: np.ndarray  # (nnz,) bus positions i
    cols: np.ndarray  # (nnz,) bus positions j
    values: np.ndarray  # (nnz,) complex Y_ij, pu system base

    def dense(self) -> np.ndarray:
        y = np.zeros((self.n_bus, self.n_bus), dtype=complex)
        np.add.at(y, (self.rows, self.cols), self.values)
        return y

    def sparse(self, values: np.ndarray | None = None) -> sp.csr_matrix:
        """CSR matrix of ``values`` (default: the admittances) over the pattern."""
        values = self.values if values is None else values
        shape = (self.n_bus,) * 2
        key = self.rows.astype(np.int64) * self.n_bus + self.cols
        if key.size and np.all(key[1:] > key[:-1]):  # row by row, as build_network makes it
            indptr = np.zeros(self.n_bus + 1, dtype=np.int32)
            np.cumsum(np.bincount(self.rows, minlength=self.n_bus), out=indptr[1:])
            return sp.csr_matrix((values, self.cols.astype(np.int32), indptr), shape=shape)
        return sp.csr_matrix((values, (self.rows, self.cols)), shape=shape)

    @property
    def diagonal_positions(self) -> np.ndarray:
        """Position in ``values`` of each bus's diagonal entry, ``(n_bus,)``."""
        pos = np.full(self.n_bus, -1)
        diag = np.nonzero(self.rows == self.cols)[0]
        pos[self.rows[diag]] = diag
        return pos


ZERO_IMPEDANCE_X = 1e-4
"""pu reactance that a zero-impedance branch (``r = x = 0``) gets in the admittance matrix:
PSS/E's zero-impedance threshold ``THRSHZ``. (The power flow merges such buses instead.)"""


def series_impedance(case: Case) -> np.ndarray:
    """Series ``r + jx`` of every branch, ``(n_branch,)`` pu; jumpers get ``ZERO_IMPEDANCE_X``."""
    branch = case.arrays.branch
    z = np.empty(branch.shape[0], dtype=complex)
    z.real, z.imag = branch[:, 0], branch[:, 1]
    z[z == 0] = 1j * ZERO_IMPEDANCE_X
    return z


def reciprocal(z: np.ndarray) -> np.ndarray:
    """``1 / z`` elementwise for ``z != 0``, rounded as Python's complex division rounds it
    (Smith's method, dividing by the denominator; numpy's ``1 / z`` multiplies by its
    reciprocal, which can differ in the last bit)."""
    re, im = z.real, z.imag
    out = np.empty(z.shape, dtype=complex)
    big = np.abs(re) >= np.abs(im)
    ratio = im[big] / re[big]
    denom = re[big] + im[big] * ratio
    out.real[big] = 1.0 / denom
    out.imag[big] = (0.0 - ratio) / denom
    small = ~big
    ratio = re[small] / im[small]
    denom = re[small] * ratio + im[small]
    out.real[small] = (ratio + 0.0) / denom
    out.imag[small] = -1.0 / denom
    return out


def branch_admittances(case: Case, in_service: np.ndarray | None = None) -> tuple:
    """Per-branch (from, to, yff, yft, ytf, ytt); ``in_service`` overrides branch status.

    ``from, to`` are bus positions (read-only arrays shared with ``case.arrays``)."""
    arrays = case.arrays
    status = arrays.in_service if in_service is None else np.asarray(in_service, dtype=bool)
    ys = reciprocal(series_impedance(case))
    bc = arrays.branch[:, 2]
    tap = arrays.branch[:, 3] * np.exp(1j * np.deg2rad(arrays.branch[:, 4]))
    on = status.astype(float)
    ytt = on * (ys + 0.5j * bc)
    yff = ytt / (tap * np.conj(tap))
    yft = -on * ys / np.conj(tap)
    ytf = -on * ys / tap
    return arrays.from_pos, arrays.to_pos, yff, yft, ytf, ytt


def build_network(case: Case, in_service: np.ndarray | None = None) -> Network:
    """Ybus of ``case`` over a fixed pattern; ``in_service (n_branch,)`` overrides the status."""
    n = case.n_bus
    f, t, yff, yft, ytf, ytt = branch_admittances(case, in_service)
    diag = np.arange(n)
    shunt = np.zeros(n, dtype=complex)
    np.add.at(shunt, case.arrays.shunt_pos, case.arrays.shunt_y)
    rows = np.concatenate([diag, f, t, f, t])
    cols = np.concatenate([diag, f, t, t, f])
    vals = np.concatenate([shunt, yff, ytt, yft, ytf])
    # merge duplicates into one fixed pattern (structural zeros of open branches are kept)
    key = rows * n + cols
    uniq, inverse = np.unique(key, return_inverse=True)
    merged = np.zeros(uniq.size, dtype=complex)
    np.add.at(merged, inverse, vals)
    return Network(n_bus=n, rows=uniq // n, cols=uniq % n, values=merged)


def injections(net: Network, v: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Complex power into the network at each bus, ``(B, n_bus)``, pu system base."""
    V = v * np.exp(1j * theta)
    current = net.sparse() @ V.reshape(-1, net.n_bus).T
    return V * np.conj(current.T.reshape(V.shape))


def injection_jacobian(
    net: Network, v: np.ndarray, theta: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives of ``S`` over the pattern (``dS_i/dtheta_j``, ``dS_i/dv_j``) and ``S``.

    Returns ``(dS_dtheta, dS_dv, S)`` with the first two of shape ``(B, nnz)`` aligned with
    ``net.rows, net.cols``:  ``dS_i/dtheta_j = j S_i delta_ij - j V_i conj(Y_ij V_j)`` and
    ``dS_i/dv_j = V_i conj(Y_ij V_j) / v_j + delta_ij S_i / v_i``.
    """
    V = v * np.exp(1j * theta)
    term = V[..., net.rows] * np.conj(net.values * V[..., net.cols])
    S = injections(net, v, theta)
    diag = net.diagonal_positions
    d_theta = -1j * term
    d_v = term / v[..., net.cols]
    d_theta[..., diag] += 1j * S
    d_v[..., diag] += S / v
    return d_theta, d_v, S


# ---------------------------------------------------------------------------- kernels
# The dynamic simulation's network equations, once, for one realisation (the DAE's
# simcore.dae.NetworkModel over a batch, and the compiled Newton kernel simcore.compiled):
# ``y = [theta, v, ...]``, ``g (ny,)`` its residual; the admittance in CSR form over the fixed
# pattern of :class:`Network` (``indptr (n_bus + 1,)``, ``cols, gy, by (nnz,)``: column, real
# and imaginary part of each stored entry, row by row; ``diag (n_bus,)``: the position of each
# diagonal entry, -1 where none); ``work (4, n_bus)`` is scratch.


@kernel
def _voltages(y, nb, vr, vi):
    for i in range(nb):
        v = y[nb + i]
        th = y[i]
        vr[i] = v * np.cos(th)
        vi[i] = v * np.sin(th)


@kernel
def network_residual(y, nb, indptr, cols, gy, by, diag, work, g):
    """``g_P -= Re S``, ``g_Q -= Im S`` with ``S = V conj(Y V)``, ``V = v exp(j theta)``."""
    vr, vi = work[0], work[1]
    _voltages(y, nb, vr, vi)
    for i in range(nb):
        ir = 0.0
        ii = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j = cols[k]
            ir += gy[k] * vr[j] - by[k] * vi[j]
            ii += by[k] * vr[j] + gy[k] * vi[j]
        g[i] -= vr[i] * ir + vi[i] * ii
        g[nb + i] -= vi[i] * ir - vr[i] * ii


@kernel
def network_jacobian(y, nb, indptr, cols, gy, by, diag, work, vals):
    """``vals (4 nnz,)``: ``-dP/dtheta, -dQ/dtheta, -dP/dv, -dQ/dv`` over the pattern
    (:meth:`simcore.dae.NetworkModel.jacobian_positions`): ``dS_i/dtheta_j = j S_i delta_ij -
    j V_i conj(Y_ij V_j)``, ``dS_i/dv_j = V_i conj(Y_ij V_j) / v_j + delta_ij S_i / v_i``."""
    vr, vi, inv = work[0], work[1], work[2]
    _voltages(y, nb, vr, vi)
    for i in range(nb):
        inv[i] = 1.0 / y[nb + i]
    K = cols.shape[0]
    for i in range(nb):
        ir = 0.0
        ii = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j = cols[k]
            # term = V_i conj(Y_ij V_j) = (vr_i + j vi_i)(cr - j ci), Y_ij V_j = cr + j ci
            cr = gy[k] * vr[j] - by[k] * vi[j]
            ci = by[k] * vr[j] + gy[k] * vi[j]
            ir += cr
            ii += ci
            t_re = vr[i] * cr + vi[i] * ci
            t_im = vi[i] * cr - vr[i] * ci
            vals[k] = -t_im  # -Re(-j term)
            vals[K + k] = t_re  # -Im(-j term)
            vals[2 * K + k] = -t_re * inv[j]
            vals[3 * K + k] = -t_im * inv[j]
        k = diag[i]
        if k >= 0:
            s_re = vr[i] * ir + vi[i] * ii  # S_i = V_i conj(I_i)
            s_im = vi[i] * ir - vr[i] * ii
            vals[k] += s_im  # -Re(j S)
            vals[K + k] -= s_re  # -Im(j S)
            vals[2 * K + k] -= s_re * inv[i]
            vals[3 * K + k] -= s_im * inv[i]


@njit
def _residual_batch(Y, nb, indptr, cols, gy, by, diag, work, G):
    for i in range(Y.shape[0]):
        network_residual(Y[i], nb, indptr, cols, gy, by, diag, work, G[i])


@njit
def _jacobian_batch(Y, nb, indptr, cols, gy, by, diag, work, vals):
    for i in range(Y.shape[0]):
        network_jacobian(Y[i], nb, indptr, cols, gy, by, diag, work, vals[i])
