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

import numpy as np

from simcore.jit import drop_stale_cache, kernel, njit
from simcore.models import machine as _machine
from simcore.models.machine import (
    N_CORE,
    SAT_A,
    SAT_B,
    X1D,
    X1Q,
    XD,
    XQ,
    SynchronousMachine,
    machine_jacobian,
    machine_residual,
    saturation,
)

drop_stale_cache(__file__, _machine.__file__)  # its kernels call the machine's

class TwoAxisMachine(SynchronousMachine):
    name = "two_axis"
    kind = "two-axis"
    STATES = ("delta", "omega", "e1q", "e1d")
    FIELDS = ("H", "D", "ra", "xd", "xq", "x1d", "x1q", "t1d0", "t1q0", "sat_a", "sat_b")
    E_D = "e1d"
    E_Q = "e1q"
    MASS: ClassVar[dict[str, str]] = {"e1q": "t1d0", "e1d": "t1q0"}

    STATOR_X = ("x1d", "x1q")
    EXTRA = (("id", "e1d"), ("iq", "e1q"),
             ("e1q", "e1q"), ("e1q", "id"), ("e1q", "vf"), ("e1d", "e1d"), ("e1d", "iq"))

    def init_rotor(self, x0, p, vd, vq, id_, iq, e_mag):
        e1d = vd + p["ra"] * id_ - p["x1q"] * iq
        e1q = vq + p["ra"] * iq + p["x1d"] * id_
        x0[:, 2], x0[:, 3] = e1q, e1d
        s, _ = saturation(p, e1q)
        return e1q + s + (p["xd"] - p["x1d"]) * id_


# ---------------------------------------------------------------------------- kernels
# One realisation (see simcore.models.machine): the shared rows, then the rotor's.
@kernel
def two_axis_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                      setp, omega_b, f, g):
    machine_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, f, g)
    for k in range(bus.shape[0]):
        p = prm[b, k]
        e1q, e1d = x[x_idx[k, 2]], x[x_idx[k, 3]]
        id_, iq, vf = y[y_idx[k, 0]], y[y_idx[k, 1]], y[y_idx[k, 3]]
        s = p[SAT_A] * np.exp(p[SAT_B] * e1q)
        f[x_idx[k, 2]] = -e1q - s - (p[XD] - p[X1D]) * id_ + vf
        f[x_idx[k, 3]] = -e1d + (p[XQ] - p[X1Q]) * iq


@kernel
def two_axis_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                      setp, omega_b, vals):
    machine_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, vals)
    n = bus.shape[0]
    e0 = N_CORE * n
    for k in range(n):
        p = prm[b, k]
        keep = 1.0 if status[b, k] != 0 else 0.0
        ds = p[SAT_B] * (p[SAT_A] * np.exp(p[SAT_B] * x[x_idx[k, 2]]))
        vals[e0 + k] = -keep
        vals[e0 + n + k] = -keep
        vals[e0 + 2 * n + k] = -1.0 - ds
        vals[e0 + 3 * n + k] = -(p[XD] - p[X1D])
        vals[e0 + 4 * n + k] = 1.0
        vals[e0 + 5 * n + k] = -1.0
        vals[e0 + 6 * n + k] = p[XQ] - p[X1Q]


@njit
def _residual_batch(sel, X, Y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                    setp, omega_b, F, G):
    for i in range(sel.shape[0]):
        two_axis_residual(sel[i], X[i], Y[i], nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c,
                          scale, status, setp, omega_b, F[i], G[i])


@njit
def _jacobian_batch(sel, X, Y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                    setp, omega_b, vals):
    for i in range(sel.shape[0]):
        two_axis_jacobian(sel[i], X[i], Y[i], nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c,
                          scale, status, setp, omega_b, vals[i])


TwoAxisMachine.KERNELS = (two_axis_residual, two_axis_jacobian, _residual_batch,
                          _jacobian_batch)
