"""What a run records for its plots besides the state: representative bus voltages and the
active/reactive output of the converters and of named generator buses.

Representative buses: one per area (``Bus.area``; a case without areas is one area 0), the
bus of the highest nominal voltage there, ties broken by the largest power-flow generation at
the bus, then the lowest bus number. Powers are read from each generating model's own
residual (its injection into the bus balances), pu system base; the units sharing a bus are
summed.
"""

from __future__ import annotations

import numpy as np

from simcore.case import Case

CONVERTER_MODELS = ("gsc",)
NOT_GENERATION = ("zip_load",)


def representative_buses(case: Case, gen_p: np.ndarray | None = None) -> list[int]:
    """One bus number per area, in area order (see the module docstring)."""
    at_bus: dict[int, float] = {}
    if gen_p is not None:
        for g, p in zip(case.generators, gen_p, strict=True):
            at_bus[g.bus] = at_bus.get(g.bus, 0.0) + float(p)
    best: dict[int, tuple] = {}
    for b in case.buses:
        key = (b.base_kv, at_bus.get(b.number, 0.0), -b.number)
        if b.area not in best or key > best[b.area]:
            best[b.area] = key
    return [-best[a][2] for a in sorted(best)]


class PowerRecorder:
    """Integrator observer: per accepted step, ``(B,)`` total P and Q of the converters and
    of every generating model at the buses ``bus_pos`` (pu system base)."""

    def __init__(self, system, bus_pos: np.ndarray):
        self.system = system
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self.gen_models = [m for m in system.models if getattr(m, "name", "") not in
                           NOT_GENERATION and hasattr(m, "bus_pos")]
        self.t: list[float] = []
        self.rows: list[dict[str, np.ndarray]] = []

    def _take(self, z: np.ndarray) -> dict[str, np.ndarray]:
        lay, sys_ = self.system.layout, self.system
        nb = lay.n_bus
        x, y = z[:, : lay.nx], z[:, lay.nx :]
        sel = np.arange(z.shape[0])
        conv = np.zeros((z.shape[0], 2))
        gen = np.zeros((z.shape[0], 2, self.bus_pos.size))
        for model in self.gen_models:
            ctx = sys_.context(x, y, sel)
            ctx.f, ctx.g = np.zeros_like(x), np.zeros_like(y)
            with np.errstate(all="ignore"):
                model.residual(ctx)
            p, q = ctx.g[:, :nb], ctx.g[:, nb : 2 * nb]
            if model.name in CONVERTER_MODELS:
                conv += np.stack([p.sum(axis=1), q.sum(axis=1)], axis=1)
            gen += np.stack([p[:, self.bus_pos], q[:, self.bus_pos]], axis=1)
        return {"conv": conv, "gen": gen}

    def start(self, t, z, offset) -> None:
        self.t, self.rows = [t], [self._take(z)]

    def step(self, t0, t1, z0, z1, offset, alive) -> None:
        self.t.append(t1)
        self.rows.append(self._take(z1))

    def series(self) -> dict[str, np.ndarray]:
        """``p_gsc``, ``q_gsc`` ``(B, T)`` and ``p_gen``, ``q_gen`` ``(B, T, k)``."""
        conv = np.stack([r["conv"] for r in self.rows], axis=1)
        gen = np.stack([r["gen"] for r in self.rows], axis=1)
        return {"p_gsc": conv[..., 0], "q_gsc": conv[..., 1],
                "p_gen": gen[:, :, 0, :], "q_gen": gen[:, :, 1, :]}
