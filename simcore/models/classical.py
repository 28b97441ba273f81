"""Classical machine: constant emf ``E' = e'q`` behind ``x'd`` (``x'q = x'd``, ``e'd = 0``).

States ``delta, omega``; the swing equation and the algebraic stator are those of
:mod:`simcore.models.machine` with ``E_d = 0``, ``E_q = e'q`` (constant, from the power flow),
``X_d = X_q = x'd``. An exciter cannot act on it (no field dynamics).
"""

from __future__ import annotations

from typing import ClassVar

from simcore.jit import drop_stale_cache, njit
from simcore.models import machine as _machine
from simcore.models.machine import SynchronousMachine, machine_jacobian, machine_residual

drop_stale_cache(__file__, _machine.__file__)  # its kernels call the machine's

class ClassicalMachine(SynchronousMachine):
    name = "classical"
    kind = "classical"
    STATES = ("delta", "omega")
    FIELDS = ("H", "D", "ra", "x1d")
    E_D = None
    E_Q = None
    MASS: ClassVar[dict[str, str]] = {}

    STATOR_X = ("x1d", "x1d")

    def init_axis_reactance(self, p):
        return p["x1d"]

    def init_rotor(self, x0, p, vd, vq, id_, iq, e_mag):
        e1q = vq + p["ra"] * iq + p["x1d"] * id_
        self.setpoints["e1q"] = e1q
        return e1q.copy()  # vf is not used by the classical model


# ---------------------------------------------------------------------------- kernels
# One realisation: the shared rows of simcore.models.machine are the whole model.
@njit
def _residual_batch(sel, X, Y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                    setp, omega_b, F, G):
    for i in range(sel.shape[0]):
        machine_residual(sel[i], X[i], Y[i], nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c,
                         scale, status, setp, omega_b, F[i], G[i])


@njit
def _jacobian_batch(sel, X, Y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                    setp, omega_b, vals):
    for i in range(sel.shape[0]):
        machine_jacobian(sel[i], X[i], Y[i], nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c,
                         scale, status, setp, omega_b, vals[i])


ClassicalMachine.KERNELS = (machine_residual, machine_jacobian, _residual_batch,
                            _jacobian_batch)
