"""Turbine governor PSAT type 1, per machine base.

States ``tg1, tg2, tg3``; input the machine's speed ``omega`` (pu)::

    tin = clip(p_ref + (1 - omega) / R, t_min, t_max)
    Ts tg1' = tin - tg1
    Tc tg2' = (1 - T3/Tc) tg1 - tg2
    T5 tg3' = (1 - T4/T5) (tg2 + T3/Tc tg1) - tg3
    tm      = tg3 + T4/T5 (tg2 + T3/Tc tg1)

``p_ref`` is the machine's initial ``pm``; ``tm`` drives the machine: it adds ``tm - pm_0`` to
the machine's ``pm`` row. The input limit is a clip (the lags after it cannot wind up).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from simcore.dae import EvalContext
from simcore.models.control import ControlModel, clip_with_slope


class GovernorTG1Model(ControlModel):
    name = "governor_tg1"
    STATES = ("tg1", "tg2", "tg3")
    MASS: ClassVar[dict[str, str]] = {"tg1": "Ts", "tg2": "Tc", "tg3": "T5"}

    def __init__(self, layout, data, labels, B, omega_cols, pm_y):
        super().__init__(layout, data, labels, B)
        self.omega_cols = np.asarray(omega_cols, dtype=int)
        self.pm_y = np.asarray(pm_y, dtype=int)  # positions in y of the machines' pm

    def init(self, pm0: np.ndarray) -> np.ndarray:
        p = {k: val[0] for k, val in self.p.items()}
        tg1 = pm0.copy()
        tg2 = (1 - p["T3"] / p["Tc"]) * tg1
        tg3 = (1 - p["T4"] / p["T5"]) * (tg2 + p["T3"] / p["Tc"] * tg1)
        self.setpoints = {"p_ref": pm0.copy(), "pm_0": pm0.copy()}
        return np.stack([tg1, tg2, tg3], -1)

    def _tin(self, ctx, p):
        omega = ctx.x[:, self.omega_cols]
        raw = self.setpoints["p_ref"] + (1.0 - omega) / p["R"]
        return clip_with_slope(raw, p["t_min"], p["t_max"], self.limits_active)

    def residual(self, ctx: EvalContext) -> None:
        p = self._params(ctx)
        xv = self._states(ctx.x)
        tg1, tg2, tg3 = xv[..., 0], xv[..., 1], xv[..., 2]
        tin, _ = self._tin(ctx, p)
        r3, r4 = p["T3"] / p["Tc"], p["T4"] / p["T5"]
        fv = self._states(ctx.f)
        fv[..., 0] = tin - tg1
        fv[..., 1] = (1 - r3) * tg1 - tg2
        fv[..., 2] = (1 - r4) * (tg2 + r3 * tg1) - tg3
        tm = tg3 + r4 * (tg2 + r3 * tg1)
        ctx.g[:, self.pm_y] += tm - self.setpoints["pm_0"]

    def jacobian(self, ctx: EvalContext):
        p = self._params(ctx)
        _, slope = self._tin(ctx, p)
        r3, r4 = p["T3"] / p["Tc"], p["T4"] / p["T5"]
        c1, c2, c3 = (self.col(s) for s in self.STATES)
        rows = self.layout.nx + self.pm_y
        ent = [
            (c1, self.omega_cols, -slope / p["R"]), (c1, c1, -1.0),
            (c2, c1, 1 - r3), (c2, c2, -1.0),
            (c3, c2, 1 - r4), (c3, c1, (1 - r4) * r3), (c3, c3, -1.0),
            (rows, c3, 1.0), (rows, c2, r4), (rows, c1, r4 * r3),
        ]
        return self.blocks(ent, ctx.x.shape[0])

    def active_limits(self, x, y):
        omega = x[:, self.omega_cols]
        raw = self.setpoints["p_ref"] + (1.0 - omega) / self.p["R"]
        out = {}
        for k, lab in enumerate(self.labels):
            out[f"{lab}.t_max"] = raw[:, k] >= self.p["t_max"][:, k]
            out[f"{lab}.t_min"] = raw[:, k] <= self.p["t_min"][:, k]
        return out
