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

from simcore.jit import kernel, njit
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

    KERNEL_PARAMS = ("Ka", "Kf", "Tf", "Ke", "Ae", "Be", "vr_max", "vr_min")

    def kernel_params(self) -> tuple:
        """``(n_bus, x_idx, vref_y, bus, vf_y, prm, setp, limits)``: ``setp (n, 2)`` vref_0,
        vf_0; ``limits`` whether the anti-windup limiter acts."""
        sp = self.setpoints
        return (self.layout.n_bus, np.ascontiguousarray(self.x_idx, dtype=np.int64),
                self.y_idx[:, 0].astype(np.int64), self.bus_pos.astype(np.int64),
                self.vf_y.astype(np.int64), self.packed_params(),
                np.ascontiguousarray(np.stack([sp["vref_0"], sp["vf_0"]], -1)),
                bool(self.limits_active))

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        c_vm, c_vr, c_rf, c_efd = (self.col(s) for s in self.STATES)
        c_ref = self.algeb_col("vref")
        return self._positions([
            (c_vm, self.layout.v_col(self.bus_pos)), (c_vm, c_vm),
            (c_vr, c_ref), (c_vr, c_vm), (c_vr, c_rf), (c_vr, c_efd), (c_vr, c_vr),
            (c_rf, c_rf), (c_rf, c_efd), (c_efd, c_vr), (c_efd, c_efd), (c_ref, c_ref),
            (self.layout.nx + self.vf_y, c_efd)])

    def active_limits(self, x, y):
        xv = self._states(x)
        vr = xv[..., 1]
        out = {}
        for k, lab in enumerate(self.labels):
            out[f"{lab}.vr_max"] = vr[:, k] >= self.p["vr_max"][:, k]
            out[f"{lab}.vr_min"] = vr[:, k] <= self.p["vr_min"][:, k]
        return out


# ---------------------------------------------------------------------------- kernels
# One realisation ``b`` (see simcore.models.gsc); parameters ExciterDC1Model.kernel_params.
KA, KF, TF, KE, AE, BE, VR_MAX, VR_MIN = range(8)


@kernel
def _limiter(p, vr, raw, limits):
    """``vr``'s right-hand side with the anti-windup limiter and its derivatives ``(d/d raw,
    d/d vr)``: while the amplifier pushes up (``raw > 0``) the right-hand side is scaled by
    ``min(1, (vr_max - vr) / AW_BAND)``, so ``vr`` slows down over the last ``AW_BAND`` below
    the limit and stops on it; pushing down, the same at ``vr_min``. Continuous, and ``vr``
    leaves the limit as soon as the input reverses."""
    if not limits:
        return raw, 1.0, 0.0
    up = raw > 0
    a = (p[VR_MAX] - vr) / AW_BAND if up else (vr - p[VR_MIN]) / AW_BAND
    scale = 1.0 if a >= 1.0 else a  # NaN stays NaN
    d_vr = ((-1.0 if up else 1.0) / AW_BAND if a < 1.0 else 0.0) * raw
    return scale * raw, scale, d_vr


@kernel
def dc1_residual(b, x, y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, f, g):
    for k in range(bus.shape[0]):
        p = prm[b, k]
        vm, vr, rf, efd = x[x_idx[k, 0]], x[x_idx[k, 1]], x[x_idx[k, 2]], x[x_idx[k, 3]]
        vref = y[vref_y[k]]
        kf_tf = p[KF] / p[TF]
        raw = p[KA] * (vref - vm + rf - kf_tf * efd) - vr
        f[x_idx[k, 0]] = y[nb + bus[k]] - vm
        f[x_idx[k, 1]] = _limiter(p, vr, raw, limits)[0]
        f[x_idx[k, 2]] = -rf + kf_tf * efd
        f[x_idx[k, 3]] = vr - (p[KE] + p[AE] * np.exp(p[BE] * efd)) * efd
        g[vref_y[k]] += setp[k, 0] - vref
        g[vf_y[k]] += efd - setp[k, 1]


@kernel
def dc1_jacobian(b, x, y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, vals):
    """``vals`` entry-major (``e n + k``) at ExciterDC1Model.jacobian_positions."""
    n = bus.shape[0]
    for k in range(n):
        p = prm[b, k]
        vm, vr, rf, efd = x[x_idx[k, 0]], x[x_idx[k, 1]], x[x_idx[k, 2]], x[x_idx[k, 3]]
        ka, kf_tf = p[KA], p[KF] / p[TF]
        raw = ka * (y[vref_y[k]] - vm + rf - kf_tf * efd) - vr
        _, free, d_vr = _limiter(p, vr, raw, limits)
        se = p[AE] * np.exp(p[BE] * efd)
        vals[k] = 1.0
        vals[n + k] = -1.0
        vals[2 * n + k] = free * ka
        vals[3 * n + k] = -free * ka
        vals[4 * n + k] = free * ka
        vals[5 * n + k] = -free * ka * kf_tf
        vals[6 * n + k] = -free + d_vr
        vals[7 * n + k] = -1.0
        vals[8 * n + k] = kf_tf
        vals[9 * n + k] = 1.0
        vals[10 * n + k] = -(p[KE] + se * (1.0 + p[BE] * efd))
        vals[11 * n + k] = -1.0
        vals[12 * n + k] = 1.0


@njit
def _residual_batch(sel, X, Y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, F, G):
    for i in range(sel.shape[0]):
        dc1_residual(sel[i], X[i], Y[i], nb, x_idx, vref_y, bus, vf_y, prm, setp, limits,
                     F[i], G[i])


@njit
def _jacobian_batch(sel, X, Y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, vals):
    for i in range(sel.shape[0]):
        dc1_jacobian(sel[i], X[i], Y[i], nb, x_idx, vref_y, bus, vf_y, prm, setp, limits,
                     vals[i])


ExciterDC1Model.KERNELS = (dc1_residual, dc1_jacobian, _residual_batch, _jacobian_batch)
