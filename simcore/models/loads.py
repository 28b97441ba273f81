"""ZIP loads plus the sustained constant-power steps of the load-step contingency.

``P = P_0 (a_z (v/v_0)^2 + a_i (v/v_0) + a_p)``, same for ``Q`` with its own coefficients
(``v_0`` = power-flow voltage, so the initial point matches the power flow). The default is
constant power (``a_p = 1``), as in Dome/PSAT. Loads draw power: it is subtracted from the
bus balances. Loads do not depend on angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.dae import Block, EvalContext, Layout, bus_power_block
from simcore.models.gsc import ModelError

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
        self.p0 = np.asarray(p0, dtype=float)
        self.q0 = np.asarray(q0, dtype=float)
        self.coeffs = coeffs
        self.v0 = np.ones(self.bus_pos.size)
        self._extra = np.zeros((B, layout.n_bus), dtype=complex)  # constant-power steps, pu sys
        self._unique = np.unique(self.bus_pos).size == self.bus_pos.size
        self.constant_power = coeffs == ZIPCoefficients()
        self._g_const: np.ndarray | None = None  # (B, 2 n_bus) constant demand, see residual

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

    def residual(self, ctx: EvalContext) -> None:
        if not self.constant_power:
            s, _ = self.demand(ctx.v)
            ctx.add_bus_power(self.bus_pos, -s, self._unique)
        const = self.constant_demand()
        ctx.g[:, : 2 * self.layout.n_bus] -= const if ctx.full else const[ctx.sel]

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        if self.constant_power:
            return []
        _, ds_dv = self.demand(ctx.v)
        blocks: list[Block] = []
        for group in _unique_groups(self.bus_pos):
            pos = self.bus_pos[group]
            blocks += bus_power_block(self.layout, pos, self.layout.v_col(pos), -ds_dv[:, group])
        return blocks

    def mass_blocks(self, B: int) -> list[Block]:
        return []

    def angle_stiff(self) -> np.ndarray:
        return np.zeros(self._extra.shape[0], dtype=bool)


def _unique_groups(bus_pos: np.ndarray) -> list[np.ndarray]:
    from simcore.models.gsc import _groups_with_unique_buses

    return _groups_with_unique_buses(bus_pos)
