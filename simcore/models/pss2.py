"""Power system stabiliser PSAT type 2: washout and two lead-lags, input the rotor speed.

States ``v1, v2, v3``; with ``u = omega - 1`` (pu) and ``w = Kw u + v1`` (the washout output
``Kw s Tw / (1 + s Tw) u``)::

    Tw v1' = -w
    T2 v2' = (1 - T1/T2) w - v2,       y2 = v2 + T1/T2 w     (= (1 + s T1)/(1 + s T2) w)
    T4 v3' = (1 - T3/T4) y2 - v3,      y3 = v3 + T3/T4 y2
    vs = clip(y3, vs_min, vs_max)

``vs`` adds to the exciter's reference (its ``vref`` row).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from simcore.dae import EvalContext
from simcore.jit import kernel, njit
from simcore.models.control import ControlModel


class PSS2Model(ControlModel):
    name = "pss2"
    STATES = ("v1", "v2", "v3")
    MASS: ClassVar[dict[str, str]] = {"v1": "Tw", "v2": "T2", "v3": "T4"}

    def __init__(self, layout, data, labels, B, omega_cols, vref_y):
        super().__init__(layout, data, labels, B)
        self.omega_cols = np.asarray(omega_cols, dtype=int)
        self.vref_y = np.asarray(vref_y, dtype=int)  # positions in y of the exciters' vref

    def init(self) -> np.ndarray:
        return np.zeros((self.n, 3))

    def _chain(self, ctx, p):
        xv = self._states(ctx.x)
        v1, v2, v3 = xv[..., 0], xv[..., 1], xv[..., 2]
        u = ctx.x[:, self.omega_cols] - 1.0
        w = p["Kw"] * u + v1
        r1, r3 = p["T1"] / p["T2"], p["T3"] / p["T4"]
        y2 = v2 + r1 * w
        y3 = v3 + r3 * y2
        return v1, v2, v3, w, y2, y3, r1, r3

    KERNEL_PARAMS = ("Kw", "T1", "T2", "T3", "T4", "vs_min", "vs_max")

    def kernel_params(self) -> tuple:
        """``(x_idx, omega_cols, vref_y, prm, limits)``."""
        return (np.ascontiguousarray(self.x_idx, dtype=np.int64),
                self.omega_cols.astype(np.int64), self.vref_y.astype(np.int64),
                self.packed_params(), bool(self.limits_active))

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        c1, c2, c3 = (self.col(k) for k in self.STATES)
        cw = self.omega_cols
        rows = self.layout.nx + self.vref_y
        return self._positions([
            (c1, cw), (c1, c1), (c2, cw), (c2, c1), (c2, c2), (c3, cw), (c3, c1), (c3, c2),
            (c3, c3), (rows, c3), (rows, c2), (rows, c1), (rows, cw)])

    def active_limits(self, x, y):
        ctx = EvalContext(x=x, y=y, sel=np.arange(x.shape[0]), layout=self.layout, full=True)
        y3 = self._chain(ctx, self.p)[5]
        out = {}
        for k, lab in enumerate(self.labels):
            out[f"{lab}.vs_max"] = y3[:, k] >= self.p["vs_max"][:, k]
            out[f"{lab}.vs_min"] = y3[:, k] <= self.p["vs_min"][:, k]
        return out


# ---------------------------------------------------------------------------- kernels
# One realisation ``b`` (see simcore.models.gsc); parameters PSS2Model.kernel_params.
KW, T1, T2, T3, T4, VS_MIN, VS_MAX = range(7)


@kernel
def pss2_residual(b, x, y, x_idx, omega_cols, vref_y, prm, limits, f, g):
    for k in range(vref_y.shape[0]):
        p = prm[b, k]
        v1, v2, v3 = x[x_idx[k, 0]], x[x_idx[k, 1]], x[x_idx[k, 2]]
        w = p[KW] * (x[omega_cols[k]] - 1.0) + v1
        r1, r3 = p[T1] / p[T2], p[T3] / p[T4]
        y2 = v2 + r1 * w
        y3 = v3 + r3 * y2
        f[x_idx[k, 0]] = -w
        f[x_idx[k, 1]] = (1 - r1) * w - v2
        f[x_idx[k, 2]] = (1 - r3) * y2 - v3
        vs = y3
        if limits and y3 == y3:  # clip (NaN stays NaN)
            vs = min(max(y3, p[VS_MIN]), p[VS_MAX])
        g[vref_y[k]] += vs


@kernel
def pss2_jacobian(b, x, y, x_idx, omega_cols, vref_y, prm, limits, vals):
    """``vals`` entry-major (``e n + k``) at PSS2Model.jacobian_positions."""
    n = vref_y.shape[0]
    for k in range(n):
        p = prm[b, k]
        v1, v2, v3 = x[x_idx[k, 0]], x[x_idx[k, 1]], x[x_idx[k, 2]]
        kw = p[KW]
        w = kw * (x[omega_cols[k]] - 1.0) + v1
        r1, r3 = p[T1] / p[T2], p[T3] / p[T4]
        y3 = v3 + r3 * (v2 + r1 * w)
        s = 1.0
        if limits:
            s = 1.0 if (y3 > p[VS_MIN] and y3 < p[VS_MAX]) else 0.0
        a1, a3 = 1 - r1, 1 - r3
        vals[k] = -kw
        vals[n + k] = -1.0
        vals[2 * n + k] = a1 * kw
        vals[3 * n + k] = a1
        vals[4 * n + k] = -1.0
        vals[5 * n + k] = a3 * r1 * kw
        vals[6 * n + k] = a3 * r1
        vals[7 * n + k] = a3
        vals[8 * n + k] = -1.0
        vals[9 * n + k] = s
        vals[10 * n + k] = s * r3
        vals[11 * n + k] = s * r3 * r1
        vals[12 * n + k] = s * r3 * r1 * kw


@njit
def _residual_batch(sel, X, Y, x_idx, omega_cols, vref_y, prm, limits, F, G):
    for i in range(sel.shape[0]):
        pss2_residual(sel[i], X[i], Y[i], x_idx, omega_cols, vref_y, prm, limits, F[i], G[i])


@njit
def _jacobian_batch(sel, X, Y, x_idx, omega_cols, vref_y, prm, limits, vals):
    for i in range(sel.shape[0]):
        pss2_jacobian(sel[i], X[i], Y[i], x_idx, omega_cols, vref_y, prm, limits, vals[i])


PSS2Model.KERNELS = (pss2_residual, pss2_jacobian, _residual_batch, _jacobian_batch)
