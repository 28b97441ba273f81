"""Power balance of a run: generation, load and network losses at its start and its end.

Each device model's active injection into the buses is read from its own residual (the
equations live in the models; nothing is re-derived here): generation is the sum over the
generating models (converters, machines, static and infinite-bus generators), load the
negated injection of the load model (load steps included), losses the power the network
absorbs, ``sum_k Re(V_k conj(I_k))`` (series and shunt). The check is

    generation change of the units in service at the end = lost infeed + load change
                                                            + loss change   (within 1 %)

with the lost infeed the pre-disturbance output of the units tripped during the run (their
power-flow ``P``, where the run starts) and the generation change taken over the survivors
(their start output: the start state evaluated with the end's statuses). Load and loss changes
are between the start and the end. It holds when the network equations are met at both ends
and every trip removed exactly its unit's injection (the power-flow output of the unit the
event names). All powers pu system base.
"""

from __future__ import annotations

import numpy as np

TOLERANCE_PCT = 1.0
LOAD_MODELS = ("zip_load",)
SCALE_FLOOR = 1e-6  # pu: the percentage of a run without any change is taken of this


def active_powers(system, z: np.ndarray) -> dict[str, np.ndarray]:
    """``generation``, ``load``, ``losses`` ``(B,)`` at the states ``z (B, n)`` (pu)."""
    lay = system.layout
    nb = lay.n_bus
    B = z.shape[0]
    x, y = z[:, : lay.nx], z[:, lay.nx :]
    sel = np.arange(B)
    out = {"generation": np.zeros(B), "load": np.zeros(B), "losses": np.zeros(B)}
    for model in (system.network, *system.models):
        ctx = system.context(x, y, sel)
        ctx.f, ctx.g = np.zeros_like(x), np.zeros_like(y)
        with np.errstate(all="ignore"):
            model.residual(ctx)
        p = ctx.g[:, :nb].sum(axis=1)  # injection into the buses
        if model is system.network:
            out["losses"] = -p
        elif getattr(model, "name", "") in LOAD_MODELS:
            out["load"] = out["load"] - p
        else:
            out["generation"] = out["generation"] + p
    return out


def lost_infeed(system, pf_gen_p: np.ndarray) -> np.ndarray:
    """``(B,)`` pre-disturbance output (pu) of the generators whose model status is 0 now."""
    lost = np.zeros(system.B)
    for model in system.models:
        index = getattr(model, "gen_positions", None)
        status = getattr(model, "status", None)
        if index is None or status is None:
            continue
        lost = lost + np.sum((1.0 - status) * pf_gen_p[index], axis=1)
    return lost


class PowerBalance:
    """Integrator observer keeping the start point; :meth:`result` closes the balance at the
    final states."""

    def __init__(self, system, pf_gen_p: np.ndarray):
        self.system = system
        self.pf_gen_p = np.asarray(pf_gen_p, dtype=float)
        self.start_powers: dict[str, np.ndarray] | None = None

    def start(self, t, z, offset) -> None:
        self.start_powers = active_powers(self.system, z)
        self.z_start = z.copy()

    def step(self, t0, t1, z0, z1, offset, alive) -> None:
        pass

    def result(self, z_end: np.ndarray, base_mva: float) -> dict[str, np.ndarray]:
        """``(B,)`` arrays in MW: ``generation_change_mw`` (units in service at the end),
        ``lost_infeed_mw``, ``load_change_mw``, ``loss_change_mw``, ``residual_mw``,
        ``residual_pct`` (of the larger side) and ``ok`` (within :data:`TOLERANCE_PCT`)."""
        a, b = self.start_powers, active_powers(self.system, z_end)
        lost = lost_infeed(self.system, self.pf_gen_p)
        # the survivors' start output: the start state seen with the statuses of the end
        survivors = active_powers(self.system, self.z_start)["generation"]
        gen_change = b["generation"] - survivors
        load_change = b["load"] - a["load"]
        loss_change = b["losses"] - a["losses"]
        expected = lost + load_change + loss_change
        residual = gen_change - expected
        scale = np.maximum(np.maximum(np.abs(gen_change), np.abs(expected)), SCALE_FLOOR)
        with np.errstate(all="ignore"):
            pct = 100.0 * np.abs(residual) / scale
        pct = np.where(np.isfinite(residual), pct, np.nan)
        with np.errstate(invalid="ignore"):
            ok = pct <= TOLERANCE_PCT
        return {
            "generation_change_mw": gen_change * base_mva,
            "lost_infeed_mw": lost * base_mva,
            "load_change_mw": load_change * base_mva,
            "loss_change_mw": loss_change * base_mva,
            "residual_mw": residual * base_mva,
            "residual_pct": pct,
            "ok": ok,
        }
