"""Centre-of-inertia (CoI) frequency: the one home of its weights, and its time series.

The CoI frequency of realisation ``b`` is ``sum_i w_i omega_i / sum_i w_i`` over the units with
a frequency (GSC converters: internal ``omega``; synchronous machines: rotor speed), with the
paper's weights ``w_i = H_i * S_n,i / S_b * status_i``:

- a synchronous machine: its physical inertia constant ``H`` (s, on its rating ``S_n``);
- a GSC converter: its virtual inertia ``H = M22 / 2`` (s, ``M`` on the converter's base);
- a unit without inertia (``H = 0``, e.g. a converter with ``M22 = 0``) weighs 0; a static
  generator (constant ``P + jQ``) has no frequency and is not a unit here;
- a tripped unit (``status`` 0) leaves the sum from its trip on.

Where no unit in service has inertia, the ratings ``S_n / S_b * status`` weigh instead (so the
CoI stays defined). ``omega`` in pu of the nominal frequency ``f_n``; Hz = ``f_n * omega``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CoiWeights:
    """The units of a system that have a frequency, in order: converters, then machines."""

    omega_cols: np.ndarray  # (n,) global columns of z holding each unit's omega (pu)
    inertia: np.ndarray  # (B, n) H * S_n / S_b (s, system base)
    rating: np.ndarray  # (n,) S_n / S_b
    units: tuple = ()  # the models, in order; their ``status`` is read live (events change it)

    @property
    def n(self) -> int:
        return self.omega_cols.size

    def status(self) -> np.ndarray:
        """``(B, n)``: 1 in service, 0 once tripped, as the models hold it now."""
        if len(self.units) == 1:
            return self.units[0].status
        return np.concatenate([m.status for m in self.units], axis=1)

    def weights(self, status: np.ndarray | None = None) -> np.ndarray:
        """``(B, n)`` CoI weights ``H S_n / S_b * status`` (ratings where none has inertia)."""
        st = self.status() if status is None else status
        weight = self.inertia * st
        fallback = self.rating * st * np.ones_like(weight)
        return np.where(weight.sum(axis=1, keepdims=True) > 0, weight, fallback)

    def frequency(self, omega: np.ndarray, status: np.ndarray | None = None) -> np.ndarray:
        """CoI frequency ``(B,)`` (pu) of the unit frequencies ``omega (B, n)`` (pu)."""
        use = self.weights(status)
        return np.sum(use * omega, axis=1) / np.sum(use, axis=1)


def coi_weights(system) -> CoiWeights:
    """The CoI units of ``system`` (a :class:`simcore.system.DynamicSystem`)."""
    from simcore.build_machines import machine_models

    cols, inertia, rating, units = [], [], [], []
    if system.has_model("gsc"):
        g = system.model("gsc")
        cols.append(g.x_idx[:, 3])
        inertia.append(g.params.M[:, :, 1, 1] / 2 * g.scale)
        rating.append(g.scale)
        units.append(g)
    for m in machine_models(system):
        cols.append(m.col("omega"))
        inertia.append(m.p["H"] * m.scale)
        rating.append(m.scale)
        units.append(m)
    if not units:
        raise ValueError("system: neither GSC converters nor synchronous machines")
    B = system.B
    return CoiWeights(
        np.concatenate(cols),
        np.concatenate([np.broadcast_to(h, (B, h.shape[-1])) for h in inertia], axis=1),
        np.concatenate(rating),
        tuple(units),
    )


class CoiRecorder:
    """Integrator observer keeping the CoI frequency ``(B,)`` at every accepted step (NaN in a
    realisation once it failed). An event gives two points at the same time.

    The normalised weights are computed at the start and again after each event (the only
    place a status changes), so a step costs one gather and one weighted sum."""

    def __init__(self, weights: CoiWeights):
        self.w = weights
        self.t: list[float] = []
        self.values: list[np.ndarray] = []

    def _normalise(self) -> None:
        w = self.w.weights()
        with np.errstate(all="ignore"):
            self._norm = np.ascontiguousarray((w / w.sum(axis=1, keepdims=True)).T)  # (n, B)

    def _coi(self, z: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->j", z.T[self.w.omega_cols], self._norm)  # rows of z.T

    def start(self, t, z, offset) -> None:
        self._normalise()
        self.t, self.values = [t], [self._coi(z)]

    def step(self, t0, t1, z0, z1, offset, alive) -> None:
        if t1 == t0:  # an event was applied: statuses may have changed
            self._normalise()
        self.t.append(t1)
        with np.errstate(all="ignore"):
            value = self._coi(z1)
        self.values.append(value if alive.all() else np.where(alive, value, np.nan))

    def series(self) -> tuple[np.ndarray, np.ndarray]:
        """``t (T,)`` (s) and the CoI frequency ``(B, T)`` (pu)."""
        return np.array(self.t), np.stack(self.values, axis=0).T  # a view of (T, B) rows


def right_continuous(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Strictly increasing times: of the points that share a time (an event), the last one.
    ``values (B, T)``."""
    tt, rows = _right_continuous(t, values.T)
    return tt, rows.T


def _right_continuous(t, rows):
    """The same on ``rows (T, B)`` (one row per time: contiguous gathers)."""
    t = np.asarray(t, dtype=float)
    keep = np.append(t[1:] > t[:-1], True)
    return t[keep], rows[keep]


def windowed_rocof(t: np.ndarray, f: np.ndarray, window_s: float,
                   t_from: float = -np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Largest ``|f(t) - f(t - W)| / W`` over the windows ending at ``t >= t_from`` that lie
    inside the series (``f`` linear between points, right-continuous at events).

    ``t (T,)``, ``f (B, T)`` (any unit; Hz gives Hz/s). Returns ``(B,)`` values and the ends
    ``(B,)`` (s) of the steepest windows; 0 and NaN where no window fits."""
    return _windowed(*_right_continuous(t, f.T), window_s, t_from)


def _windowed(tt, F, window_s, t_from):
    """:func:`windowed_rocof` on strictly increasing ``tt (T,)`` and rows ``F (T, B)``."""
    B = F.shape[1]
    ends = np.nonzero((tt - window_s >= tt[0] - 1e-12) & (tt >= t_from - 1e-12))[0]
    if ends.size == 0:
        return np.zeros(B), np.full(B, np.nan)
    tq = tt[ends] - window_s
    j = np.clip(np.searchsorted(tt, tq, side="right") - 1, 0, tt.size - 2)
    frac = np.clip((tq - tt[j]) / (tt[j + 1] - tt[j]), 0.0, 1.0)[:, None]
    a = F[j]
    rate = F[ends] - a
    rate -= (F[j + 1] - a) * frac  # f(t) - f(t - W), f linear between points
    with np.errstate(invalid="ignore"):
        np.abs(rate, out=rate)
    rate /= window_s
    rate[~np.isfinite(rate)] = -np.inf
    k = np.argmax(rate, axis=0)
    best = rate[k, np.arange(B)]
    found = np.isfinite(best)
    return np.where(found, best, np.nan), np.where(found, tt[ends][k], np.nan)


def instant_rocof(t: np.ndarray, f: np.ndarray, t_from: float = -np.inf) -> np.ndarray:
    """Largest ``|df/dt|`` between consecutive points after ``t_from``, ``(B,)``."""
    return _instant(*_right_continuous(t, f.T), t_from)


def _instant(tt, F, t_from):
    post = np.nonzero(tt[:-1] >= t_from - 1e-12)[0]
    if post.size == 0:
        return np.zeros(F.shape[1])
    i0 = post[0]  # times increase: the steps after t_from are a suffix
    with np.errstate(invalid="ignore"):
        rate = np.abs(np.diff(F[i0:], axis=0)) / np.diff(tt[i0:])[:, None]
    rate[~np.isfinite(rate)] = -np.inf
    best = rate.max(axis=0)
    return np.where(np.isfinite(best), best, np.nan)


def coi_summary(t: np.ndarray, omega: np.ndarray, f_n: float, t_d: float,
                window_s: float) -> dict[str, np.ndarray]:
    """CoI metrics ``(B,)`` from its series ``omega (B, T)`` (pu) at ``t (T,)``:
    ``nadir_hz`` / ``zenith_hz`` (lowest / highest after ``t_d``) with their times
    ``nadir_time_s`` / ``zenith_time_s``, ``final_hz`` (at the last point), ``rocof_hz_s`` (the
    steepest ``window_s`` window ending after ``t_d``) with ``rocof_time_s`` (its end), and
    ``rocof_instant_hz_s`` (the steepest step)."""
    tt, F = _right_continuous(t, f_n * np.ascontiguousarray(omega.T))  # rows (T, B)
    i0 = int(np.searchsorted(tt, t_d - 1e-12))  # the points after t_d: a suffix
    sub = F[i0:]
    bad = ~np.isfinite(sub)
    lo, hi = sub.copy(), sub.copy()
    lo[bad], hi[bad] = np.inf, -np.inf
    i_lo, i_hi = np.argmin(lo, axis=0), np.argmax(hi, axis=0)
    cols = np.arange(F.shape[1])
    valid = ~bad.all(axis=0) if sub.shape[0] else np.zeros(F.shape[1], dtype=bool)
    rocof, rocof_t = _windowed(tt, F, window_s, t_d)
    nan, ts = np.nan, tt[i0:]
    return {
        "nadir_hz": np.where(valid, lo[i_lo, cols], nan),
        "nadir_time_s": np.where(valid, ts[i_lo], nan),
        "zenith_hz": np.where(valid, hi[i_hi, cols], nan),
        "zenith_time_s": np.where(valid, ts[i_hi], nan),
        "final_hz": F[-1].copy(),
        "rocof_hz_s": rocof,
        "rocof_time_s": rocof_t,
        "rocof_instant_hz_s": _instant(tt, F, t_d),
    }
