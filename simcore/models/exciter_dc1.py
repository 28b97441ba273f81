"""IEEE DC1 exciter, simplified (PSAT AVR type II; Sauer-Pai Chapter 7 form), per machine base.

States ``vm, vr, rf, efd``; algebraic ``vref`` (``0 = vref_0 - vref [+ PSS output]``)::

    Tr vm'  = v - vm                                          (Tr = 0: vm = v, algebraic)
    Ta vr'  = Ka (vref - vm + rf - Kf/Tf efd) - vr            (anti-windup on [vr_min, vr_max])
    Tf rf'  = -rf + Kf/Tf efd
    Te efd' = vr - (Ke + Ae exp(Be efd)) efd

and ``efd`` drives the machine's field: it adds ``efd - vf_0`` to the machine's ``vf`` row.
Anti-windup (non-windup limiter): while the amplifier pushes ``vr`` towards a limit, ``vr'`` is
scaled down over the last ``AW_BAND = 0.02`` pu and is zero on the limit, so ``vr`` stops
there; it leaves the limit as soon as the amplifier input reverses. The branch is chosen at
every residual evaluation, so at every Newton iteration; the right-hand side is continuous.
``rf`` is the book's ``R_f`` (PSAT's ``v_r2 = -R_f``); with ``Tr = 0`` the two forms are
identical.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from simcore.dae import EvalContext
from simcore.models.control import ControlModel

AW_BAND = 0.02  # pu: vr slows down over this band below vr_max (above vr_min)


class ExciterDC1Model(ControlModel):
    name = "exciter_dc1"
    STATES = ("vm", "vr", "rf", "efd")
    ALGEBS = ("vref",)
    MASS: ClassVar[dict[str, str]] = {"vm": "Tr", "vr": "Ta", "rf": "Tf", "efd": "Te"}

    def __init__(self, layout, data, labels, B, bus_pos, vf_y):
        super().__init__(layout, data, labels, B)
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self.vf_y = np.asarray(vf_y, dtype=int)  # positions in y of the machines' vf

    def init(self, v: np.ndarray, vf0: np.ndarray):
        """States ``(n, 4)`` and ``vref (n, 1)`` for the machines' field voltages ``vf0``."""
        p = {k: val[0] for k, val in self.p.items()}
        vm = v[self.bus_pos]
        efd = vf0
        vr = (p["Ke"] + p["Ae"] * np.exp(p["Be"] * efd)) * efd
        rf = p["Kf"] / p["Tf"] * efd
        vref = vm + vr / p["Ka"]
        self.setpoints = {"vref_0": vref, "vf_0": vf0.copy()}
        return np.stack([vm, vr, rf, efd], -1), vref[:, None]

    def _limited(self, p, vr, raw):
        """``vr``'s right-hand side with the anti-windup limiter, and its derivatives
        ``(d/d raw, d/d vr)``. While the amplifier pushes up (``raw > 0``) the right-hand side
        is scaled by ``min(1, (vr_max - vr) / AW_BAND)``: ``vr`` slows down over the last
        ``AW_BAND`` below the limit and stops on it (beyond it, it is pulled back); pushing
        down, the same at ``vr_min``. The right-hand side stays continuous (a step reaching the
        limit has a solution) and ``vr`` leaves the limit as soon as the input reverses."""
        if not self.limits_active:
            return raw, np.ones(raw.shape), np.zeros(raw.shape)
        a_hi = (p["vr_max"] - vr) / AW_BAND
        a_lo = (vr - p["vr_min"]) / AW_BAND
        up = raw > 0
        a = np.where(up, a_hi, a_lo)
        scale = np.minimum(1.0, a)
        on = a < 1.0
        d_vr = np.where(on, np.where(up, -1.0, 1.0) / AW_BAND, 0.0) * raw
        return scale * raw, scale, d_vr

    def _rhs(self, ctx: EvalContext, p):
        xv = self._states(ctx.x)
        vm, vr, rf, efd = (xv[..., k] for k in range(4))
        vref = ctx.y[:, self.y_idx[:, 0]]
        raw = p["Ka"] * (vref - vm + rf - p["Kf"] / p["Tf"] * efd) - vr
        return vm, vr, rf, efd, raw

    def residual(self, ctx: EvalContext) -> None:
        p = self._params(ctx)
        vm, vr, rf, efd, raw = self._rhs(ctx, p)
        fv = self._states(ctx.f)
        fv[..., 0] = ctx.v[:, self.bus_pos] - vm
        fv[..., 1] = self._limited(p, vr, raw)[0]
        fv[..., 2] = -rf + p["Kf"] / p["Tf"] * efd
        fv[..., 3] = vr - (p["Ke"] + p["Ae"] * np.exp(p["Be"] * efd)) * efd
        ctx.g[:, self.y_idx[:, 0]] += self.setpoints["vref_0"] - ctx.y[:, self.y_idx[:, 0]]
        ctx.g[:, self.vf_y] += efd - self.setpoints["vf_0"]

    def jacobian(self, ctx: EvalContext):
        p = self._params(ctx)
        b = ctx.x.shape[0]
        _, vr, _, efd, raw = self._rhs(ctx, p)
        _, free, d_vr = self._limited(p, vr, raw)
        c_vm, c_vr, c_rf, c_efd = (self.col(s) for s in self.STATES)
        c_ref = self.algeb_col("vref")
        ka, kf_tf = p["Ka"], p["Kf"] / p["Tf"]
        se = p["Ae"] * np.exp(p["Be"] * efd)
        ent = [
            (c_vm, self.layout.v_col(self.bus_pos), 1.0), (c_vm, c_vm, -1.0),
            (c_vr, c_ref, free * ka), (c_vr, c_vm, -free * ka), (c_vr, c_rf, free * ka),
            (c_vr, c_efd, -free * ka * kf_tf), (c_vr, c_vr, -free + d_vr),
            (c_rf, c_rf, -1.0), (c_rf, c_efd, kf_tf),
            (c_efd, c_vr, 1.0), (c_efd, c_efd, -(p["Ke"] + se * (1.0 + p["Be"] * efd))),
            (c_ref, c_ref, -1.0),
            (self.layout.nx + self.vf_y, c_efd, 1.0),
        ]
        return self.blocks(ent, b)

    def active_limits(self, x, y):
        xv = self._states(x)
        vr = xv[..., 1]
        out = {}
        for k, lab in enumerate(self.labels):
            out[f"{lab}.vr_max"] = vr[:, k] >= self.p["vr_max"][:, k]
            out[f"{lab}.vr_min"] = vr[:, k] <= self.p["vr_min"][:, k]
        return out
