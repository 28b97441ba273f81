"""Compiled Newton kernel (numba) for the campaign workload: network + GSC converters + ZIP loads.

The numpy integrator (simcore.integrate) works on whole batches: every Newton pass costs tens
of array operations whatever the number of realisations still iterating, and the hard ones set
the number of passes. This kernel runs the same Newton iteration one realisation at a time in
compiled code: the residual, the Jacobian, an LU factorisation with partial pivoting and the
solves are loops over a few dozen numbers, so a realisation costs what its own iterations cost.

It is a second implementation of the same equations (simcore.models.gsc, simcore.models.loads,
simcore.dae.NetworkModel) and of the same Newton rules (TrapezoidIntegrator._newton_impl): the
tests compare residuals and Jacobians with the numpy models at random points, and runs with both
back-ends. Systems with any other model, extra algebraic variables or a non-diagonal mass matrix
use the numpy path (:func:`kernel_for` returns None).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.jit import available, numba
from simcore.jit import njit as _njit
from simcore.models.gsc import gsc_jacobian, gsc_residual
from simcore.models.loads import zip_jacobian, zip_residual

SUPPORTED_MODELS = {"gsc", "zip_load"}


# ---------------------------------------------------------------------------- equations
# ``sysargs = (nx, nb, G, Bm, gsc, gsc_rows, gsc_cols, ld, ld_rows, ld_cols)``: the network's
# dense ``G + j Bm``, then per model its kernel parameters (``Model.kernel_params()``) and the
# positions of its Jacobian values (``Model.jacobian_positions()``); see :class:`KernelArrays`.
@_njit
def _residual(b, z, x0, fterm, h, sysargs, t_diag, alg, r, fr, work):
    """Step residual ``r (N,)`` and ``f (nx,)`` of realisation ``b`` at ``z (N,)``;
    ``work (2 n_bus,)`` is scratch."""
    nx, nb, G, Bm, gsc, _, _, ld, _, _ = sysargs
    N = z.shape[0]
    for i in range(N):
        r[i] = 0.0
    for i in range(nx):
        fr[i] = 0.0
    g = r[nx:]
    # network: g_P -= Re(V conj(Y V)), g_Q -= Im(...)
    vr = work[:nb]
    vi = work[nb:]
    for i in range(nb):
        v = z[nx + nb + i]
        th = z[nx + i]
        vr[i] = v * np.cos(th)
        vi[i] = v * np.sin(th)
    for i in range(nb):
        ir = 0.0
        ii = 0.0
        for j in range(nb):
            ir += G[i, j] * vr[j] - Bm[i, j] * vi[j]
            ii += Bm[i, j] * vr[j] + G[i, j] * vi[j]
        g[i] -= vr[i] * ir + vi[i] * ii
        g[nb + i] -= vi[i] * ir - vr[i] * ii
    x = z[:nx]
    y = z[nx:]
    gsc_residual(b, x, y, *gsc, fr, g)
    zip_residual(b, y, *ld, g)
    # step rows: T (x - x0) - c f - fterm
    for i in range(nx):
        cf = 1.0 if alg[b, i] else 0.5 * h
        r[i] = t_diag[b, i] * (z[i] - x0[i]) - cf * fr[i] - fterm[i]


@_njit
def _scatter(rows, cols, vals, J):
    """``J[rows, cols] += vals`` (positions may repeat)."""
    for k in range(rows.shape[0]):
        J[rows[k], cols[k]] += vals[k]


@_njit
def _jacobian(b, z, sysargs, J, gsc_vals, ld_vals):
    """Dense ``[[f_x, f_y], [g_x, g_y]]`` ``(N, N)`` of realisation ``b`` at ``z``;
    ``gsc_vals, ld_vals`` are scratch of the models' Jacobian sizes."""
    nx, nb, G, Bm, gsc, gsc_rows, gsc_cols, ld, ld_rows, ld_cols = sysargs
    N = z.shape[0]
    for i in range(N):
        for j in range(N):
            J[i, j] = 0.0
    V = np.empty(nb, dtype=np.complex128)
    S = np.empty(nb, dtype=np.complex128)
    for i in range(nb):
        V[i] = z[nx + nb + i] * np.exp(1j * z[nx + i])
    for i in range(nb):
        cur = 0j
        for j in range(nb):
            cur += (G[i, j] + 1j * Bm[i, j]) * V[j]
        S[i] = V[i] * np.conj(cur)
    for i in range(nb):
        for j in range(nb):
            y = G[i, j] + 1j * Bm[i, j]
            if y == 0:
                continue
            term = V[i] * np.conj(y * V[j])
            d_th = -1j * term
            d_v = term / z[nx + nb + j]
            if i == j:
                d_th += 1j * S[i]
                d_v += S[i] / z[nx + nb + i]
            J[nx + i, nx + j] -= d_th.real
            J[nx + nb + i, nx + j] -= d_th.imag
            J[nx + i, nx + nb + j] -= d_v.real
            J[nx + nb + i, nx + nb + j] -= d_v.imag
    x = z[:nx]
    y = z[nx:]
    gsc_jacobian(b, x, y, *gsc, gsc_vals)
    _scatter(gsc_rows, gsc_cols, gsc_vals, J)
    if ld_rows.shape[0]:
        zip_jacobian(b, y, *ld, ld_vals)
        _scatter(ld_rows, ld_cols, ld_vals, J)


# ---------------------------------------------------------------------------- linear algebra
@_njit
def _lu_factor(A, piv):
    """LU with partial pivoting in place; False when a pivot is zero or not finite."""
    n = A.shape[0]
    for k in range(n):
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > best:
                best = abs(A[i, k])
                p = i
        if not (best > 0.0) or not np.isfinite(best):
            return False
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] * inv
            A[i, k] = f
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
    return True


@_njit
def _invert(A, piv, X):
    """``X = A^-1`` from the LU factors in ``A`` (see :func:`_lu_factor`): row operations on
    the permuted identity, skipping the zero multipliers (the factors are sparse)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            X[i, j] = 0.0
    order = np.arange(n)
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = order[k]
            order[k] = order[p]
            order[p] = tmp
    for i in range(n):
        X[i, order[i]] = 1.0
    for i in range(n):
        for k in range(i):
            f = A[i, k]
            if f != 0.0:
                for j in range(n):
                    X[i, j] -= f * X[k, j]
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            f = A[i, k]
            if f != 0.0:
                for j in range(n):
                    X[i, j] -= f * X[k, j]
        inv = 1.0 / A[i, i]
        for j in range(n):
            X[i, j] *= inv


@_njit
def _matvec(A, x, out):
    n = A.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += A[i, j] * x[j]
        out[i] = acc


# ---------------------------------------------------------------------------- Newton
@_njit
def _refresh(b, z, h, sysargs, t_diag, alg, LU, piv, inverse, gsc_vals, ld_vals):
    """Inverse of the iteration matrix ``[T, 0] - c J_f ; J_g`` at ``z`` into ``inverse``
    (NaN when singular); ``LU, piv, gsc_vals, ld_vals`` are scratch."""
    _jacobian(b, z, sysargs, LU, gsc_vals, ld_vals)
    nx = sysargs[0]
    N = z.shape[0]
    for i in range(nx):
        cf = 1.0 if alg[b, i] else 0.5 * h
        for j in range(N):
            LU[i, j] = -cf * LU[i, j]
        LU[i, i] += t_diag[b, i]
    if _lu_factor(LU, piv):
        _invert(LU, piv, inverse)
    else:
        for i in range(N):
            for j in range(N):
                inverse[i, j] = np.nan


@_njit
def newton(z, x0, fterm, h, sel, skip, slot, inverse, factor_h, tol, max_newton, max_refresh,
           refresh_ratio, refresh_every, diverged, sysargs, t_diag, alg, fr_out, ok, stats):
    """One step for realisations ``sel``: ``z (b, N)`` holds the guesses and gets the solutions;
    the rules are those of TrapezoidIntegrator._newton_impl. ``stats``: iterations, matrices,
    the largest iteration count (passes)."""
    nx, nb = sysargs[0], sysargs[1]
    N = z.shape[1]
    r = np.empty(N)
    step = np.empty(N)
    fr = np.empty(nx)
    work = np.empty(2 * nb)
    gsc_vals = np.empty(sysargs[5].shape[0])
    ld_vals = np.empty(sysargs[8].shape[0])
    LU = np.empty((N, N))
    piv = np.empty(N, dtype=np.int64)
    for i in range(sel.shape[0]):
        ok[i] = False
        for j in range(nx):
            fr_out[i, j] = 0.0
        if skip[i]:
            continue
        b = sel[i]
        w = slot[b]
        zi = z[i]
        exact = False
        if not (abs(factor_h[b] - h) <= 1e-9 * max(h, 1e-300)):
            _refresh(b, zi, h, sysargs, t_diag, alg, LU, piv, inverse[w], gsc_vals, ld_vals)
            factor_h[b] = h
            stats[1] += 1
            exact = True
        prev = np.inf
        iters = 0
        age = 0
        refreshes = 0
        while True:
            _residual(b, zi, x0[i], fterm[i], h, sysargs, t_diag, alg, r, fr, work)
            _matvec(inverse[w], r, step)
            norm = 0.0
            for j in range(N):
                a = abs(step[j])
                if not (a <= norm):  # also NaN
                    norm = a
            bad = not (norm <= diverged)
            if not bad:
                for j in range(N):
                    zi[j] -= step[j]
            for j in range(nx):
                fr_out[i, j] = fr[j]
            iters += 1
            age += 1
            stats[0] += 1
            theta = norm / prev if age >= 2 else np.inf
            left = theta / (1.0 - theta) * norm if theta < 1.0 else np.inf
            if not bad and (norm <= tol or left <= tol):
                ok[i] = True
                break
            if (bad and exact) or iters >= max_newton or refreshes >= max_refresh:
                break
            exact = exact and bad
            if bad or norm > refresh_ratio * prev or age >= refresh_every:
                _refresh(b, zi, h, sysargs, t_diag, alg, LU, piv, inverse[w], gsc_vals,
                         ld_vals)
                factor_h[b] = h
                stats[1] += 1
                refreshes += 1
                age = 0
                exact = True
                norm = np.inf
            prev = norm
        if iters > stats[2]:
            stats[2] = iters


# ---------------------------------------------------------------------------- predictor
def _extrapolate_loop(buf, slots, w, rows, out):
    """``out[i] = sum_p w[p] buf[slots[p], rows[i]]``, summed in the order of ``p``."""
    for i in range(rows.shape[0]):
        b = rows[i]
        for j in range(buf.shape[2]):
            acc = w[0] * buf[slots[0], b, j]
            for p in range(1, slots.shape[0]):
                acc = acc + w[p] * buf[slots[p], b, j]
            out[i, j] = acc


if numba is not None:  # no fastmath: the same rounding as the numpy sum below
    _extrapolate_loop = numba.njit(cache=True, nogil=True)(_extrapolate_loop)


def extrapolate(buf: np.ndarray, slots: np.ndarray, w: np.ndarray, rows: np.ndarray
                ) -> np.ndarray:
    """Weighted sum of history points ``buf[slots] (p, B, N)`` at ``rows``: ``(b, N)``; the
    compiled loop and the numpy fallback give the same bits (term by term, in order)."""
    if numba is not None:
        out = np.empty((rows.size, buf.shape[2]))
        _extrapolate_loop(buf, slots, w, rows, out)
        return out
    return extrapolate_numpy(buf, slots, w, rows)


def extrapolate_numpy(buf: np.ndarray, slots: np.ndarray, w: np.ndarray, rows: np.ndarray
                      ) -> np.ndarray:
    """:func:`extrapolate` in numpy (used without numba)."""
    whole = rows.size == buf.shape[1]
    guess = None
    for p, slot in enumerate(slots):
        term = w[p] * (buf[slot] if whole else buf[slot, rows])
        guess = term if guess is None else guess + term
    return guess


# ---------------------------------------------------------------------------- Python side
@dataclass
class KernelArrays:
    """The system's parameters as the kernel reads them (rebuilt after every event): the
    network's dense ``Y``, then each model's own kernel parameters and Jacobian positions."""

    nx: int
    nb: int
    G: np.ndarray
    Bm: np.ndarray
    gsc: tuple  # GSCModel.kernel_params()
    gsc_pos: tuple[np.ndarray, np.ndarray]  # GSCModel.jacobian_positions()
    ld: tuple  # ZIPLoadModel.kernel_params()
    ld_pos: tuple[np.ndarray, np.ndarray]

    def args(self) -> tuple:
        """``sysargs`` of the kernel functions."""
        return (self.nx, self.nb, self.G, self.Bm, self.gsc, *self.gsc_pos, self.ld,
                *self.ld_pos)


def supports(system) -> bool:
    """Whether the kernel implements every model of ``system``."""
    names = {m.name for m in system.models}
    return (available() and names <= SUPPORTED_MODELS and "gsc" in names
            and not system.layout.extra_algeb_names)


def kernel_arrays(system) -> KernelArrays:
    """Gather the current parameters of a supported system."""
    lay = system.layout
    net = system.network
    gsc = system.model("gsc")
    if system.has_model("zip_load"):
        loads = system.model("zip_load")
        ld, ld_pos = loads.kernel_params(), loads.jacobian_positions()
    else:  # no loads: an empty constant demand
        empty = np.zeros(0)
        ld = (lay.n_bus, np.zeros(0, dtype=np.int64), empty, empty, empty, np.zeros(6),
              np.zeros((system.B, 2 * lay.n_bus)))
        ld_pos = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    return KernelArrays(
        nx=lay.nx, nb=lay.n_bus,
        G=np.ascontiguousarray(net.Y.real), Bm=np.ascontiguousarray(net.Y.imag),
        gsc=gsc.kernel_params(), gsc_pos=gsc.jacobian_positions(), ld=ld, ld_pos=ld_pos)


def residual(arrays: KernelArrays, z: np.ndarray, x0: np.ndarray, fterm: np.ndarray,
             h: float, sel: np.ndarray, t_diag: np.ndarray, alg: np.ndarray):
    """Step residuals ``(b, N)`` and ``f (b, nx)`` through the kernel (for tests)."""
    r = np.empty_like(z)
    fr = np.empty((z.shape[0], arrays.nx))
    a = arrays.args()
    work = np.empty(2 * arrays.nb)
    for i, b in enumerate(sel):
        _residual(int(b), z[i], x0[i], fterm[i], h, a, t_diag, alg, r[i], fr[i], work)
    return r, fr


def jacobian(arrays: KernelArrays, z: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Dense Jacobians ``(b, N, N)`` through the kernel (for tests)."""
    J = np.empty((z.shape[0], z.shape[1], z.shape[1]))
    a = arrays.args()
    gsc_vals, ld_vals = np.empty(arrays.gsc_pos[0].size), np.empty(arrays.ld_pos[0].size)
    for i, b in enumerate(sel):
        _jacobian(int(b), z[i], a, J[i], gsc_vals, ld_vals)
    return J
