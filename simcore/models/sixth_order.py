"""Sixth-order machine, Sauer-Pai / PSAT model 6.a (Marconato), ``T_AA = 0``.

States ``delta, omega, e'q, e'd, e''q, e''d``; stator ``E_d = e''d``, ``E_q = e''q``,
``X_d = x''d``, ``X_q = x''q`` (:mod:`simcore.models.machine`); with
``g_d = T''do x''d (xd - x'd) / (T'do x'd)`` and ``g_q = T''qo x''q (xq - x'q) / (T'qo x'q)``::

    T'do  e'q'  = -e'q - S(e'q) - (xd - x'd - g_d) id + vf
    T'qo  e'd'  = -e'd + (xq - x'q - g_q) iq
    T''do e''q' = -e''q + e'q - (x'd - x''d + g_d) id
    T''qo e''d' = -e''d + e'd + (x'q - x''q + g_q) iq
"""

from __future__ import annotations

from typing import ClassVar

from simcore.models.machine import SynchronousMachine, saturation


class SixthOrderMachine(SynchronousMachine):
    name = "sixth_order"
    kind = "sixth"
    STATES = ("delta", "omega", "e1q", "e1d", "e2q", "e2d")
    FIELDS = ("H", "D", "ra", "xd", "xq", "x1d", "x1q", "x2d", "x2q", "t1d0", "t1q0", "t2d0",
              "t2q0", "sat_a", "sat_b")
    E_D = "e2d"
    E_Q = "e2q"
    MASS: ClassVar[dict[str, str]] = {"e1q": "t1d0", "e1d": "t1q0", "e2q": "t2d0", "e2d": "t2q0"}

    def _derived(self) -> None:
        p = self.p
        self.p["gd"] = p["t2d0"] * p["x2d"] * (p["xd"] - p["x1d"]) / (p["t1d0"] * p["x1d"])
        self.p["gq"] = p["t2q0"] * p["x2q"] * (p["xq"] - p["x1q"]) / (p["t1q0"] * p["x1q"])

    def stator_x(self, p):
        return p["x2d"], p["x2q"]

    def init_rotor(self, x0, p, vd, vq, id_, iq, e_mag):
        e2d = vd + p["ra"] * id_ - p["x2q"] * iq
        e2q = vq + p["ra"] * iq + p["x2d"] * id_
        e1d = (p["xq"] - p["x1q"] - p["gq"]) * iq
        e1q = e2q + (p["x1d"] - p["x2d"] + p["gd"]) * id_
        x0[:, 2], x0[:, 3], x0[:, 4], x0[:, 5] = e1q, e1d, e2q, e2d
        s, _ = saturation(p, e1q)
        return e1q + s + (p["xd"] - p["x1d"] - p["gd"]) * id_

    def rotor_residual(self, fv, xv, p, id_, iq, vf):
        e1q, e1d, e2q, e2d = xv[..., 2], xv[..., 3], xv[..., 4], xv[..., 5]
        s, _ = saturation(p, e1q)
        fv[..., 2] = -e1q - s - (p["xd"] - p["x1d"] - p["gd"]) * id_ + vf
        fv[..., 3] = -e1d + (p["xq"] - p["x1q"] - p["gq"]) * iq
        fv[..., 4] = -e2q + e1q - (p["x1d"] - p["x2d"] + p["gd"]) * id_
        fv[..., 5] = -e2d + e1d + (p["x1q"] - p["x2q"] + p["gq"]) * iq

    def rotor_entries(self, xv, p, id_, iq):
        _, ds = saturation(p, xv[..., 2])
        c1q, c1d, c2q, c2d = (self.col(s) for s in ("e1q", "e1d", "e2q", "e2d"))
        cid, ciq, cvf = self.algeb_col("id"), self.algeb_col("iq"), self.algeb_col("vf")
        return [
            (c1q, c1q, -1.0 - ds), (c1q, cid, -(p["xd"] - p["x1d"] - p["gd"])), (c1q, cvf, 1.0),
            (c1d, c1d, -1.0), (c1d, ciq, p["xq"] - p["x1q"] - p["gq"]),
            (c2q, c2q, -1.0), (c2q, c1q, 1.0), (c2q, cid, -(p["x1d"] - p["x2d"] + p["gd"])),
            (c2d, c2d, -1.0), (c2d, c1d, 1.0), (c2d, ciq, p["x1q"] - p["x2q"] + p["gq"]),
        ]
