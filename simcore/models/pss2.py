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
from simcore.models.control import ControlModel, clip_with_slope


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

    def residual(self, ctx: EvalContext) -> None:
        p = self._params(ctx)
        _, v2, v3, w, y2, y3, r1, r3 = self._chain(ctx, p)
        fv = self._states(ctx.f)
        fv[..., 0] = -w
        fv[..., 1] = (1 - r1) * w - v2
        fv[..., 2] = (1 - r3) * y2 - v3
        vs, _ = clip_with_slope(y3, p["vs_min"], p["vs_max"], self.limits_active)
        ctx.g[:, self.vref_y] += vs

    def jacobian(self, ctx: EvalContext):
        p = self._params(ctx)
        *_, y3, r1, r3 = self._chain(ctx, p)
        _, s = clip_with_slope(y3, p["vs_min"], p["vs_max"], self.limits_active)
        kw = p["Kw"]
        c1, c2, c3 = (self.col(k) for k in self.STATES)
        cw = self.omega_cols
        a1, a3 = 1 - r1, 1 - r3
        rows = self.layout.nx + self.vref_y
        ent = [
            (c1, cw, -kw), (c1, c1, -1.0),
            (c2, cw, a1 * kw), (c2, c1, a1), (c2, c2, -1.0),
            (c3, cw, a3 * r1 * kw), (c3, c1, a3 * r1), (c3, c2, a3), (c3, c3, -1.0),
            (rows, c3, s), (rows, c2, s * r3), (rows, c1, s * r3 * r1),
            (rows, cw, s * r3 * r1 * kw),
        ]
        return self.blocks(ent, ctx.x.shape[0])

    def active_limits(self, x, y):
        ctx = EvalContext(x=x, y=y, sel=np.arange(x.shape[0]), layout=self.layout, full=True)
        y3 = self._chain(ctx, self.p)[5]
        out = {}
        for k, lab in enumerate(self.labels):
            out[f"{lab}.vs_max"] = y3[:, k] >= self.p["vs_max"][:, k]
            out[f"{lab}.vs_min"] = y3[:, k] <= self.p["vs_min"][:, k]
        return out
