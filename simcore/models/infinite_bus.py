"""Infinite bus: a bus held at fixed voltage magnitude and angle.

Adds the injections ``P_ib + j Q_ib`` (pu system base) as algebraic variables and the equations
``v - v_ref = 0``, ``theta - theta_ref = 0``. It fixes the angle reference, so a system with an
infinite bus has no structural zero mode.
"""

from __future__ import annotations

import numpy as np

from simcore.dae import Block, EvalContext, Layout


class InfiniteBusModel:
    name = "infinite_bus"

    def __init__(self, layout: Layout, bus_pos, labels: list[str], B: int):
        self.layout = layout
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self.n = self.bus_pos.size
        self.B = B
        start = layout.add_algebs([f"{lab}.{q}" for lab in labels for q in ("p", "q")])
        self.y_idx = start + np.arange(2 * self.n).reshape(self.n, 2)  # positions in y
        self.v_ref = np.ones(self.n)
        self.theta_ref = np.zeros(self.n)

    def init(self, v: np.ndarray, theta: np.ndarray, s_gen_sys: np.ndarray) -> np.ndarray:
        self.v_ref = v[self.bus_pos].copy()
        self.theta_ref = theta[self.bus_pos].copy()
        return np.stack([s_gen_sys.real, s_gen_sys.imag], -1)  # (n, 2) initial algebraics

    def residual(self, ctx: EvalContext) -> None:
        p = ctx.y[:, self.y_idx[:, 0]]
        q = ctx.y[:, self.y_idx[:, 1]]
        ctx.add_bus_power(self.bus_pos, p + 1j * q)
        ctx.g[:, self.y_idx[:, 0]] = ctx.v[:, self.bus_pos] - self.v_ref
        ctx.g[:, self.y_idx[:, 1]] = ctx.theta[:, self.bus_pos] - self.theta_ref

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        lay = self.layout
        b = ctx.x.shape[0]
        ones = np.ones((b, self.n))
        py, qy = lay.nx + self.y_idx[:, 0], lay.nx + self.y_idx[:, 1]
        return [
            Block(lay.p_row(self.bus_pos), py, ones),
            Block(lay.q_row(self.bus_pos), qy, ones),
            Block(py, lay.v_col(self.bus_pos), ones),
            Block(qy, lay.theta_col(self.bus_pos), ones),
        ]

    def mass_blocks(self, B: int) -> list[Block]:
        return []

    def angle_stiff(self) -> np.ndarray:
        return np.ones(self.B, dtype=bool)
