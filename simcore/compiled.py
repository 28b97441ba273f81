"""Compiled Newton kernel (numba): the Newton iteration of a step, one realisation at a time.

The numpy integrator (simcore.integrate) works on whole batches: every Newton pass costs tens
of array operations whatever the number of realisations still iterating, and the hard ones set
the number of passes. This kernel runs the same Newton iteration one realisation at a time in
compiled code: the residual, the Jacobian, an LU factorisation with partial pivoting and the
solves are loops over a few dozen numbers, so a realisation costs what its own iterations cost.

The equations are not restated here: the residual and the Jacobian entries are the models' own
kernels (the network in simcore.network; GSC converters, ZIP loads, synchronous machines,
exciters, governors, stabilisers, static generators, grid-following converters and infinite
buses in simcore.models), the same functions the numpy batched path runs over its batch;
each model gives its parameters (``kernel_params()``) and the positions of its Jacobian
entries (``jacobian_positions()``), and simcore.compiled_models dispatches to them (one slot
per kind). This module adds the step rows, the dense assembly and the Newton rules (those of
TrapezoidIntegrator._newton_impl; the tests run both back-ends). Systems with any other model
(:data:`SUPPORTED_MODELS`) or a non-diagonal mass matrix use the numpy path (:func:`supports`
is False).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore import compiled_models as _models
from simcore import network as _network
from simcore.compiled_models import (
    KINDS,
    jacobian_scratch,
    model_slots,
    models_jacobian,
    models_residual,
    models_scatter,
)
from simcore.jit import available, drop_stale_cache, kernel, numba
from simcore.jit import njit as _njit
from simcore.network import network_jacobian, network_residual

drop_stale_cache(__file__, _network.__file__, _models.__file__, *_models.DEPENDENCIES)

SUPPORTED_MODELS = frozenset(KINDS)
"""Model names the kernel implements (simcore.compiled_models.KINDS)."""
UNSUPPORTED_WHY: dict[str, str] = {}
"""Why a model is not on the compiled path (for messages; every model of simcore.models is on
it now, so a model missing from :data:`SUPPORTED_MODELS` gets "no compiled kernel")."""


# ---------------------------------------------------------------------------- equations
# ``sysargs = (nx, net, net_rows, net_cols, models)``: the network's kernel parameters
# (``kernel_params()``, whose first entry is ``n_bus``) and the positions of its Jacobian
# values (``jacobian_positions()``), then one ``(params, rows, cols)`` slot per model kind
# (simcore.compiled_models); see :class:`KernelArrays`.
@kernel
def _residual(b, z, x0, fterm, h, sysargs, t_diag, alg, r, fr, work):
    """Step residual ``r (N,)`` and ``f (nx,)`` of realisation ``b`` at ``z (N,)``;
    ``work (4, n_bus)`` is scratch."""
    nx, net, _, _, models = sysargs
    nb, indptr, ycols, gy, by, diag = net
    N = z.shape[0]
    for i in range(N):
        r[i] = 0.0
    for i in range(nx):
        fr[i] = 0.0
    g = r[nx:]
    x = z[:nx]
    y = z[nx:]
    network_residual(y, nb, indptr, ycols, gy, by, diag, work, g)
    models_residual(b, x, y, models, fr, g)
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
def _jacobian(b, z, sysargs, J, work, net_vals, model_vals):
    """Dense ``[[f_x, f_y], [g_x, g_y]]`` ``(N, N)`` of realisation ``b`` at ``z``; ``work,
    net_vals, model_vals`` are scratch (:func:`_scratch`)."""
    nx, net, net_rows, net_cols, models = sysargs
    nb, indptr, ycols, gy, by, diag = net
    N = z.shape[0]
    for i in range(N):
        for j in range(N):
            J[i, j] = 0.0
    x = z[:nx]
    y = z[nx:]
    network_jacobian(y, nb, indptr, ycols, gy, by, diag, work, net_vals)
    _scatter(net_rows, net_cols, net_vals, J)
    models_jacobian(b, x, y, models, model_vals)
    models_scatter(models, model_vals, J)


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
def _scratch(sysargs):
    """``(work (4, n_bus), network values, the models' values)`` for :func:`_jacobian`."""
    return (np.empty((4, sysargs[1][0])), np.empty(sysargs[2].shape[0]),
            jacobian_scratch(sysargs[4]))


@_njit
def _refresh(b, z, h, sysargs, t_diag, alg, LU, piv, inverse, scratch):
    """Inverse of the iteration matrix ``[T, 0] - c J_f ; J_g`` at ``z`` into ``inverse``
    (NaN when singular); ``LU, piv`` and ``scratch`` (:func:`_scratch`) are scratch."""
    _jacobian(b, z, sysargs, LU, *scratch)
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
    nx = sysargs[0]
    N = z.shape[1]
    r = np.empty(N)
    step = np.empty(N)
    fr = np.empty(nx)
    scratch = _scratch(sysargs)
    work = scratch[0]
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
            _refresh(b, zi, h, sysargs, t_diag, alg, LU, piv, inverse[w], scratch)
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
                _refresh(b, zi, h, sysargs, t_diag, alg, LU, piv, inverse[w], scratch)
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
    network's kernel parameters and Jacobian positions, then a slot per model kind."""

    nx: int
    nb: int
    net: tuple  # NetworkModel.kernel_params()
    net_pos: tuple[np.ndarray, np.ndarray]  # NetworkModel.jacobian_positions()
    models: tuple  # compiled_models.model_slots()

    def args(self) -> tuple:
        """``sysargs`` of the kernel functions."""
        return (self.nx, self.net, *self.net_pos, self.models)


def unsupported_models(system) -> list[str]:
    """Names of the models of ``system`` the kernel does not implement."""
    return sorted({m.name for m in system.models} - SUPPORTED_MODELS)


AUTO_KINDS = frozenset({"gsc", "zip_load"})  # the campaign workload: compiled by "auto" at any B
AUTO_OTHER_KINDS_FROM_B = 64  # "auto" compiles systems with other kinds from this batch size


def auto_prefers(system) -> bool:
    """Whether ``backend="auto"`` takes the kernel for a supported ``system``: always for
    GSC converters and loads only (the campaign workload, warmed in the Docker image); with
    other kinds (machines, controls, grid-following converters, infinite buses) from
    ``AUTO_OTHER_KINDS_FROM_B`` realisations, where the kernel's
    1.8 to 2.4 x repays its first compilation (15 to 40 s per combination of model kinds,
    then cached on disk; docs/model.md)."""
    kinds = {m.name for m in system.models}
    return kinds <= AUTO_KINDS or system.B >= AUTO_OTHER_KINDS_FROM_B


def supports(system) -> bool:
    """Whether the kernel implements every model of ``system`` (and numba is there)."""
    return available() and not unsupported_models(system)


def kernel_arrays(system) -> KernelArrays:
    """Gather the current parameters of a supported system."""
    lay = system.layout
    net = system.network
    return KernelArrays(nx=lay.nx, nb=lay.n_bus, net=net.kernel_params(),
                        net_pos=net.jacobian_positions(), models=model_slots(system))


def residual(arrays: KernelArrays, z: np.ndarray, x0: np.ndarray, fterm: np.ndarray,
             h: float, sel: np.ndarray, t_diag: np.ndarray, alg: np.ndarray):
    """Step residuals ``(b, N)`` and ``f (b, nx)`` through the kernel (for tests)."""
    r = np.empty_like(z)
    fr = np.empty((z.shape[0], arrays.nx))
    a = arrays.args()
    work = np.empty((4, arrays.nb))
    for i, b in enumerate(sel):
        _residual(int(b), z[i], x0[i], fterm[i], h, a, t_diag, alg, r[i], fr[i], work)
    return r, fr


def jacobian(arrays: KernelArrays, z: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Dense Jacobians ``(b, N, N)`` through the kernel (for tests)."""
    J = np.empty((z.shape[0], z.shape[1], z.shape[1]))
    a = arrays.args()
    scratch = _scratch(a)
    for i, b in enumerate(sel):
        _jacobian(int(b), z[i], a, J[i], *scratch)
    return J
