"""Two-axis (4th order) machine, Sauer-Pai Chapter 7 / PSAT model 4.

States ``delta, omega, e'q, e'd``; stator ``E_d = e'd``, ``E_q = e'q``, ``X_d = x'd``,
``X_q = x'q`` (:mod:`simcore.models.machine`); rotor::

    T'do e'q' = -e'q - S(e'q) - (xd - x'd) id + vf
    T'qo e'd' = -e'd + (xq - x'q) iq

``S(e'q) = sat_a exp(sat_b e'q)`` only with saturation on. ``T'qo = 0`` makes ``e'd``
algebraic (a zero in the mass matrix).
"""

from __future__ import annotations

from typing import ClassVar

from simcore.models.machine import SynchronousMachine, saturation


class TwoAxisMachine(SynchronousMachine):
    name = "two_axis"
    kind = "two-axis"
    STATES = ("delta", "omega", "e1q", "e1d")
    FIELDS = ("H", "D", "ra", "xd", "xq", "x1d", "x1q", "t1d0", "t1q0", "sat_a", "sat_b")
    E_D = "e1d"
    E_Q = "e1q"
    MASS: ClassVar[dict[str, str]] = {"e1q": "t1d0", "e1d": "t1q0"}

    def stator_x(self, p):
        return p["x1d"], p["x1q"]

    def init_rotor(self, x0, p, vd, vq, id_, iq, e_mag):
        e1d = vd + p["ra"] * id_ - p["x1q"] * iq
        e1q = vq + p["ra"] * iq + p["x1d"] * id_
        x0[:, 2], x0[:, 3] = e1q, e1d
        s, _ = saturation(p, e1q)
        return e1q + s + (p["xd"] - p["x1d"]) * id_

    def rotor_residual(self, fv, xv, p, id_, iq, vf):
        e1q, e1d = xv[..., 2], xv[..., 3]
        s, _ = saturation(p, e1q)
        fv[..., 2] = -e1q - s - (p["xd"] - p["x1d"]) * id_ + vf
        fv[..., 3] = -e1d + (p["xq"] - p["x1q"]) * iq

    def rotor_entries(self, xv, p, id_, iq):
        _, ds = saturation(p, xv[..., 2])
        cq, cd = self.col("e1q"), self.col("e1d")
        cid, ciq, cvf = self.algeb_col("id"), self.algeb_col("iq"), self.algeb_col("vf")
        return [
            (cq, cq, -1.0 - ds), (cq, cid, -(p["xd"] - p["x1d"])), (cq, cvf, 1.0),
            (cd, cd, -1.0), (cd, ciq, p["xq"] - p["x1q"]),
        ]
