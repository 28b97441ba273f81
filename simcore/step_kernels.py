"""The per-step bookkeeping of the numpy integrator path (simcore.integrate), compiled.

On the sparse path a batch is a single realisation of a large grid, and each Newton iteration
and each step did some fifty small array operations around the real work (the residual and
the sparse solve): the convergence, give-up and refresh decisions (:func:`newton_rules`), the
update with its inf-norm (:func:`apply_update`), the step residual of a diagonal ``T``
(:func:`trapezoid_residual`), the bound checks (:func:`bound_flags`) and the angle turns
(:func:`wrap_angles`). Each is one compiled pass here.

Compiled without fast-math flags (:func:`simcore.jit.njit_exact`): every comparison, product
and quotient is the IEEE operation numpy performs, in the same order, so the results are those
of the array expressions they replace, bit for bit (tests/simcore/test_step_kernels.py keeps
those expressions as references).
"""

from __future__ import annotations

import numpy as np

from simcore.jit import njit_exact as _strict


@_strict
def newton_rules(norm, bad, act, age, iters, refreshes, exact, prev, ok, refresh,
                 tol, max_newton, max_refresh, refresh_ratio, refresh_every,
                 stall, stall_ratio, stall_tol):
    """Decide, after an update of size ``norm (b,)`` (inf-norm; ``bad``: rejected, diverged or
    NaN), for each realisation still iterating (``act``): converged (``ok`` set, ``act``
    cleared), gives up (``act`` cleared, ``ok`` left False), or goes on, with a fresh matrix
    where ``refresh`` is set. Updates in place ``iters``, ``age`` (iterations on the current
    matrix), ``refreshes`` (fresh matrices in this step), ``exact`` (matrix built at the
    current iterate) and ``prev`` (the last update on the current matrix, inf after a
    refresh). ``stall``: also accept an update that stopped contracting (``theta >=
    stall_ratio``) below ``stall_tol`` (large grids, see simcore.integrate).

    Returns ``(n_act, n_refresh)``: realisations still iterating, and those to refresh."""
    n_act = 0
    n_refresh = 0
    for i in range(norm.shape[0]):
        refresh[i] = False
        if not act[i]:
            continue
        iters[i] += 1
        age[i] += 1
        nm = norm[i]
        bd = bad[i]
        theta = nm / prev[i] if age[i] >= 2 else np.inf
        left = theta / (1.0 - theta) * nm if theta < 1.0 else np.inf
        conv = not bd and (nm <= tol or left <= tol)
        if stall and not conv:
            conv = not bd and age[i] >= 2 and theta >= stall_ratio and nm <= stall_tol
        give_up = not conv and ((bd and exact[i]) or iters[i] >= max_newton
                                or refreshes[i] >= max_refresh)
        exact[i] = exact[i] and bd  # a rejected update leaves the iterate where it was
        if not conv and not give_up and (bd or nm > refresh_ratio * prev[i]
                                         or age[i] >= refresh_every):
            refresh[i] = True
            n_refresh += 1
            refreshes[i] += 1
            age[i] = 0
            exact[i] = True
            nm = np.inf
        prev[i] = nm
        if conv:
            ok[i] = True
        if conv or give_up:
            act[i] = False
        else:
            n_act += 1
    return n_act, n_refresh


@_strict
def trapezoid_residual(x, x0, T, cf, f, fterm, g, out):
    """The step residual of a diagonal ``T`` (simcore.integrate ``_residual``), in one pass:
    ``out[:, :nx] = T (x - x0) - c f - fterm`` (the same operations, in the same order, as the
    array expression) and ``out[:, nx:] = g``. All ``(b, nx)`` but ``g (b, ny)``."""
    b, nx = x.shape
    ny = g.shape[1]
    for i in range(b):
        for j in range(nx):
            out[i, j] = (T[i, j] * (x[i, j] - x0[i, j]) - cf[i, j] * f[i, j]) - fterm[i, j]
        for j in range(ny):
            out[i, nx + j] = g[i, j]


@_strict
def apply_update(z, step, act, diverged, norm, bad):
    """``z -= step`` on the rows ``act`` whose update is accepted, with ``norm (b,)`` the
    inf-norm of each row of ``step`` (NaN where it holds one, as numpy's row maximum) and
    ``bad = not (norm <= diverged)`` (diverged or NaN). ``z, step (b, n)``."""
    b, n = step.shape
    for i in range(b):
        nm = 0.0 if n == 0 else abs(step[i, 0])
        nan = nm != nm
        for j in range(1, n):
            a = abs(step[i, j])
            if a > nm:
                nm = a
            elif a != a:
                nan = True
        if nan:
            nm = np.nan
        norm[i] = nm
        bad[i] = not nm <= diverged
        if act[i] and not bad[i]:
            for j in range(n):
                z[i, j] = z[i, j] - step[i, j]


@_strict
def bound_flags(z, v_cols, l_cols, v_floor, l_ceiling, nan, low, high):
    """Per row of ``z (b, N)``: ``nan`` (a value is not finite), else ``low`` (a bus voltage,
    columns ``v_cols``, below ``v_floor``), else ``high`` (a GSC log internal voltage,
    columns ``l_cols``, above ``l_ceiling``). Returns whether any flag is set."""
    b, n = z.shape
    found = False
    for i in range(b):
        bad = False
        for j in range(n):
            if not np.isfinite(z[i, j]):
                bad = True
                break
        nan[i] = bad
        lo = False
        if not bad:
            for c in v_cols:
                if z[i, c] < v_floor:
                    lo = True
                    break
        low[i] = lo
        hi = False
        if not bad and not lo:
            for c in l_cols:
                if z[i, c] > l_ceiling:
                    hi = True
                    break
        high[i] = hi
        found = found or bad or lo or hi
    return found


@_strict
def wrap_angles(z, ref_col, wrap, angle_cols, offset, buf, slots):
    """Take the whole turns of the reference angle out of every angle, in place: for each row
    of ``z (b, N)`` where ``wrap`` and the turns ``t = rint(z[:, ref_col] / 2 pi)`` are finite
    and non-zero, subtract ``2 pi t`` from its ``angle_cols`` in ``z`` and in every stored
    point ``buf[slots]`` of the predictor's history, and add it to ``offset (b,)``. Returns how
    many rows turned."""
    n = 0
    for i in range(z.shape[0]):
        if not wrap[i]:
            continue
        t = np.rint(z[i, ref_col] / (2 * np.pi))
        if not (np.isfinite(t) and t != 0):
            continue
        n += 1
        shift = 2 * np.pi * t
        for c in angle_cols:
            z[i, c] -= shift
        offset[i] += shift
        for p in slots:
            for c in angle_cols:
                buf[p, i, c] -= shift
    return n
