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
    frequency after ``t_d`` (pu); min/max voltage over every bus after ``t_d`` (pu)."""

    def __init__(self, layout, gen_bus_pos: np.ndarray, omega_b: float, f_n: float, t_d: float):
        self.th_cols = layout.theta_col(gen_bus_pos)
        self.v_cols = layout.v_col(gen_bus_pos)
        self.all_v_cols = layout.v_col(np.arange(layout.n_bus))
        self.omega_b, self.f_n, self.t_d = omega_b, f_n, t_d

    def start(self, t: float, z: np.ndarray, offset: np.ndarray) -> None:
        B, k = z.shape[0], self.v_cols.size
        zeros = np.zeros((B, k))
        self.s = {name: zeros.copy() for name in ("h", "w1", "w2", "r1", "r2")}
        self.v_o = z[:, self.v_cols].copy()
        self.v_f = self.v_o.copy()
        self.omega_o = np.ones((B, k))
        self.omega_f = np.ones((B, k))
        self.rho_f = np.zeros((B, k))
        self.prev_omega = np.full((B, k), np.nan)
        self.prev_rho = np.full((B, k), np.nan)
        self.before_omega = np.full((B, k), np.nan)  # the interval before the last one
        self.before_rho = np.full((B, k), np.nan)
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

    def step(self, t0, t1, z0, z1, offset, alive) -> None:
        h = t1 - t0
        a = alive
        if h <= 0:  # the jump at an event: no interval, the derivative chain restarts
            if abs(t0 - self.t_d) <= 1e-12 * max(1.0, self.t_d):
                self.v_o[a] = z0[a][:, self.v_cols]
            self.prev_omega[:] = np.nan
            self.prev_rho[:] = np.nan
            self._extremes(t1, z1, a)
            return
        if np.all(a):
            a = slice(None)
        v0, v1 = z0[a][:, self.v_cols], z1[a][:, self.v_cols]
        rho = (np.log(v1) - np.log(v0)) / h
        omega = 1.0 + (z1[a][:, self.th_cols] - z0[a][:, self.th_cols]) / (self.omega_b * h)
        post = t0 >= self.t_d - 1e-12 * max(1.0, self.t_d)
        if post:
            dw = omega - 1.0
            self.s["h"][a] += h
            self.s["w1"][a] += h * dw
            self.s["w2"][a] += h * dw * dw
            self.s["r1"][a] += h * rho
            self.s["r2"][a] += h * rho * rho
            prev = self.prev_omega[a]
            if np.any(np.isfinite(prev)):
                slope = np.abs(omega - prev) / (0.5 * (h + self.prev_h)) * self.f_n
                slope = np.where(np.isfinite(slope), slope, 0.0)
                self.rocof[a] = np.maximum(self.rocof[a], slope.max(axis=1))
            self.nadir[a] = np.minimum(self.nadir[a], omega.min(axis=1))
            self.zenith[a] = np.maximum(self.zenith[a], omega.max(axis=1))
        else:
            self.omega_o[a] = omega
        self.before_omega[a] = self.prev_omega[a]
        self.before_rho[a] = self.prev_rho[a]
        self.before_h = self.prev_h
        self.prev_omega[a] = omega
        self.prev_rho[a] = rho
        self.prev_h = h
        self.omega_f[a] = extrapolate_to_end(omega, self.before_omega[a], h, self.before_h)
        self.rho_f[a] = extrapolate_to_end(rho, self.before_rho[a], h, self.before_h)
        self.v_f[a] = v1
        self._extremes(t1, z1, a)

    def _extremes(self, t1, z1, a) -> None:
        if t1 >= self.t_d - 1e-12 * max(1.0, self.t_d):
            vall = z1[a][:, self.all_v_cols]
            self.v_min[a] = np.minimum(self.v_min[a], vall.min(axis=1))
            self.v_max[a] = np.maximum(self.v_max[a], vall.max(axis=1))

    def mu(self, include: np.ndarray, weights: MetricWeights | None = None) -> dict:
        """``mu`` per bus and summed; ``include (B, k)`` drops buses (tripped converters)."""
        s = self.s
        wf = self.omega_f - 1.0
        # int (x - x_f)^2 = S2 - 2 x_f S1 + x_f^2 S0, on deviations from 1 to limit cancellation
        parts = {
            "int_omega": np.maximum(s["w2"] - 2 * wf * s["w1"] + wf**2 * s["h"], 0.0),
            "int_rho": np.maximum(s["r2"] - 2 * self.rho_f * s["r1"] + self.rho_f**2 * s["h"],
                                  0.0),
            "d_omega": self.omega_o - self.omega_f,
            "d_v": self.v_o - self.v_f,
        }
        return combine_mu(parts, include, weights or MetricWeights())
