"""Infinite bus: a bus held at fixed voltage magnitude and angle.

Adds the injections ``P_ib + j Q_ib`` (pu system base) as algebraic variables and the equations
``v - v_ref = 0``, ``theta - theta_ref = 0``. It fixes the angle reference, so a system with an
infinite bus has no structural zero mode. The equations are the compiled kernels
:func:`infinite_bus_residual` and :func:`infinite_bus_jacobian`, which the numpy batched path
and the compiled Newton kernel (simcore.compiled) both call.
"""

from __future__ import annotations

import numpy as np

from simcore.dae import Block, Layout
from simcore.jit import kernel, njit
from simcore.models.blocks import BlockBuilder, KernelEvaluation


class InfiniteBusModel(KernelEvaluation):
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
        self._builder = BlockBuilder(layout)

    def init(self, v: np.ndarray, theta: np.ndarray, s_gen_sys: np.ndarray) -> np.ndarray:
        self.v_ref = v[self.bus_pos].copy()
        self.theta_ref = theta[self.bus_pos].copy()
        return np.stack([s_gen_sys.real, s_gen_sys.imag], -1)  # (n, 2) initial algebraics

    def kernel_params(self) -> tuple:
        """The arguments of :func:`infinite_bus_residual` after ``b, x, y``: ``(n_bus, bus,
        y_idx (n, 2), ref (n, 2))``, ``ref`` the held ``v_ref, theta_ref``."""
        return (self.layout.n_bus, self.bus_pos.astype(np.int64),
                np.ascontiguousarray(self.y_idx, dtype=np.int64),
                np.ascontiguousarray(np.stack([self.v_ref, self.theta_ref], -1), dtype=float))

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Entry-major: ``(P row, P_ib), (Q row, Q_ib), (P_ib row, v), (Q_ib row, theta)``."""
        lay = self.layout
        py, qy = lay.nx + self.y_idx[:, 0], lay.nx + self.y_idx[:, 1]
        rows = [lay.p_row(self.bus_pos), lay.q_row(self.bus_pos), py, qy]
        cols = [py, qy, lay.v_col(self.bus_pos), lay.theta_col(self.bus_pos)]
        return (np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64))

    def mass_blocks(self, B: int) -> list[Block]:
        return []

    def angle_stiff(self) -> np.ndarray:
        return np.ones(self.B, dtype=bool)


# ---------------------------------------------------------------------------- kernels
# One realisation ``b``; parameters InfiniteBusModel.kernel_params.
@kernel
def infinite_bus_residual(b, x, y, nb, bus, y_idx, ref, f, g):
    """Adds ``P_ib + j Q_ib`` to the bus balances and sets the two holding equations."""
    for k in range(bus.shape[0]):
        g[bus[k]] += y[y_idx[k, 0]]
        g[nb + bus[k]] += y[y_idx[k, 1]]
        g[y_idx[k, 0]] += y[nb + bus[k]] - ref[k, 0]
        g[y_idx[k, 1]] += y[bus[k]] - ref[k, 1]


@kernel
def infinite_bus_jacobian(b, x, y, nb, bus, y_idx, ref, vals):
    """``vals`` entry-major (``e n + k``) at InfiniteBusModel.jacobian_positions: all ones."""
    for i in range(4 * bus.shape[0]):
        vals[i] = 1.0


@njit
def _residual_batch(sel, X, Y, nb, bus, y_idx, ref, F, G):
    for i in range(sel.shape[0]):
        infinite_bus_residual(sel[i], X[i], Y[i], nb, bus, y_idx, ref, F[i], G[i])


@njit
def _jacobian_batch(sel, X, Y, nb, bus, y_idx, ref, vals):
    for i in range(sel.shape[0]):
        infinite_bus_jacobian(sel[i], X[i], Y[i], nb, bus, y_idx, ref, vals[i])


InfiniteBusModel.KERNELS = (infinite_bus_residual, infinite_bus_jacobian, _residual_batch,
                            _jacobian_batch)
