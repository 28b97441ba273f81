"""The model kinds the compiled Newton kernel (simcore.compiled) runs, and their dispatch.

numba cannot loop over a list of models of different types, so a system's models reach the
kernel as one fixed tuple with a slot per kind, in :data:`KINDS` order: each slot is
``(params, rows, cols)``, the model's own ``kernel_params()`` and ``jacobian_positions()``, or
the same arrays with no device (:func:`model_slots`) where the system has no model of that
kind. :func:`models_residual` and :func:`models_jacobian` call every kind's kernel (a kind with
no device loops over nothing). The equations are the models' kernels, in their own files; this
module only unpacks the slots. Adding a kind means: its kernels in its file, a slot here
(:data:`KINDS`, :func:`_empty_params`, one line in each dispatch function and in
:func:`jacobian_scratch`).
"""

from __future__ import annotations

import numpy as np

from simcore.jit import drop_stale_cache, kernel
from simcore.models import classical as _classical
from simcore.models import exciter_dc1 as _dc1
from simcore.models import governor_tg1 as _tg1
from simcore.models import gsc as _gsc
from simcore.models import loads as _loads
from simcore.models import machine as _machine
from simcore.models import pss2 as _pss2
from simcore.models import sixth_order as _sixth
from simcore.models import static_generator as _static
from simcore.models import two_axis as _two_axis
from simcore.models.exciter_dc1 import dc1_jacobian, dc1_residual
from simcore.models.governor_tg1 import tg1_jacobian, tg1_residual
from simcore.models.gsc import gsc_jacobian, gsc_residual
from simcore.models.loads import zip_jacobian, zip_residual
from simcore.models.machine import PARAMS, machine_jacobian, machine_residual
from simcore.models.pss2 import pss2_jacobian, pss2_residual
from simcore.models.sixth_order import sixth_order_jacobian, sixth_order_residual
from simcore.models.static_generator import static_gen_residual
from simcore.models.two_axis import two_axis_jacobian, two_axis_residual

drop_stale_cache(__file__, *(m.__file__ for m in (
    _classical, _dc1, _tg1, _gsc, _loads, _machine, _pss2, _sixth, _static, _two_axis)))

KINDS = ("gsc", "zip_load", "classical", "two_axis", "sixth_order", "exciter_dc1",
         "governor_tg1", "pss2", "static_gen")
"""Model names (``Model.name``) the kernel implements, in slot order."""

_MACHINE_STATES = {"classical": 2, "two_axis": 4, "sixth_order": 6}


def _i(*shape) -> np.ndarray:
    return np.zeros(shape, dtype=np.int64)


def _f(*shape) -> np.ndarray:
    return np.zeros(shape)


def _empty_params(kind: str, n_bus: int, omega_b: float) -> tuple:
    """``kernel_params()`` of a model of ``kind`` with no device (the same types)."""
    if kind == "gsc":
        return (n_bus, _i(0, 4), _f(0, 9), _f(1, 0, 10), _f(1, 0), omega_b)
    if kind == "zip_load":
        return (n_bus, _i(0), _f(0), _f(0), _f(0), _f(6), _f(1, 2 * n_bus))
    if kind in _MACHINE_STATES:
        return (n_bus, _i(0, _MACHINE_STATES[kind]), _i(0, 4), _i(0), _f(1, 0, len(PARAMS)),
                _i(2), _i(2), _f(0), _f(0), _f(1, 0), _f(0, 2), omega_b)
    if kind == "exciter_dc1":
        return (n_bus, _i(0, 4), _i(0), _i(0), _i(0), _f(1, 0, 8), _f(0, 2), False)
    if kind == "governor_tg1":
        return (_i(0, 3), _i(0), _i(0), _f(1, 0, 7), _f(0, 2), False)
    if kind == "pss2":
        return (_i(0, 3), _i(0), _i(0), _f(1, 0, 7), False)
    if kind == "static_gen":
        return (n_bus, _i(0), _f(0), _f(0), _f(1, 0))
    raise KeyError(kind)


def _contiguous(params: tuple) -> tuple:
    """The arrays C-contiguous (one numba signature whatever the caller built); scalars as
    Python floats, ints and bools. Arrays already contiguous are the model's own."""
    out = []
    for p in params:
        if isinstance(p, np.ndarray):
            out.append(np.ascontiguousarray(p))
        elif isinstance(p, (bool, np.bool_)):
            out.append(bool(p))
        elif isinstance(p, (int, np.integer)):
            out.append(int(p))
        else:
            out.append(float(p))
    return tuple(out)


def model_slots(system) -> tuple:
    """``((params, rows, cols), ...)`` per kind of :data:`KINDS` for ``system`` (rebuilt after
    every event: the parameters are read then)."""
    lay = system.layout
    slots = []
    for kind in KINDS:
        if system.has_model(kind):
            m = system.model(kind)
            params = m.kernel_params()
            rows, cols = m.jacobian_positions() if kind != "static_gen" else (_i(0), _i(0))
        else:
            params = _empty_params(kind, lay.n_bus, float(system.omega_b))
            rows, cols = _i(0), _i(0)
        slots.append((_contiguous(params), np.ascontiguousarray(rows, dtype=np.int64),
                      np.ascontiguousarray(cols, dtype=np.int64)))
    return tuple(slots)


# ---------------------------------------------------------------------------- dispatch
@kernel
def models_residual(b, x, y, m, f, g):
    """Every kind's ``f`` rows and its additions to ``g`` (realisation ``b``)."""
    nb, x_idx, dev, coef, status, omega_b = m[0][0]
    gsc_residual(b, x, y, nb, x_idx, dev, coef, status, omega_b, f, g)
    nb, bus, p0, q0, v0, shares, const = m[1][0]
    zip_residual(b, y, nb, bus, p0, q0, v0, shares, const, g)
    _machines_residual(b, x, y, m[2][0], m[3][0], m[4][0], f, g)
    nb, x_idx, vref_y, bus, vf_y, prm, setp, limits = m[5][0]
    dc1_residual(b, x, y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, f, g)
    x_idx, omega_cols, pm_y, prm, setp, limits = m[6][0]
    tg1_residual(b, x, y, x_idx, omega_cols, pm_y, prm, setp, limits, f, g)
    x_idx, omega_cols, vref_y, prm, limits = m[7][0]
    pss2_residual(b, x, y, x_idx, omega_cols, vref_y, prm, limits, f, g)
    nb, bus, p, q, status = m[8][0]
    static_gen_residual(b, nb, bus, p, q, status, g)


@kernel
def _machines_residual(b, x, y, cl, ta, so, f, g):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = cl
    machine_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, f, g)
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = ta
    two_axis_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                      setp, omega_b, f, g)
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = so
    sixth_order_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale,
                         status, setp, omega_b, f, g)


@kernel
def models_jacobian(b, x, y, m, vals):
    """Every kind's Jacobian values into ``vals[k]`` (at the rows and columns of slot ``k``;
    ``vals`` from :func:`jacobian_scratch`)."""
    nb, x_idx, dev, coef, status, omega_b = m[0][0]
    gsc_jacobian(b, x, y, nb, x_idx, dev, coef, status, omega_b, vals[0])
    if m[1][1].shape[0]:
        nb, bus, p0, q0, v0, shares, const = m[1][0]
        zip_jacobian(b, y, nb, bus, p0, q0, v0, shares, const, vals[1])
    _machines_jacobian(b, x, y, m[2][0], m[3][0], m[4][0], vals[2], vals[3], vals[4])
    nb, x_idx, vref_y, bus, vf_y, prm, setp, limits = m[5][0]
    dc1_jacobian(b, x, y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, vals[5])
    x_idx, omega_cols, pm_y, prm, setp, limits = m[6][0]
    tg1_jacobian(b, x, y, x_idx, omega_cols, pm_y, prm, setp, limits, vals[6])
    x_idx, omega_cols, vref_y, prm, limits = m[7][0]
    pss2_jacobian(b, x, y, x_idx, omega_cols, vref_y, prm, limits, vals[7])
    # static_gen: a constant injection, no Jacobian entries


@kernel
def _machines_jacobian(b, x, y, cl, ta, so, v_cl, v_ta, v_so):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = cl
    machine_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, v_cl)
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = ta
    two_axis_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                      setp, omega_b, v_ta)
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = so
    sixth_order_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale,
                         status, setp, omega_b, v_so)


@kernel
def jacobian_scratch(m):
    """The value arrays :func:`models_jacobian` writes, one per slot."""
    return (np.empty(m[0][1].shape[0]), np.empty(m[1][1].shape[0]),
            np.empty(m[2][1].shape[0]), np.empty(m[3][1].shape[0]),
            np.empty(m[4][1].shape[0]), np.empty(m[5][1].shape[0]),
            np.empty(m[6][1].shape[0]), np.empty(m[7][1].shape[0]),
            np.empty(m[8][1].shape[0]))


@kernel
def models_scatter(m, vals, J):
    """``J[rows, cols] += vals`` for every slot (positions may repeat)."""
    _scatter(m[0][1], m[0][2], vals[0], J)
    _scatter(m[1][1], m[1][2], vals[1], J)
    _scatter(m[2][1], m[2][2], vals[2], J)
    _scatter(m[3][1], m[3][2], vals[3], J)
    _scatter(m[4][1], m[4][2], vals[4], J)
    _scatter(m[5][1], m[5][2], vals[5], J)
    _scatter(m[6][1], m[6][2], vals[6], J)
    _scatter(m[7][1], m[7][2], vals[7], J)


@kernel
def _scatter(rows, cols, vals, J):
    for k in range(rows.shape[0]):
        J[rows[k], cols[k]] += vals[k]
