"""The compiled per-step kernels of the numpy integrator path and of the metrics equal the
array expressions they replace bit for bit (those expressions are kept here as references),
on random inputs with NaN, infinities, diverged and inactive rows."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from simcore import klu
from simcore.integrate import DIVERGED, STALL_RATIO, STALL_TOL
from simcore.metrics import MetricsAccumulator, extrapolate_to_end
from simcore.rowwise import row_all, row_max, row_min
from simcore.step_kernels import (
    apply_update,
    bound_flags,
    newton_rules,
    trapezoid_residual,
    wrap_angles,
)

TOL, MAX_NEWTON, MAX_REFRESH, RATIO, EVERY = 1e-12, 25, 4, 0.25, 4


def _rules_reference(norm, bad, act, age, iters, refreshes, exact, prev, ok, stall):
    """The numpy rules of ``_newton_impl`` before they were compiled (in place; returns the
    refresh mask)."""
    iters += act
    age += act
    with np.errstate(all="ignore"):
        theta = np.where(age >= 2, norm / prev, np.inf)
        left = np.where(theta < 1.0, theta / (1.0 - theta) * norm, np.inf)
    conv = act & ~bad & ((norm <= TOL) | (left <= TOL))
    if stall:
        conv |= act & ~bad & (age >= 2) & (theta >= STALL_RATIO) & (norm <= STALL_TOL)
    ok |= conv
    give_up = act & ~conv & ((bad & exact) | (iters >= MAX_NEWTON) | (refreshes >= MAX_REFRESH))
    exact &= ~act | bad
    refresh = act & ~conv & ~give_up & (bad | (norm > RATIO * prev) | (age >= EVERY))
    norm = norm.copy()
    refreshes += refresh
    age[refresh] = 0
    exact[refresh] = True
    norm[refresh] = np.inf
    prev[:] = np.where(act, norm, prev)
    act &= ~(conv | give_up)
    return refresh


def _random_state(rng, b):
    scale = 10.0 ** rng.integers(-14, 4, b)
    norm = rng.random(b) * scale
    norm[rng.random(b) < 0.1] = np.nan
    norm[rng.random(b) < 0.05] = np.inf
    bad = ~(norm <= DIVERGED)
    prev = np.where(rng.random(b) < 0.3, np.inf, norm * rng.uniform(0.5, 20.0, b))
    return dict(norm=norm, bad=bad, act=rng.random(b) < 0.8, age=rng.integers(0, 5, b),
                iters=rng.integers(0, MAX_NEWTON, b), refreshes=rng.integers(0, MAX_REFRESH, b),
                exact=rng.random(b) < 0.5, prev=prev, ok=rng.random(b) < 0.2)


@pytest.mark.parametrize("stall", [False, True])
def test_newton_rules_take_the_decisions_of_the_array_expressions(stall):
    rng = np.random.default_rng(3)
    for _ in range(20):
        state = _random_state(rng, 300)
        ref = {k: v.copy() for k, v in state.items()}
        refresh_ref = _rules_reference(**ref, stall=stall)
        got = {k: v.copy() for k, v in state.items()}
        refresh = np.zeros(300, dtype=bool)
        n_act, n_refresh = newton_rules(
            got["norm"], got["bad"], got["act"], got["age"], got["iters"], got["refreshes"],
            got["exact"], got["prev"], got["ok"], refresh, TOL, MAX_NEWTON, MAX_REFRESH, RATIO,
            EVERY, stall, STALL_RATIO, STALL_TOL)
        np.testing.assert_array_equal(refresh, refresh_ref)
        for key in ("act", "age", "iters", "refreshes", "exact", "prev", "ok", "norm"):
            np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
        assert n_act == int(ref["act"].sum()) and n_refresh == int(refresh_ref.sum())


def test_apply_update_equals_the_masked_subtraction():
    rng = np.random.default_rng(4)
    b, n = 40, 57
    step = rng.standard_normal((b, n)) * 10.0 ** rng.integers(-13, 5, (b, 1))
    step[3, 7] = np.nan
    step[5, 0] = np.nan  # NaN in the first column
    step[8, :] = np.inf
    step[9, 2] = -np.inf
    act = rng.random(b) < 0.8
    z = rng.standard_normal((b, n))
    norm_ref = row_max(np.abs(step))
    bad_ref = ~(norm_ref <= DIVERGED)
    z_ref = z.copy()
    np.subtract(z_ref, step, out=z_ref, where=(act & ~bad_ref)[:, None])
    norm, bad = np.empty(b), np.empty(b, dtype=bool)
    apply_update(z, step, act, DIVERGED, norm, bad)
    np.testing.assert_array_equal(norm, norm_ref)
    np.testing.assert_array_equal(bad, bad_ref)
    np.testing.assert_array_equal(z, z_ref)
    assert np.isnan(norm[3]) and np.isnan(norm[5]) and bad[8] and bad[9]


def test_trapezoid_residual_equals_the_array_expression():
    rng = np.random.default_rng(5)
    b, nx, ny = 6, 33, 20
    z, x0, f, fterm = (rng.standard_normal((b, nx + ny)), rng.standard_normal((b, nx)),
                       rng.standard_normal((b, nx)), rng.standard_normal((b, nx)))
    T = rng.uniform(0.0, 3.0, (b, nx))
    cf = np.where(rng.random((b, nx)) < 0.3, 1.0, 0.005)
    g = rng.standard_normal((b, ny))
    x = z[:, :nx]  # a view, as the integrator passes it
    rx = x - x0
    rx = np.multiply(T, rx, out=rx)
    rx -= cf * f
    rx -= fterm
    ref = np.concatenate([rx, g], axis=1)
    out = np.empty((b, nx + ny))
    trapezoid_residual(x, x0, T, cf, f, fterm, g, out)
    np.testing.assert_array_equal(out, ref)


def test_bound_flags_equal_the_row_reductions():
    rng = np.random.default_rng(6)
    b, n = 50, 30
    z = rng.uniform(0.1, 1.5, (b, n))
    v_cols, l_cols = np.arange(10, 20, dtype=np.int64), np.arange(0, 8, 2, dtype=np.int64)
    z[:, l_cols] = rng.uniform(0.0, 2.5, (b, l_cols.size))
    z[2, 25] = np.nan
    z[4, 11] = np.inf
    v_floor, ceiling = 0.2, float(np.log(10.0))
    nan_ref = ~row_all(np.isfinite(z))
    low_ref = ~nan_ref & (row_min(z[:, v_cols]) < v_floor)
    high_ref = ~nan_ref & ~low_ref & (row_max(z[:, l_cols]) > ceiling)
    flags = np.empty((3, b), dtype=bool)
    found = bound_flags(z, v_cols, l_cols, v_floor, ceiling, *flags)
    for got, ref in zip(flags, (nan_ref, low_ref, high_ref), strict=True):
        np.testing.assert_array_equal(got, ref)
    assert found == bool(nan_ref.any() or low_ref.any() or high_ref.any())
    assert nan_ref[2] and nan_ref[4] and low_ref.any() and high_ref.any()
    flags = np.empty((3, b), dtype=bool)
    assert not bound_flags(z[5:6] * 0 + 1.0, v_cols, np.zeros(0, dtype=np.int64), v_floor,
                           ceiling, *flags[:, :1])


def test_wrap_angles_equal_the_array_expressions():
    """The fused kernel against the integrator's former numpy code: turns by numpy's round
    (half to even), NaN/inf and not-wrapped rows left alone, every angle column of ``z`` and
    of the stored history points shifted, the offset accumulated; bit for bit."""
    rng = np.random.default_rng(11)
    b, n, p = 9, 5, 4
    z = rng.standard_normal((b, n))
    z[:, 1] = [0.1, 3.2, -3.2, 2 * np.pi * 2.5, 2 * np.pi * 3.5, 2 * np.pi * -1.5, np.nan,
               np.inf, 7.0]
    wrap = np.array([True] * 7 + [False, True])
    angle_cols = np.array([1, 3])
    buf = rng.standard_normal((p, b, n))
    slots = np.array([2, 0, 3])  # the ring buffer's points in use, oldest first
    offset = rng.standard_normal(b)
    # reference: angle_turns + the array expressions of _wrap_angles and History.shift
    turns = np.where(wrap, np.round(z[:, 1] / (2 * np.pi)), 0.0)
    rows = np.nonzero(np.isfinite(turns) & (turns != 0))[0]
    shift = 2 * np.pi * turns[rows]
    z_ref, buf_ref, off_ref = z.copy(), buf.copy(), offset.copy()
    z_ref[np.ix_(rows, angle_cols)] -= shift[:, None]
    off_ref[rows] += shift
    buf_ref[slots[:, None, None], rows[None, :, None], angle_cols[None, None, :]] -= \
        shift[None, :, None]
    n_turned = wrap_angles(z, 1, wrap, angle_cols, offset, buf, slots)
    assert n_turned == rows.size == 6
    assert list(turns[3:6]) == [2.0, 4.0, -2.0]  # half to even
    np.testing.assert_array_equal(z, z_ref)
    np.testing.assert_array_equal(offset, off_ref)
    np.testing.assert_array_equal(buf, buf_ref)
    assert np.array_equal(buf[1], buf_ref[1])  # the unused slot is untouched


class _ArrayAccumulator(MetricsAccumulator):
    """The accumulator's per-step update as numpy array expressions (the code the compiled
    kernels replaced), for reference."""

    def _step(self, t0, t1, h, z0, z1, m) -> None:
        if h <= 0:
            return super()._step(t0, t1, h, z0, z1, m)
        k = self._k
        u0, u1 = z0.T[self._cols], z1.T[self._cols]
        v0, v1 = u0[:k], u1[:k]
        rho = (np.log(v1) - np.log(v0)) / h
        omega = 1.0 + (u1[k:] - u0[k:]) / (self.omega_b * h)
        post = t0 >= self.t_d - 1e-12 * max(1.0, self.t_d)
        s = self.s
        if post:
            dw = omega - 1.0
            for name, inc in (("h", h), ("w1", h * dw), ("w2", h * dw * dw), ("r1", h * rho),
                              ("r2", h * rho * rho)):
                np.add(s[name], inc, out=s[name], where=m)
            if np.any(np.isfinite(self.prev_omega)):
                slope = np.abs(omega - self.prev_omega) / (0.5 * (h + self.prev_h)) * self.f_n
                slope = np.where(np.isfinite(slope), slope, 0.0)
                np.maximum(self.rocof, slope.max(axis=0), out=self.rocof, where=m)
            np.minimum(self.nadir, omega.min(axis=0), out=self.nadir, where=m)
            np.maximum(self.zenith, omega.max(axis=0), out=self.zenith, where=m)
        else:
            np.copyto(self.omega_o, omega, where=m)
        np.copyto(self.before_omega, self.prev_omega, where=m)
        np.copyto(self.before_rho, self.prev_rho, where=m)
        self.before_h = self.prev_h
        np.copyto(self.prev_omega, omega, where=m)
        np.copyto(self.prev_rho, rho, where=m)
        self.prev_h = h
        np.copyto(self.omega_f, extrapolate_to_end(omega, self.before_omega, h, self.before_h),
                  where=m)
        np.copyto(self.rho_f, extrapolate_to_end(rho, self.before_rho, h, self.before_h),
                  where=m)
        np.copyto(self.v_f, v1, where=m)
        self._extremes(t1, z1, m)

    def _extremes(self, t1, z1, m) -> None:
        if t1 >= self.t_d - 1e-12 * max(1.0, self.t_d):
            vall = z1.T[self.all_v_cols]
            lo, hi = vall.min(axis=0), vall.max(axis=0)
            lower, higher = (lo < self.v_min) & m, (hi > self.v_max) & m
            np.minimum(self.v_min, lo, out=self.v_min, where=m)
            np.maximum(self.v_max, hi, out=self.v_max, where=m)
            if lower.any():
                self.v_min_t[lower] = t1
                self.v_min_bus[lower] = vall[:, lower].argmin(axis=0)
            if higher.any():
                self.v_max_t[higher] = t1
                self.v_max_bus[higher] = vall[:, higher].argmax(axis=0)


class _Layout:
    n_bus = 6

    def theta_col(self, pos):
        return 10 + np.asarray(pos)

    def v_col(self, pos):
        return 16 + np.asarray(pos)


def test_metrics_kernels_equal_the_array_update():
    """A random walk of 60 steps (an event jump, failed realisations holding NaN, varying
    ``h``, a disturbance at 0.2 s) through both accumulators: every field equal."""
    rng = np.random.default_rng(8)
    B, N = 7, 22
    gen = np.array([0, 2, 5])
    accs = [cls(_Layout(), gen, 377.0, 60.0, 0.2) for cls in (MetricsAccumulator,
                                                              _ArrayAccumulator)]
    z = np.concatenate([rng.standard_normal((B, 10)), rng.uniform(-0.3, 0.3, (B, 6)),
                        rng.uniform(0.9, 1.1, (B, 6))], axis=1)
    assert z.shape[1] == N
    for acc in accs:
        acc.start(0.0, z, np.zeros(B))
    t, alive = 0.0, np.ones(B, dtype=bool)
    for i in range(60):
        h = 0.0 if i == 25 else float(rng.choice([0.01, 0.013, 0.007]))
        z1 = z.copy()
        z1[:, 10:16] += rng.normal(0.0, 3e-3, (B, 6))
        z1[:, 16:22] *= np.exp(rng.normal(0.0, 2e-3, (B, 6)))
        if i == 40:
            alive[3] = False
            z1[3, 17] = np.nan
        for acc in accs:
            acc.step(t, t + h, z, z1, np.zeros(B), alive.copy())
        z, t = z1, t + h
    fields = ("rocof", "nadir", "zenith", "v_min", "v_max", "v_min_t", "v_max_t", "v_min_bus",
              "v_max_bus", "v_o", "v_f", "omega_o", "omega_f", "rho_f", "prev_omega",
              "prev_rho", "before_omega", "before_rho")
    for name in fields:
        np.testing.assert_array_equal(getattr(accs[0], name), getattr(accs[1], name),
                                      err_msg=name)
    for name in accs[1].s:
        np.testing.assert_array_equal(accs[0].s[name], accs[1].s[name], err_msg=name)
    assert accs[0].prev_h == accs[1].prev_h and accs[0].before_h == accs[1].before_h
    assert np.all(accs[0].rocof > 0) and np.all(np.isfinite(accs[0].nadir))


@pytest.mark.skipif(not klu.available(), reason="kvxopt does not import")
def test_klu_solve_columns_equals_superlu_and_reports_singular():
    rng = np.random.default_rng(9)
    n = 60
    A = (sp.random(n, n, density=0.08, random_state=2) + 4.0 * sp.eye(n)).tocsc()
    rhs = rng.standard_normal((n, 13))
    X = klu.solve_columns(A, rhs)
    np.testing.assert_allclose(A @ X, rhs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(X, sp.linalg.splu(A).solve(rhs), rtol=1e-12, atol=1e-14)
    S = A.tolil()
    S[:, 5] = 0.0
    assert klu.solve_columns(S.tocsc(), rhs) is None


def test_load_kernel_arguments_are_rebuilt_when_their_inputs_change(case):
    from simcore.build import GSCSpec, build_system
    from simcore.gsc_presets import get_gsc_preset

    system = build_system(case, GSCSpec(**get_gsc_preset("vsm").matrices()), B=2,
                          load_model="z")
    loads = system.model("zip_load")
    first = loads.kernel_params()
    assert loads.kernel_params() is first  # built once
    loads.add_extra(int(loads.bus_pos[0]), 0.1 + 0.05j)
    second = loads.kernel_params()
    assert second is not first and second[-1] is loads.constant_demand()
    assert second[-1][0, loads.bus_pos[0]] == pytest.approx(first[-1][0, loads.bus_pos[0]] + 0.1)
    loads.init(np.full(system.layout.n_bus, 1.02))
    third = loads.kernel_params()
    assert third[4] is loads.v0 and np.all(third[4] == 1.02)
