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

    def residual(self, ctx: EvalContext) -> None:
        st = self.status[ctx.sel]
        ctx.add_bus_power_real(self.bus_pos, st * self.p, st * self.q)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        return []

    def mass_blocks(self, B: int) -> list[Block]:
        return []

    def angle_stiff(self) -> np.ndarray:
        return np.zeros(self.B, dtype=bool)
