"""The paper's performance index ``mu_ts`` and the usual frequency/voltage metrics.

Per generator bus ``k``, over the post-disturbance interval ``[t_d, t_f]`` (``o`` =
pre-disturbance, ``f`` = final)::

    mu_t,k = kt_omega * int (omega_k - omega_f)^2 dt + kt_rho * int (rho_k - rho_f)^2 dt
    mu_s,k = ks_omega * (omega_o - omega_f)^2 + ks_v * (v_o,k - v_f,k)^2
    mu_ts  = sum_k (mu_t,k + mu_s,k)

``rho_k, omega_k`` are the bus complex frequency (simcore.cfreq); the integrals use the interval
values (mid-point rule, second order); ``rho_f, omega_f`` are extrapolated from the last two
intervals to ``t_f``. ``omega`` in pu, ``rho`` in 1/s, ``v`` in pu.
:class:`MetricsAccumulator` computes the same numbers while the integrator runs (no stored
trajectory); :func:`mu_from_trajectory` computes them from a recorded one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.cfreq import interval_complex_frequency
from simcore.jit import njit_exact

MU_KEYS = ("t_rho", "t_omega", "s_omega", "s_v", "ts")


@dataclass(frozen=True)
class MetricWeights:
    """The kappa weights of ``mu_ts`` (the paper uses 1 for all)."""

    t_omega: float = 1.0
    t_rho: float = 1.0
    s_omega: float = 1.0
    s_v: float = 1.0

    def __post_init__(self) -> None:
        for name in ("t_omega", "t_rho", "s_omega", "s_v"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"weights.{name}: must be >= 0, got {getattr(self, name)}")


def extrapolate_to_end(last: np.ndarray, before: np.ndarray, h_last: float, h_before: float):
    """Value at the end of the last step from the interval (mid-point) values of the last two
    steps: linear extrapolation by ``h_last / 2`` (keeps ``mu`` second order on runs that have
    not settled). ``before`` may be NaN (no earlier step in the segment): then ``last``."""
    slope = (last - before) / (0.5 * (h_last + h_before))
    out = last + 0.5 * h_last * slope
    return np.where(np.isfinite(before), out, last)


def final_value(values: np.ndarray, h: np.ndarray) -> np.ndarray:
    """End value ``(B, k)`` from interval values ``(B, T-1, k)`` (NaN on zero-width steps)."""
    pos = np.nonzero(h > 0)[0]
    last = values[:, pos[-1]]
    if pos.size < 2 or pos[-2] != pos[-1] - 1:  # an event right before the last step
        return last
    return extrapolate_to_end(last, values[:, pos[-2]], h[pos[-1]], h[pos[-2]])


def combine_mu(parts: dict[str, np.ndarray], include: np.ndarray, w: MetricWeights) -> dict:
    """Weighted per-bus terms ``(B, k)`` -> per-bus and summed ``mu`` (``include`` masks buses).

    ``parts`` holds the raw integrals/differences: ``int_rho``, ``int_omega``, ``d_omega``,
    ``d_v``."""
    per_bus = {
        "t_rho": w.t_rho * parts["int_rho"],
        "t_omega": w.t_omega * parts["int_omega"],
        "s_omega": w.s_omega * parts["d_omega"] ** 2,
        "s_v": w.s_v * parts["d_v"] ** 2,
    }
    per_bus["ts"] = sum(per_bus[k] for k in ("t_rho", "t_omega", "s_omega", "s_v"))
    total = {k: np.sum(np.where(include, val, 0.0), axis=1) for k, val in per_bus.items()}
    return {"per_bus": per_bus, "total": total}


def mu_from_trajectory(
    t: np.ndarray,
    v: np.ndarray,
    theta: np.ndarray,
    omega_b: float,
    t_d: float,
    weights: MetricWeights | None = None,
    include: np.ndarray | None = None,
) -> dict:
    """``mu`` from recorded generator-bus ``v, theta (B, T, k)`` at times ``t (T,)``."""
    w = weights or MetricWeights()
    h, rho, omega = interval_complex_frequency(t, v, theta, omega_b)
    post = (t[:-1] >= t_d - 1e-12) & (h > 0)
    pre = (t[1:] <= t_d + 1e-12) & (h > 0)
    rho_f = final_value(rho, h)
    omega_f = final_value(omega, h)
    omega_o = omega[:, np.nonzero(pre)[0][-1]] if np.any(pre) else np.ones_like(omega_f)
    hw = h[post][None, :, None]
    i_o = int(np.searchsorted(t, t_d - 1e-12 * max(1.0, t_d)))  # the pre-disturbance point
    parts = {
        "int_rho": np.sum(hw * (rho[:, post] - rho_f[:, None]) ** 2, axis=1),
        "int_omega": np.sum(hw * (omega[:, post] - omega_f[:, None]) ** 2, axis=1),
        "d_omega": omega_o - omega_f,
        "d_v": v[:, i_o] - v[:, -1],
    }
    inc = np.ones(v.shape[::2], dtype=bool) if include is None else include
    return combine_mu(parts, inc, w)


class MetricsAccumulator:
    """Integrator observer computing ``mu`` and frequency/voltage metrics on the fly.

    Frequencies are those of the generator (converter terminal) buses; RoCoF is the largest
    ``|d omega / dt|`` between consecutive intervals in Hz/s; nadir/zenith are the min/max bus
    frequency after ``t_d`` (pu); min/max voltage over every bus after ``t_d`` (pu), with the
    time (``v_min_t``, ``v_max_t``, s) and bus position (``v_min_bus``, ``v_max_bus``) where
    each was reached first.

    The per-bus sums are kept transposed, ``(k, B)``: each step gathers the few columns it
    needs once, as contiguous rows, and works on them with whole-array operations."""

    def __init__(self, layout, gen_bus_pos: np.ndarray, omega_b: float, f_n: float, t_d: float):
        self.th_cols = layout.theta_col(gen_bus_pos)
        self.v_cols = layout.v_col(gen_bus_pos)
        self.all_v_cols = np.ascontiguousarray(layout.v_col(np.arange(layout.n_bus)),
                                               dtype=np.int64)
        self.omega_b, self.f_n, self.t_d = omega_b, f_n, t_d
        self._cols = np.concatenate([self.v_cols, self.th_cols])  # gathered per step
        self._k = self.v_cols.size

    def start(self, t: float, z: np.ndarray, offset: np.ndarray) -> None:
        B, k = z.shape[0], self.v_cols.size
        self._every = np.ones(B, dtype=bool)  # the kernels' mask when every one is alive
        zeros = np.zeros((k, B))
        self.s = {name: zeros.copy() for name in ("h", "w1", "w2", "r1", "r2")}  # (k, B)
        self.v_o = z.T[self.v_cols]  # (k, B), like every per-bus array below
        self.v_f = self.v_o.copy()
        self.omega_o = np.ones((k, B))
        self.omega_f = np.ones((k, B))
        self.rho_f = np.zeros((k, B))
        self.prev_omega = np.full((k, B), np.nan)
        self.prev_rho = np.full((k, B), np.nan)
        self.before_omega = np.full((k, B), np.nan)  # the interval before the last one
        self.before_rho = np.full((k, B), np.nan)
        self.prev_h = 0.0
        self.before_h = 0.0
        self.rocof = np.zeros(B)
        self.nadir = np.ones(B)
        self.zenith = np.ones(B)
        vall = z[:, self.all_v_cols]
        self.v_min = vall.min(axis=1) if self.t_d <= t else np.full(B, np.inf)
        self.v_max = vall.max(axis=1) if self.t_d <= t else np.full(B, -np.inf)
        if self.t_d > t:
            self.v_min[:] = np.inf
            self.v_max[:] = -np.inf
        # where and when the extremes occurred (bus positions, s; NaN time: none yet)
        started = self.t_d <= t
        self.v_min_t = np.full(B, t if started else np.nan)
        self.v_max_t = self.v_min_t.copy()
        self.v_min_bus = vall.argmin(axis=1) if started else np.zeros(B, dtype=np.int64)
        self.v_max_bus = vall.argmax(axis=1) if started else np.zeros(B, dtype=np.int64)

    def step(self, t0, t1, z0, z1, offset, alive) -> None:
        h = t1 - t0
        # every realisation is computed (failed ones may hold NaN), only the alive ones stored
        m = True if np.all(alive) else alive  # the ``where`` of every update
        with np.errstate(all="ignore"):
            self._step(t0, t1, h, z0, z1, m)

    def _step(self, t0, t1, h, z0, z1, m) -> None:
        if h <= 0:  # the jump at an event: no interval, the derivative chain restarts
            if abs(t0 - self.t_d) <= 1e-12 * max(1.0, self.t_d):
                np.copyto(self.v_o, z0.T[self.v_cols], where=m)
            self.prev_omega[:] = np.nan
            self.prev_rho[:] = np.nan
            self._extremes(t1, z1, m)
            return
        k = self._k
        u0, u1 = z0.T[self._cols], z1.T[self._cols]  # (2k, B): v, then theta
        rho = (np.log(u1[:k]) - np.log(u0[:k])) / h  # numpy's log (the kernel's differs)
        post = t0 >= self.t_d - 1e-12 * max(1.0, self.t_d)
        mask = self._every if m is True else m
        s = self.s
        _accumulate(h, self.prev_h, bool(post), self.omega_b,
                    self.f_n, u0, u1, rho, mask, s["h"], s["w1"], s["w2"], s["r1"], s["r2"],
                    self.rocof, self.nadir, self.zenith, self.omega_o, self.prev_omega,
                    self.prev_rho, self.before_omega, self.before_rho, self.omega_f,
                    self.rho_f, self.v_f)
        self.before_h = self.prev_h
        self.prev_h = h
        self._extremes(t1, z1, m)

    def _extremes(self, t1, z1, m) -> None:
        if t1 >= self.t_d - 1e-12 * max(1.0, self.t_d):
            mask = self._every if m is True else m
            _voltage_extremes(t1, z1, self.all_v_cols, mask, self.v_min, self.v_max,
                              self.v_min_t, self.v_max_t, self.v_min_bus, self.v_max_bus)

    def mu(self, include: np.ndarray, weights: MetricWeights | None = None) -> dict:
        """``mu`` per bus and summed; ``include (B, k)`` drops buses (tripped converters)."""
        s = {name: np.ascontiguousarray(val.T) for name, val in self.s.items()}  # (B, k)
        omega_f, rho_f = self.omega_f.T, self.rho_f.T
        wf = omega_f - 1.0
        # int (x - x_f)^2 = S2 - 2 x_f S1 + x_f^2 S0, on deviations from 1 to limit cancellation
        parts = {
            "int_omega": np.maximum(s["w2"] - 2 * wf * s["w1"] + wf**2 * s["h"], 0.0),
            "int_rho": np.maximum(s["r2"] - 2 * rho_f * s["r1"] + rho_f**2 * s["h"], 0.0),
            "d_omega": self.omega_o.T - omega_f,
            "d_v": self.v_o.T - self.v_f.T,
        }
        parts = {name: np.ascontiguousarray(val) for name, val in parts.items()}
        return combine_mu(parts, include, weights or MetricWeights())


# ------------------------------------------------------------------ per-step kernels
# The accumulator's update of one interval, compiled without fast-math: the operations (and
# their order) of the array expressions they replace, so the sums are numpy's bit for bit.
# Per-bus arrays are (k, B); ``mask (B,)``: the realisations whose values are stored.


@njit_exact
def _nan_min(a, b):
    """``np.minimum``: NaN if either is."""
    if a != a or b != b:
        return np.nan
    return a if a <= b else b


@njit_exact
def _nan_max(a, b):
    """``np.maximum``: NaN if either is."""
    if a != a or b != b:
        return np.nan
    return a if a >= b else b


@njit_exact
def _extrapolated(last, before, h_last, h_before):
    """:func:`extrapolate_to_end` of one value."""
    if not np.isfinite(before):
        return last
    slope = (last - before) / (0.5 * (h_last + h_before))
    return last + 0.5 * h_last * slope


@njit_exact
def _accumulate(h, h_prev, post, omega_b, f_n, u0, u1, rho, mask,
                s_h, s_w1, s_w2, s_r1, s_r2, rocof, nadir, zenith, omega_o, prev_omega,
                prev_rho, before_omega, before_rho, omega_f, rho_f, v_f):
    """One interval of width ``h``: ``u0, u1 (2k, B)`` the generator-bus ``v`` then ``theta``
    at its ends, ``rho (k, B)`` its complex-frequency real part; ``h_prev`` the previous
    interval (the RoCoF's and the extrapolation's second one)."""
    k, B = rho.shape
    d = omega_b * h
    w_rocof = 0.5 * (h + h_prev)
    for j in range(B):
        if not mask[j]:
            continue
        col_min = np.inf
        col_max = -np.inf
        col_slope = -np.inf
        first = True
        for i in range(k):
            omega = 1.0 + (u1[k + i, j] - u0[k + i, j]) / d
            r = rho[i, j]
            if post:
                dw = omega - 1.0
                s_h[i, j] += h
                s_w1[i, j] += h * dw
                s_w2[i, j] += h * dw * dw
                s_r1[i, j] += h * r
                s_r2[i, j] += h * r * r
                slope = abs(omega - prev_omega[i, j]) / w_rocof * f_n
                if not np.isfinite(slope):
                    slope = 0.0
                if first:
                    col_min, col_max, col_slope = omega, omega, slope
                    first = False
                else:  # np.min / np.max along the buses (NaN propagates)
                    col_min = _nan_min(col_min, omega)
                    col_max = _nan_max(col_max, omega)
                    col_slope = max(col_slope, slope)
            else:
                omega_o[i, j] = omega
            before_omega[i, j] = prev_omega[i, j]
            before_rho[i, j] = prev_rho[i, j]
            prev_omega[i, j] = omega
            prev_rho[i, j] = r
            omega_f[i, j] = _extrapolated(omega, before_omega[i, j], h, h_prev)
            rho_f[i, j] = _extrapolated(r, before_rho[i, j], h, h_prev)
            v_f[i, j] = u1[i, j]
        if post and k:
            rocof[j] = _nan_max(rocof[j], col_slope)
            nadir[j] = _nan_min(nadir[j], col_min)
            zenith[j] = _nan_max(zenith[j], col_max)


@njit_exact
def _voltage_extremes(t1, z1, cols, mask, v_min, v_max, v_min_t, v_max_t, v_min_bus,
                      v_max_bus):
    """Lowest and highest bus voltage of ``z1 (B, N)`` (columns ``cols``) against the ones so
    far, with the time and the (first) bus position of a new extreme."""
    for j in range(z1.shape[0]):
        if not mask[j]:
            continue
        lo = hi = z1[j, cols[0]]
        i_lo = i_hi = 0
        for i in range(1, cols.shape[0]):
            v = z1[j, cols[i]]
            if v != v:  # NaN: the extremes are NaN (np.min / np.max)
                if lo == lo:
                    lo, i_lo = v, i
                if hi == hi:
                    hi, i_hi = v, i
            else:
                if lo == lo and v < lo:
                    lo, i_lo = v, i
                if hi == hi and v > hi:
                    hi, i_hi = v, i
        if lo < v_min[j]:
            v_min_t[j] = t1
            v_min_bus[j] = i_lo
        if hi > v_max[j]:
            v_max_t[j] = t1
            v_max_bus[j] = i_hi
        v_min[j] = _nan_min(v_min[j], lo)
        v_max[j] = _nan_max(v_max[j], hi)
