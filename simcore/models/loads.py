"""ZIP loads plus the sustained constant-power steps of the load-step contingency.

``P = P_0 (a_z (v/v_0)^2 + a_i (v/v_0) + a_p)``, same for ``Q`` with its own coefficients
(``v_0`` = power-flow voltage, so the initial point matches the power flow). The default is
constant power (``a_p = 1``), as in Dome/PSAT. Loads draw power: it is subtracted from the
bus balances. Loads do not depend on angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.dae import Block, EvalContext, Layout
from simcore.jit import kernel, njit
from simcore.models.blocks import kernel_rows
from simcore.models.gsc import ModelError, _groups_with_unique_buses

LOAD_MODELS = {"p": (0.0, 0.0, 1.0), "i": (0.0, 1.0, 0.0), "z": (1.0, 0.0, 0.0)}


@dataclass(frozen=True)
class ZIPCoefficients:
    """Shares of constant impedance, current and power; each triple sums to 1."""

    p: tuple[float, float, float] = (0.0, 0.0, 1.0)
    q: tuple[float, float, float] = (0.0, 0.0, 1.0)

    @staticmethod
    def named(model: str) -> ZIPCoefficients:
        if model not in LOAD_MODELS:
            raise ModelError(f"load_model: {model!r} is not one of {sorted(LOAD_MODELS)}")
        c = LOAD_MODELS[model]
        return ZIPCoefficients(c, c)

    def __post_init__(self) -> None:
        for name, triple in (("p", self.p), ("q", self.q)):
            if len(triple) != 3 or abs(sum(triple) - 1.0) > 1e-9:
                raise ModelError(f"zip.{name}: three shares summing to 1 expected, got {triple}")


class ZIPLoadModel:
    """All loads of the case, and a per-realisation extra constant-power demand per bus."""

    name = "zip_load"

    def __init__(self, layout: Layout, bus_pos, p0, q0, coeffs: ZIPCoefficients, B: int):
        self.layout = layout
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self._unique_bus_groups = _groups_with_unique_buses(self.bus_pos)
        self.p0 = np.asarray(p0, dtype=float)
        self.q0 = np.asarray(q0, dtype=float)
        self.coeffs = coeffs
        self.v0 = np.ones(self.bus_pos.size)
        self._extra = np.zeros((B, layout.n_bus), dtype=complex)  # constant-power steps, pu sys
        self.constant_power = coeffs == ZIPCoefficients()
        self._g_const: np.ndarray | None = None  # (B, 2 n_bus) constant demand, see residual
        self._kernel_params: tuple | None = None  # (inputs, arguments), see kernel_params

    @property
    def extra(self) -> np.ndarray:
        """Sustained constant-power demand per realisation and bus ``(B, n_bus)``, pu system
        (read-only: change it with :meth:`add_extra`)."""
        view = self._extra.view()
        view.setflags(write=False)
        return view

    def add_extra(self, bus_pos: int, s) -> None:
        """Add a sustained constant-power demand ``s`` (scalar or ``(B,)`` complex, pu system)
        at bus position ``bus_pos``."""
        self._extra[:, bus_pos] += s
        self._g_const = None

    def init(self, v: np.ndarray) -> None:
        self.v0 = v[self.bus_pos].copy()

    def _shape(self, r: np.ndarray, c: tuple[float, float, float]):
        az, ai, ap = c
        return az * r**2 + ai * r + ap, (2 * az * r + ai)

    def demand(self, v_bus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Load power ``(b, n_load)`` complex and its derivative w.r.t. the bus voltage."""
        r = v_bus[:, self.bus_pos] / self.v0
        fp, dfp = self._shape(r, self.coeffs.p)
        fq, dfq = self._shape(r, self.coeffs.q)
        s = self.p0 * fp + 1j * self.q0 * fq
        ds_dv = (self.p0 * dfp + 1j * self.q0 * dfq) / self.v0
        return s, ds_dv

    def constant_demand(self) -> np.ndarray:
        """``(B, 2 n_bus)``: the voltage-independent demand (steps, and constant-power loads)
        as it enters the P and Q balances."""
        if self._g_const is None:
            n = self.layout.n_bus
            s = self._extra.copy()
            if self.constant_power:
                np.add.at(s, (slice(None), self.bus_pos), self.p0 + 1j * self.q0)
            self._g_const = np.concatenate([s.real, s.imag], axis=1)
            assert self._g_const.shape[1] == 2 * n
        return self._g_const

    def kernel_params(self) -> tuple:
        """The arguments :func:`zip_residual` and :func:`zip_jacobian` take after ``b, y``:
        ``(n_bus, bus, p0, q0, v0, shares, const)``; no voltage-dependent loads (``bus``
        empty) when every load is constant power (its demand is in ``const``). Built once and
        again when one of the arrays it holds is replaced (``init``, a new constant demand)."""
        const = self.constant_demand()
        key = (self.p0, self.q0, self.v0, self.coeffs, const)
        cached = self._kernel_params
        if cached is None or any(a is not b for a, b in zip(cached[0], key, strict=True)):
            if self.constant_power:
                bus, p0, q0, v0 = (np.zeros(0, dtype=np.int64), *np.zeros((3, 0)))
            else:
                bus, p0, q0, v0 = self.bus_pos.astype(np.int64), self.p0, self.q0, self.v0
            shares = np.array([*self.coeffs.p, *self.coeffs.q], dtype=float)
            self._kernel_params = cached = (key, (self.layout.n_bus, bus, p0, q0, v0, shares,
                                                  const))
        return cached[1]

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns ``(2 n_load,)`` of the values :func:`zip_jacobian` writes (none
        for constant power)."""
        if self.constant_power:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        lay, pos = self.layout, self.bus_pos
        rows = np.concatenate([lay.p_row(pos), lay.q_row(pos)]).astype(np.int64)
        return rows, np.concatenate([lay.v_col(pos)] * 2).astype(np.int64)

    def residual(self, ctx: EvalContext) -> None:
        _residual_batch(kernel_rows(ctx.sel), ctx.y, *self.kernel_params(), ctx.g)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        if self.constant_power:
            return []
        b, n = ctx.y.shape[0], self.bus_pos.size
        vals = np.empty((b, 2 * n))
        _jacobian_batch(kernel_rows(ctx.sel), ctx.y, *self.kernel_params(), vals)
        rows, cols = self.jacobian_positions()
        blocks: list[Block] = []
        for group in self._unique_bus_groups:
            for part in (group, n + group):  # P rows, then Q rows
                blocks.append(Block(rows[part], cols[part], vals[:, part]))
        return blocks

    def mass_blocks(self, B: int) -> list[Block]:
        return []

    def angle_stiff(self) -> np.ndarray:
        return np.zeros(self._extra.shape[0], dtype=bool)


# ---------------------------------------------------------------------------- kernels
# The equations, once, for one realisation ``b`` (see simcore.models.gsc): ``y = [theta, v,
# ...]``, ``g (ny,)``; ``shares (6,)`` a_z, a_i, a_p of P, then of Q; ``const (B, 2 n_bus)``.


@kernel
def zip_residual(b, y, nb, bus, p0, q0, v0, shares, const, g):
    """Subtracts the voltage-dependent demand, then the constant demand, from the balances."""
    az_p, ai_p, ap_p, az_q, ai_q, ap_q = (shares[0], shares[1], shares[2], shares[3],
                                          shares[4], shares[5])
    for k in range(bus.shape[0]):
        i = bus[k]
        r = y[nb + i] / v0[k]
        g[i] -= p0[k] * (az_p * r * r + ai_p * r + ap_p)
        g[nb + i] -= q0[k] * (az_q * r * r + ai_q * r + ap_q)
    for i in range(2 * nb):
        g[i] -= const[b, i]


@kernel
def zip_jacobian(b, y, nb, bus, p0, q0, v0, shares, const, vals):
    """``vals (2 n_load,)``: d(-P)/dv of every load, then d(-Q)/dv."""
    n = bus.shape[0]
    for k in range(n):
        r = y[nb + bus[k]] / v0[k]
        vals[k] = -(p0[k] * (2 * shares[0] * r + shares[1]) / v0[k])
        vals[n + k] = -(q0[k] * (2 * shares[3] * r + shares[4]) / v0[k])


@njit
def _residual_batch(sel, Y, nb, bus, p0, q0, v0, shares, const, G):
    for i in range(sel.shape[0]):
        zip_residual(sel[i], Y[i], nb, bus, p0, q0, v0, shares, const, G[i])


@njit
def _jacobian_batch(sel, Y, nb, bus, p0, q0, v0, shares, const, vals):
    for i in range(sel.shape[0]):
        zip_jacobian(sel[i], Y[i], nb, bus, p0, q0, v0, shares, const, vals[i])
