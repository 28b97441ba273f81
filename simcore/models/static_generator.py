"""Generator without dynamics: a constant ``P + jQ`` injection (pu system base).

``P + jQ`` is the generator's power-flow output; it injects ``status * (P + jQ)`` into its bus
whatever the voltage (no states, no algebraic variables, no Jacobian entries: the injection does
not depend on any variable). It does not take up a change of the load: the other units' controls
do. It has no frequency, so the criteria, the metrics and the centre of inertia never see it;
a trip (``status`` 0) removes the injection.
"""

from __future__ import annotations

import numpy as np

from simcore.dae import Block, EvalContext, Layout
from simcore.jit import kernel, njit
from simcore.models.blocks import kernel_rows


class StaticGeneratorModel:
    """All static generators of a system; ``gen_positions`` are their positions in
    ``case.generators``."""

    name = "static_gen"

    def __init__(self, layout: Layout, bus_pos, labels: list[str], B: int,
                 gen_positions=None):
        self.layout = layout
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self.n = self.bus_pos.size
        self.B = B
        self.labels = labels
        self.gen_positions = (None if gen_positions is None
                              else np.asarray(gen_positions, dtype=int))
        self.status = np.ones((B, self.n))  # 0 once tripped
        self.p = np.zeros(self.n)
        self.q = np.zeros(self.n)

    def init(self, s_gen_sys: np.ndarray) -> None:
        """Set the injections from the power-flow generation ``(n,)`` (pu system base)."""
        s = np.asarray(s_gen_sys, dtype=complex)
        self.p, self.q = s.real.copy(), s.imag.copy()

    def injection(self, sel: np.ndarray) -> np.ndarray:
        """``P + jQ`` into each bus, ``(b, n)`` pu system base (zero once tripped)."""
        return self.status[sel] * (self.p + 1j * self.q)

    def kernel_params(self) -> tuple:
        """The arguments of :func:`static_gen_residual` after ``b``: ``(n_bus, bus, p, q,
        status)``; ``status`` is the model's own array (a trip shows at once)."""
        return (self.layout.n_bus, self.bus_pos.astype(np.int64),
                np.ascontiguousarray(self.p, dtype=float),
                np.ascontiguousarray(self.q, dtype=float), self.status)

    def residual(self, ctx: EvalContext) -> None:
        _residual_batch(kernel_rows(ctx.sel), *self.kernel_params(), ctx.g)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        return []

    def mass_blocks(self, B: int) -> list[Block]:
        return []

    def angle_stiff(self) -> np.ndarray:
        return np.zeros(self.B, dtype=bool)


# ---------------------------------------------------------------------------- kernels
@kernel
def static_gen_residual(b, nb, bus, p, q, status, g):
    """Adds ``status (P + jQ)`` of every static generator to its bus balances (realisation
    ``b``)."""
    for k in range(bus.shape[0]):
        w = status[b, k]
        g[bus[k]] += w * p[k]
        g[nb + bus[k]] += w * q[k]


@njit
def _residual_batch(sel, nb, bus, p, q, status, G):
    for i in range(sel.shape[0]):
        static_gen_residual(sel[i], nb, bus, p, q, status, G[i])
