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

import numpy as np

from simcore.jit import drop_stale_cache, kernel, njit
from simcore.models import machine as _machine
from simcore.models.machine import (
    GD,
    GQ,
    N_CORE,
    SAT_A,
    SAT_B,
    X1D,
    X1Q,
    X2D,
    X2Q,
    XD,
    XQ,
    SynchronousMachine,
    machine_jacobian,
    machine_residual,
    saturation,
)

drop_stale_cache(__file__, _machine.__file__)  # its kernels call the machine's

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

    STATOR_X = ("x2d", "x2q")
    EXTRA = (("id", "e2d"), ("iq", "e2q"),
             ("e1q", "e1q"), ("e1q", "id"), ("e1q", "vf"), ("e1d", "e1d"), ("e1d", "iq"),
             ("e2q", "e2q"), ("e2q", "e1q"), ("e2q", "id"),
             ("e2d", "e2d"), ("e2d", "e1d"), ("e2d", "iq"))

    def init_rotor(self, x0, p, vd, vq, id_, iq, e_mag):
        e2d = vd + p["ra"] * id_ - p["x2q"] * iq
        e2q = vq + p["ra"] * iq + p["x2d"] * id_
        e1d = (p["xq"] - p["x1q"] - p["gq"]) * iq
        e1q = e2q + (p["x1d"] - p["x2d"] + p["gd"]) * id_
        x0[:, 2], x0[:, 3], x0[:, 4], x0[:, 5] = e1q, e1d, e2q, e2d
        s, _ = saturation(p, e1q)
        return e1q + s + (p["xd"] - p["x1d"] - p["gd"]) * id_


# ---------------------------------------------------------------------------- kernels
# One realisation (see simcore.models.machine): the shared rows, then the rotor's.
@kernel
def sixth_order_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale,
                         status, setp, omega_b, f, g):
    machine_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, f, g)
    for k in range(bus.shape[0]):
        p = prm[b, k]
        e1q, e1d, e2q, e2d = (x[x_idx[k, 2]], x[x_idx[k, 3]], x[x_idx[k, 4]],
                              x[x_idx[k, 5]])
        id_, iq, vf = y[y_idx[k, 0]], y[y_idx[k, 1]], y[y_idx[k, 3]]
        s = p[SAT_A] * np.exp(p[SAT_B] * e1q)
        f[x_idx[k, 2]] = -e1q - s - (p[XD] - p[X1D] - p[GD]) * id_ + vf
        f[x_idx[k, 3]] = -e1d + (p[XQ] - p[X1Q] - p[GQ]) * iq
        f[x_idx[k, 4]] = -e2q + e1q - (p[X1D] - p[X2D] + p[GD]) * id_
        f[x_idx[k, 5]] = -e2d + e1d + (p[X1Q] - p[X2Q] + p[GQ]) * iq


@kernel
def sixth_order_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale,
                         status, setp, omega_b, vals):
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
        vals[e0 + 3 * n + k] = -(p[XD] - p[X1D] - p[GD])
        vals[e0 + 4 * n + k] = 1.0
        vals[e0 + 5 * n + k] = -1.0
        vals[e0 + 6 * n + k] = p[XQ] - p[X1Q] - p[GQ]
        vals[e0 + 7 * n + k] = -1.0
        vals[e0 + 8 * n + k] = 1.0
        vals[e0 + 9 * n + k] = -(p[X1D] - p[X2D] + p[GD])
        vals[e0 + 10 * n + k] = -1.0
        vals[e0 + 11 * n + k] = 1.0
        vals[e0 + 12 * n + k] = p[X1Q] - p[X2Q] + p[GQ]


@njit
def _residual_batch(sel, X, Y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                    setp, omega_b, F, G):
    for i in range(sel.shape[0]):
        sixth_order_residual(sel[i], X[i], Y[i], nb, x_idx, y_idx, bus, prm, emf, xcols,
                             e1q_c, scale, status, setp, omega_b, F[i], G[i])


@njit
def _jacobian_batch(sel, X, Y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                    setp, omega_b, vals):
    for i in range(sel.shape[0]):
        sixth_order_jacobian(sel[i], X[i], Y[i], nb, x_idx, y_idx, bus, prm, emf, xcols,
                             e1q_c, scale, status, setp, omega_b, vals[i])


SixthOrderMachine.KERNELS = (sixth_order_residual, sixth_order_jacobian, _residual_batch,
                             _jacobian_batch)
