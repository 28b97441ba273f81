"""Classical machine: constant emf ``E' = e'q`` behind ``x'd`` (``x'q = x'd``, ``e'd = 0``).

States ``delta, omega``; the swing equation and the algebraic stator are those of
:mod:`simcore.models.machine` with ``E_d = 0``, ``E_q = e'q`` (constant, from the power flow),
``X_d = X_q = x'd``. An exciter cannot act on it (no field dynamics).
"""

from __future__ import annotations

from typing import ClassVar

from simcore.models.machine import SynchronousMachine


class ClassicalMachine(SynchronousMachine):
    name = "classical"
    kind = "classical"
    STATES = ("delta", "omega")
    FIELDS = ("H", "D", "ra", "x1d")
    E_D = None
    E_Q = None
    MASS: ClassVar[dict[str, str]] = {}

    def stator_x(self, p):
        return p["x1d"], p["x1d"]

    def init_axis_reactance(self, p):
        return p["x1d"]

    def init_rotor(self, x0, p, vd, vq, id_, iq, e_mag):
        e1q = vq + p["ra"] * iq + p["x1d"] * id_
        self.setpoints["e1q"] = e1q
        return e1q.copy()  # vf is not used by the classical model
