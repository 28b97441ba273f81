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

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the numpy path still works
    numba = None

SUPPORTED_MODELS = {"gsc", "zip_load"}


def available() -> bool:
    return numba is not None


# reassociation lets the dot products vectorise; NaN/inf semantics stay (no "fast" flags)
FASTMATH = {"reassoc", "contract", "arcp"}


def _njit(fn):
    return numba.njit(cache=True, nogil=True, fastmath=FASTMATH)(fn) if numba is not None else fn


# ---------------------------------------------------------------------------- equations
@_njit
def _residual(b, z, x0, fterm, h, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef, gsc_status,
              omega_b, ld_dev, ld_zip, ld_const, t_diag, alg, r, fr, work):
    """Step residual ``r (N,)`` and ``f (nx,)`` of realisation ``b`` at ``z (N,)``;
    ``work (2 n_bus,)`` is scratch."""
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
    # GSC converters
    for k in range(gsc_dev.shape[0]):
        s = gsc_s0 + 4 * k
        bus = int(gsc_dev[k, 0])
        scale, ar, ai, bf = gsc_dev[k, 1], gsc_dev[k, 2], gsc_dev[k, 3], gsc_dev[k, 4]
        l_o, d_o, p_o, q_o = gsc_dev[k, 5], gsc_dev[k, 6], gsc_dev[k, 7], gsc_dev[k, 8]
        l, delta, rho, omega = z[s], z[s + 1], z[s + 2], z[s + 3]
        v = z[nx + nb + bus]
        theta = z[nx + bus]
        e = np.exp(l)
        phi = delta - theta
        ev = e * v
        X = ev * np.cos(phi)
        Yv = ev * np.sin(phi)
        d_int = e * e - X
        v2 = v * v
        d_bus = X - v2
        p_int = ar * d_int + ai * Yv
        q_int = ai * d_int - ar * Yv
        p_bus = ar * d_bus + ai * Yv
        q_bus = ai * d_bus - ar * Yv + bf * v2
        st = gsc_status[b, k]
        c = gsc_coef[b, k]
        dp = (p_o - p_int) * st
        dq = (q_o - q_int) * st
        w = omega - 1.0
        dual = c[8]
        sig1 = dq + dual * (c[9] * dp - dq)
        sig2 = dp + dual * (dq - dp)
        dl = l - l_o
        dd = delta - d_o
        fr[s] = rho
        fr[s + 1] = omega_b * w
        fr[s + 2] = sig1 - c[0] * rho - c[1] * w - c[4] * dl - c[5] * dd
        fr[s + 3] = sig2 - c[2] * rho - c[3] * w - c[6] * dl - c[7] * dd
        g[bus] += p_bus * st * scale
        g[nb + bus] += q_bus * st * scale
    # ZIP loads (voltage-dependent parts), then the constant demand
    az_p, ai_p, ap_p, az_q, ai_q, ap_q = ld_zip[0], ld_zip[1], ld_zip[2], ld_zip[3], \
        ld_zip[4], ld_zip[5]
    for k in range(ld_dev.shape[0]):
        bus = int(ld_dev[k, 0])
        rr = z[nx + nb + bus] / ld_dev[k, 3]
        g[bus] -= ld_dev[k, 1] * (az_p * rr * rr + ai_p * rr + ap_p)
        g[nb + bus] -= ld_dev[k, 2] * (az_q * rr * rr + ai_q * rr + ap_q)
    for i in range(2 * nb):
        g[i] -= ld_const[b, i]
    # step rows: T (x - x0) - c f - fterm
    for i in range(nx):
        cf = 1.0 if alg[b, i] else 0.5 * h
        r[i] = t_diag[b, i] * (z[i] - x0[i]) - cf * fr[i] - fterm[i]


@_njit
def _jacobian(b, z, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef, gsc_status, omega_b, ld_dev,
              ld_zip, J):
    """Dense ``[[f_x, f_y], [g_x, g_y]]`` ``(N, N)`` of realisation ``b`` at ``z``."""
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
    for k in range(gsc_dev.shape[0]):
        s = gsc_s0 + 4 * k
        bus = int(gsc_dev[k, 0])
        a = gsc_dev[k, 2] + 1j * gsc_dev[k, 3]
        scale, bf = gsc_dev[k, 1], gsc_dev[k, 4]
        l, delta = z[s], z[s + 1]
        v = z[nx + nb + bus]
        theta = z[nx + bus]
        EcV = np.exp(l) * v * np.exp(1j * (delta - theta))
        cEcV = np.conj(EcV)
        e2 = np.exp(2 * l)
        st = gsc_status[b, k]
        c = gsc_coef[b, k]
        cols = (s, s + 1, nx + nb + bus, nx + bus)  # l, delta, v, theta
        ds_int = (a * (2 * e2 - EcV), -1j * a * EcV, -a * EcV / v, 1j * a * EcV)
        ds_bus = (a * cEcV, -1j * a * cEcV, a * cEcV / v - 2 * a * v + 2j * bf * v,
                  1j * a * cEcV)
        dual = c[8] != 0
        sgn = c[9]
        J[s, s + 2] = 1.0
        J[s + 1, s + 3] = omega_b
        for m in range(4):
            re = -ds_int[m].real * st
            im = -ds_int[m].imag * st
            J[s + 2, cols[m]] += sgn * re if dual else im
            J[s + 3, cols[m]] += im if dual else re
            J[nx + bus, cols[m]] += ds_bus[m].real * st * scale
            J[nx + nb + bus, cols[m]] += ds_bus[m].imag * st * scale
        J[s + 2, s] -= c[4]
        J[s + 2, s + 1] -= c[5]
        J[s + 3, s] -= c[6]
        J[s + 3, s + 1] -= c[7]
        J[s + 2, s + 2] -= c[0]
        J[s + 2, s + 3] -= c[1]
        J[s + 3, s + 2] -= c[2]
        J[s + 3, s + 3] -= c[3]
    az_p, ai_p, az_q, ai_q = ld_zip[0], ld_zip[1], ld_zip[3], ld_zip[4]
    for k in range(ld_dev.shape[0]):
        bus = int(ld_dev[k, 0])
        v0 = ld_dev[k, 3]
        rr = z[nx + nb + bus] / v0
        J[nx + bus, nx + nb + bus] -= ld_dev[k, 1] * (2 * az_p * rr + ai_p) / v0
        J[nx + nb + bus, nx + nb + bus] -= ld_dev[k, 2] * (2 * az_q * rr + ai_q) / v0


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
def _refresh(b, z, h, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef, gsc_status, omega_b, ld_dev,
             ld_zip, t_diag, alg, LU, piv, inverse):
    """Inverse of the iteration matrix ``[T, 0] - c J_f ; J_g`` at ``z`` into ``inverse``
    (NaN when singular); ``LU, piv`` are scratch."""
    _jacobian(b, z, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef, gsc_status, omega_b, ld_dev,
              ld_zip, LU)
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
           refresh_ratio, refresh_every, diverged, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef,
           gsc_status, omega_b, ld_dev, ld_zip, ld_const, t_diag, alg, fr_out, ok, stats):
    """One step for realisations ``sel``: ``z (b, N)`` holds the guesses and gets the solutions;
    the rules are those of TrapezoidIntegrator._newton_impl. ``stats``: iterations, matrices,
    the largest iteration count (passes)."""
    N = z.shape[1]
    r = np.empty(N)
    step = np.empty(N)
    fr = np.empty(nx)
    work = np.empty(2 * nb)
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
            _refresh(b, zi, h, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef, gsc_status, omega_b,
                     ld_dev, ld_zip, t_diag, alg, LU, piv, inverse[w])
            factor_h[b] = h
            stats[1] += 1
            exact = True
        prev = np.inf
        iters = 0
        age = 0
        refreshes = 0
        while True:
            _residual(b, zi, x0[i], fterm[i], h, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef,
                      gsc_status, omega_b, ld_dev, ld_zip, ld_const, t_diag, alg, r, fr, work)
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
                _refresh(b, zi, h, nx, nb, G, Bm, gsc_s0, gsc_dev, gsc_coef, gsc_status,
                         omega_b, ld_dev, ld_zip, t_diag, alg, LU, piv, inverse[w])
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
    """The system's parameters as the kernel reads them (rebuilt after every event)."""

    nx: int
    nb: int
    G: np.ndarray
    Bm: np.ndarray
    gsc_s0: int
    gsc_dev: np.ndarray  # (n, 9): bus, scale, a.re, a.im, b_f, l_o, delta_o, p_o, q_o
    gsc_coef: np.ndarray  # (B, n, 10): D11 D12 D21 D22 K11 K12 K21 K22 dual dual_sign
    gsc_status: np.ndarray  # (B, n)
    omega_b: float
    ld_dev: np.ndarray  # (n_load, 4): bus, P0, Q0, v0 (voltage-dependent loads only)
    ld_zip: np.ndarray  # (6,): a_z, a_i, a_p of P, then of Q
    ld_const: np.ndarray  # (B, 2 n_bus): voltage-independent demand in the P and Q balances

    def args(self) -> tuple:
        return (self.nx, self.nb, self.G, self.Bm, self.gsc_s0, self.gsc_dev, self.gsc_coef,
                self.gsc_status, self.omega_b, self.ld_dev, self.ld_zip, self.ld_const)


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
    sp = gsc.setpoints
    gsc_dev = np.stack([gsc.bus_pos.astype(float), gsc.scale, gsc.a.real, gsc.a.imag,
                        gsc.filt.b, sp["l_o"], sp["delta_o"], sp["p_o"], sp["q_o"]], axis=1)
    loads = system.model("zip_load") if system.has_model("zip_load") else None
    if loads is None:
        ld_dev, ld_zip = np.zeros((0, 4)), np.zeros(6)
        ld_const = np.zeros((system.B, 2 * lay.n_bus))
    else:
        ld_const = loads.constant_demand()
        if loads.constant_power:  # included in ld_const
            ld_dev, ld_zip = np.zeros((0, 4)), np.zeros(6)
        else:
            ld_dev = np.stack([loads.bus_pos.astype(float), loads.p0, loads.q0, loads.v0], 1)
            ld_zip = np.array([*loads.coeffs.p, *loads.coeffs.q], dtype=float)
    return KernelArrays(
        nx=lay.nx, nb=lay.n_bus,
        G=np.ascontiguousarray(net.Y.real), Bm=np.ascontiguousarray(net.Y.imag),
        gsc_s0=int(gsc.x_idx[0, 0]), gsc_dev=np.ascontiguousarray(gsc_dev),
        gsc_coef=np.ascontiguousarray(gsc.packed_coefficients(last=True)),
        gsc_status=np.ascontiguousarray(gsc.status, dtype=float), omega_b=float(gsc.omega_b),
        ld_dev=np.ascontiguousarray(ld_dev), ld_zip=ld_zip,
        ld_const=np.ascontiguousarray(ld_const),
    )


def residual(arrays: KernelArrays, z: np.ndarray, x0: np.ndarray, fterm: np.ndarray,
             h: float, sel: np.ndarray, t_diag: np.ndarray, alg: np.ndarray):
    """Step residuals ``(b, N)`` and ``f (b, nx)`` through the kernel (for tests)."""
    r = np.empty_like(z)
    fr = np.empty((z.shape[0], arrays.nx))
    a = arrays.args()
    work = np.empty(2 * arrays.nb)
    for i, b in enumerate(sel):
        _residual(int(b), z[i], x0[i], fterm[i], h, *a, t_diag, alg, r[i], fr[i], work)
    return r, fr


def jacobian(arrays: KernelArrays, z: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Dense Jacobians ``(b, N, N)`` through the kernel (for tests)."""
    J = np.empty((z.shape[0], z.shape[1], z.shape[1]))
    a = arrays.args()[:-1]  # no constant demand
    for i, b in enumerate(sel):
        _jacobian(int(b), z[i], *a, J[i])
    return J
