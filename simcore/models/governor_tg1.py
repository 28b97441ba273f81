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

from simcore.jit import kernel, njit
from simcore.models.control import ControlModel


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

    KERNEL_PARAMS = ("R", "Tc", "T3", "T4", "T5", "t_min", "t_max")

    def kernel_params(self) -> tuple:
        """``(x_idx, omega_cols, pm_y, prm, setp, limits)``: ``setp (n, 2)`` p_ref, pm_0."""
        sp = self.setpoints
        return (np.ascontiguousarray(self.x_idx, dtype=np.int64),
                self.omega_cols.astype(np.int64), self.pm_y.astype(np.int64),
                self.packed_params(),
                np.ascontiguousarray(np.stack([sp["p_ref"], sp["pm_0"]], -1)),
                bool(self.limits_active))

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        c1, c2, c3 = (self.col(s) for s in self.STATES)
        rows = self.layout.nx + self.pm_y
        return self._positions([
            (c1, self.omega_cols), (c1, c1), (c2, c1), (c2, c2), (c3, c2), (c3, c1), (c3, c3),
            (rows, c3), (rows, c2), (rows, c1)])

    def active_limits(self, x, y):
        omega = x[:, self.omega_cols]
        raw = self.setpoints["p_ref"] + (1.0 - omega) / self.p["R"]
        out = {}
        for k, lab in enumerate(self.labels):
            out[f"{lab}.t_max"] = raw[:, k] >= self.p["t_max"][:, k]
            out[f"{lab}.t_min"] = raw[:, k] <= self.p["t_min"][:, k]
        return out


# ---------------------------------------------------------------------------- kernels
# One realisation ``b`` (see simcore.models.gsc); parameters GovernorTG1Model.kernel_params.
R, TC, T3, T4, T5, T_MIN, T_MAX = range(7)


@kernel
def _tin(p, raw, limits):
    """``clip(raw, t_min, t_max)`` and its slope (1 inside, 0 on a limit); as is without
    limits."""
    if not limits:
        return raw, 1.0
    out = max(raw, p[T_MIN]) if raw == raw else raw  # NaN stays NaN
    out = min(out, p[T_MAX]) if out == out else out
    return out, 1.0 if (raw > p[T_MIN] and raw < p[T_MAX]) else 0.0


@kernel
def tg1_residual(b, x, y, x_idx, omega_cols, pm_y, prm, setp, limits, f, g):
    for k in range(pm_y.shape[0]):
        p = prm[b, k]
        tg1, tg2, tg3 = x[x_idx[k, 0]], x[x_idx[k, 1]], x[x_idx[k, 2]]
        tin = _tin(p, setp[k, 0] + (1.0 - x[omega_cols[k]]) / p[R], limits)[0]
        r3, r4 = p[T3] / p[TC], p[T4] / p[T5]
        f[x_idx[k, 0]] = tin - tg1
        f[x_idx[k, 1]] = (1 - r3) * tg1 - tg2
        f[x_idx[k, 2]] = (1 - r4) * (tg2 + r3 * tg1) - tg3
        g[pm_y[k]] += tg3 + r4 * (tg2 + r3 * tg1) - setp[k, 1]


@kernel
def tg1_jacobian(b, x, y, x_idx, omega_cols, pm_y, prm, setp, limits, vals):
    """``vals`` entry-major (``e n + k``) at GovernorTG1Model.jacobian_positions."""
    n = pm_y.shape[0]
    for k in range(n):
        p = prm[b, k]
        slope = _tin(p, setp[k, 0] + (1.0 - x[omega_cols[k]]) / p[R], limits)[1]
        r3, r4 = p[T3] / p[TC], p[T4] / p[T5]
        vals[k] = -slope / p[R]
        vals[n + k] = -1.0
        vals[2 * n + k] = 1 - r3
        vals[3 * n + k] = -1.0
        vals[4 * n + k] = 1 - r4
        vals[5 * n + k] = (1 - r4) * r3
        vals[6 * n + k] = -1.0
        vals[7 * n + k] = 1.0
        vals[8 * n + k] = r4
        vals[9 * n + k] = r4 * r3


@njit
def _residual_batch(sel, X, Y, x_idx, omega_cols, pm_y, prm, setp, limits, F, G):
    for i in range(sel.shape[0]):
        tg1_residual(sel[i], X[i], Y[i], x_idx, omega_cols, pm_y, prm, setp, limits, F[i],
                     G[i])


@njit
def _jacobian_batch(sel, X, Y, x_idx, omega_cols, pm_y, prm, setp, limits, vals):
    for i in range(sel.shape[0]):
        tg1_jacobian(sel[i], X[i], Y[i], x_idx, omega_cols, pm_y, prm, setp, limits, vals[i])


GovernorTG1Model.KERNELS = (tg1_residual, tg1_jacobian, _residual_batch, _jacobian_batch)
