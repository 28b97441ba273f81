"""The model kinds the compiled Newton kernel (simcore.compiled) runs, and their dispatch.

numba cannot loop over a list of models of different types, so a system's models reach the
kernel as one fixed tuple with a slot per kind, in :data:`KINDS` order: each slot is
``(params, rows, cols)``, the model's own ``kernel_params()`` and ``jacobian_positions()``, or
``None`` where the system has no model of that kind (:func:`model_slots`).
:func:`models_residual` and :func:`models_jacobian` call every present kind's kernel; an
absent kind costs nothing, as the choice is made when numba compiles (one specialisation per
combination of kinds, cached on disk): unpacking a slot's arrays costs reference counting at
every call, so a slot of empty arrays would not be free. The equations are the models'
kernels, in their own files; this module only unpacks the slots. Adding a kind means: its
kernels in its file, and here its name in :data:`KINDS`, its two unpacking functions
(:func:`_slot_kernels`) and a line in each dispatch function.
"""

from __future__ import annotations

import numpy as np

from simcore.jit import FASTMATH, drop_stale_cache, kernel, numba
from simcore.models import classical as _classical
from simcore.models import exciter_dc1 as _dc1
from simcore.models import gfl_regca as _gfl
from simcore.models import governor_tg1 as _tg1
from simcore.models import gsc as _gsc
from simcore.models import infinite_bus as _ib
from simcore.models import loads as _loads
from simcore.models import machine as _machine
from simcore.models import pss2 as _pss2
from simcore.models import sixth_order as _sixth
from simcore.models import static_generator as _static
from simcore.models import two_axis as _two_axis
from simcore.models.exciter_dc1 import dc1_jacobian, dc1_residual
from simcore.models.gfl_regca import gfl_jacobian, gfl_residual
from simcore.models.governor_tg1 import tg1_jacobian, tg1_residual
from simcore.models.gsc import gsc_jacobian, gsc_residual
from simcore.models.infinite_bus import infinite_bus_jacobian, infinite_bus_residual
from simcore.models.loads import zip_jacobian, zip_residual
from simcore.models.machine import machine_jacobian, machine_residual
from simcore.models.pss2 import pss2_jacobian, pss2_residual
from simcore.models.sixth_order import sixth_order_jacobian, sixth_order_residual
from simcore.models.static_generator import static_gen_residual
from simcore.models.two_axis import two_axis_jacobian, two_axis_residual

DEPENDENCIES = tuple(m.__file__ for m in (
    _classical, _dc1, _tg1, _gsc, _loads, _machine, _pss2, _sixth, _static, _two_axis, _gfl,
    _ib))
"""The files whose kernels this module inlines (a module inlining it depends on them too)."""
drop_stale_cache(__file__, *DEPENDENCIES)

KINDS = ("gsc", "zip_load", "classical", "two_axis", "sixth_order", "exciter_dc1",
         "governor_tg1", "pss2", "static_gen", "gfl", "infinite_bus")
"""Model names (``Model.name``) the kernel implements, in slot order."""

def _i(*shape) -> np.ndarray:
    return np.zeros(shape, dtype=np.int64)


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
    """``((params, rows, cols) or None, ...)`` per kind of :data:`KINDS` for ``system``
    (rebuilt after every event: the parameters are read then)."""
    slots = []
    for kind in KINDS:
        if not system.has_model(kind):
            slots.append(None)
            continue
        m = system.model(kind)
        params = m.kernel_params()
        rows, cols = m.jacobian_positions() if kind != "static_gen" else (_i(0), _i(0))
        slots.append((_contiguous(params), np.ascontiguousarray(rows, dtype=np.int64),
                      np.ascontiguousarray(cols, dtype=np.int64)))
    return tuple(slots)


# ---------------------------------------------------------------------------- per kind
# For each kind: ``residual(b, x, y, params, f, g)`` and ``jacobian(b, x, y, params, vals)``,
# which unpack the slot's parameters and call the model's kernels.
@kernel
def _gsc_res(b, x, y, a, f, g):
    nb, x_idx, dev, coef, status, omega_b = a
    gsc_residual(b, x, y, nb, x_idx, dev, coef, status, omega_b, f, g)


@kernel
def _gsc_jac(b, x, y, a, vals):
    nb, x_idx, dev, coef, status, omega_b = a
    gsc_jacobian(b, x, y, nb, x_idx, dev, coef, status, omega_b, vals)


@kernel
def _zip_res(b, x, y, a, f, g):
    nb, bus, p0, q0, v0, shares, const = a
    zip_residual(b, y, nb, bus, p0, q0, v0, shares, const, g)


@kernel
def _zip_jac(b, x, y, a, vals):
    nb, bus, p0, q0, v0, shares, const = a
    if bus.shape[0]:
        zip_jacobian(b, y, nb, bus, p0, q0, v0, shares, const, vals)


@kernel
def _classical_res(b, x, y, a, f, g):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = a
    machine_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, f, g)


@kernel
def _classical_jac(b, x, y, a, vals):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = a
    machine_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, vals)


@kernel
def _two_axis_res(b, x, y, a, f, g):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = a
    two_axis_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                      setp, omega_b, f, g)


@kernel
def _two_axis_jac(b, x, y, a, vals):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = a
    two_axis_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                      setp, omega_b, vals)


@kernel
def _sixth_res(b, x, y, a, f, g):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = a
    sixth_order_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale,
                         status, setp, omega_b, f, g)


@kernel
def _sixth_jac(b, x, y, a, vals):
    nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status, setp, omega_b = a
    sixth_order_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale,
                         status, setp, omega_b, vals)


@kernel
def _dc1_res(b, x, y, a, f, g):
    nb, x_idx, vref_y, bus, vf_y, prm, setp, limits = a
    dc1_residual(b, x, y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, f, g)


@kernel
def _dc1_jac(b, x, y, a, vals):
    nb, x_idx, vref_y, bus, vf_y, prm, setp, limits = a
    dc1_jacobian(b, x, y, nb, x_idx, vref_y, bus, vf_y, prm, setp, limits, vals)


@kernel
def _tg1_res(b, x, y, a, f, g):
    x_idx, omega_cols, pm_y, prm, setp, limits = a
    tg1_residual(b, x, y, x_idx, omega_cols, pm_y, prm, setp, limits, f, g)


@kernel
def _tg1_jac(b, x, y, a, vals):
    x_idx, omega_cols, pm_y, prm, setp, limits = a
    tg1_jacobian(b, x, y, x_idx, omega_cols, pm_y, prm, setp, limits, vals)


@kernel
def _pss2_res(b, x, y, a, f, g):
    x_idx, omega_cols, vref_y, prm, limits = a
    pss2_residual(b, x, y, x_idx, omega_cols, vref_y, prm, limits, f, g)


@kernel
def _pss2_jac(b, x, y, a, vals):
    x_idx, omega_cols, vref_y, prm, limits = a
    pss2_jacobian(b, x, y, x_idx, omega_cols, vref_y, prm, limits, vals)


@kernel
def _static_res(b, x, y, a, f, g):
    nb, bus, p, q, status = a
    static_gen_residual(b, nb, bus, p, q, status, g)


@kernel
def _gfl_res(b, x, y, a, f, g):
    nb, x_idx, bus, prm, flags, setp, status, scale, vq, iq, vp, ip = a
    gfl_residual(b, x, y, nb, x_idx, bus, prm, flags, setp, status, scale, vq, iq, vp, ip,
                 f, g)


@kernel
def _gfl_jac(b, x, y, a, vals):
    nb, x_idx, bus, prm, flags, setp, status, scale, vq, iq, vp, ip = a
    gfl_jacobian(b, x, y, nb, x_idx, bus, prm, flags, setp, status, scale, vq, iq, vp, ip,
                 vals)


@kernel
def _ib_res(b, x, y, a, f, g):
    nb, bus, y_idx, ref = a
    infinite_bus_residual(b, x, y, nb, bus, y_idx, ref, f, g)


@kernel
def _ib_jac(b, x, y, a, vals):
    nb, bus, y_idx, ref = a
    infinite_bus_jacobian(b, x, y, nb, bus, y_idx, ref, vals)


@kernel
def _no_jac(b, x, y, a, vals):
    """A constant injection: no Jacobian entries."""


def _slot_kernels(kind: str) -> tuple:
    return {
        "gsc": (_gsc_res, _gsc_jac), "zip_load": (_zip_res, _zip_jac),
        "classical": (_classical_res, _classical_jac),
        "two_axis": (_two_axis_res, _two_axis_jac), "sixth_order": (_sixth_res, _sixth_jac),
        "exciter_dc1": (_dc1_res, _dc1_jac), "governor_tg1": (_tg1_res, _tg1_jac),
        "pss2": (_pss2_res, _pss2_jac), "static_gen": (_static_res, _no_jac),
        "gfl": (_gfl_res, _gfl_jac), "infinite_bus": (_ib_res, _ib_jac),
    }[kind]


# ---------------------------------------------------------------------------- dispatch
# ``on_slot(b, x, y, slot, out...)`` per kind and role: nothing when the slot is None, the
# kind's function otherwise, decided at compile time (numba.extending.overload on the type).
def _absent(slot) -> bool:
    return slot is None or isinstance(slot, numba.types.NoneType)


def _residual_on_slot(run):
    def py(b, x, y, slot, f, g):  # plain Python (without numba the compiled path is unused)
        if slot is not None:
            run(b, x, y, slot[0], f, g)

    if numba is not None:
        @numba.extending.overload(py, inline="always", jit_options=_OPTS)
        def _ov(b, x, y, slot, f, g):
            if _absent(slot):
                return lambda b, x, y, slot, f, g: None

            def impl(b, x, y, slot, f, g):
                run(b, x, y, slot[0], f, g)
            return impl
    return py


def _jacobian_on_slot(run):
    def py(b, x, y, slot, vals):
        if slot is not None:
            run(b, x, y, slot[0], vals)

    if numba is not None:
        @numba.extending.overload(py, inline="always", jit_options=_OPTS)
        def _ov(b, x, y, slot, vals):
            if _absent(slot):
                return lambda b, x, y, slot, vals: None

            def impl(b, x, y, slot, vals):
                run(b, x, y, slot[0], vals)
            return impl
    return py


def _values(slot):
    """The value array the slot's Jacobian kernel writes (empty for an absent kind)."""
    return np.empty(0 if slot is None else slot[1].shape[0])


def _scatter_slot(slot, vals, J):
    """``J[rows, cols] += vals`` at the slot's positions (positions may repeat)."""
    if slot is not None:
        rows, cols = slot[1], slot[2]
        for k in range(rows.shape[0]):
            J[rows[k], cols[k]] += vals[k]


_OPTS = {"fastmath": FASTMATH}
if numba is not None:
    _values_py, _scatter_py = _values, _scatter_slot

    @numba.extending.overload(_values_py, inline="always", jit_options=_OPTS)
    def _values_ov(slot):
        if _absent(slot):
            return lambda slot: np.empty(0)
        return lambda slot: np.empty(slot[1].shape[0])

    @numba.extending.overload(_scatter_py, inline="always", jit_options=_OPTS)
    def _scatter_ov(slot, vals, J):
        if _absent(slot):
            return lambda slot, vals, J: None

        def impl(slot, vals, J):
            rows, cols = slot[1], slot[2]
            for k in range(rows.shape[0]):
                J[rows[k], cols[k]] += vals[k]
        return impl

(_R_GSC, _R_ZIP, _R_CL, _R_TA, _R_SO, _R_DC1, _R_TG1, _R_PSS, _R_SG, _R_GFL, _R_IB) = (
    _residual_on_slot(_slot_kernels(k)[0]) for k in KINDS)
(_J_GSC, _J_ZIP, _J_CL, _J_TA, _J_SO, _J_DC1, _J_TG1, _J_PSS, _J_SG, _J_GFL, _J_IB) = (
    _jacobian_on_slot(_slot_kernels(k)[1]) for k in KINDS)


@kernel
def models_residual(b, x, y, m, f, g):
    """Every present kind's ``f`` rows and its additions to ``g`` (realisation ``b``)."""
    _R_GSC(b, x, y, m[0], f, g)
    _R_ZIP(b, x, y, m[1], f, g)
    _R_CL(b, x, y, m[2], f, g)
    _R_TA(b, x, y, m[3], f, g)
    _R_SO(b, x, y, m[4], f, g)
    _R_DC1(b, x, y, m[5], f, g)
    _R_TG1(b, x, y, m[6], f, g)
    _R_PSS(b, x, y, m[7], f, g)
    _R_SG(b, x, y, m[8], f, g)
    _R_GFL(b, x, y, m[9], f, g)
    _R_IB(b, x, y, m[10], f, g)


@kernel
def models_jacobian(b, x, y, m, vals):
    """Every present kind's Jacobian values into ``vals[k]`` (at the rows and columns of
    slot ``k``; ``vals`` from :func:`jacobian_scratch`)."""
    _J_GSC(b, x, y, m[0], vals[0])
    _J_ZIP(b, x, y, m[1], vals[1])
    _J_CL(b, x, y, m[2], vals[2])
    _J_TA(b, x, y, m[3], vals[3])
    _J_SO(b, x, y, m[4], vals[4])
    _J_DC1(b, x, y, m[5], vals[5])
    _J_TG1(b, x, y, m[6], vals[6])
    _J_PSS(b, x, y, m[7], vals[7])
    _J_SG(b, x, y, m[8], vals[8])
    _J_GFL(b, x, y, m[9], vals[9])
    _J_IB(b, x, y, m[10], vals[10])


@kernel
def jacobian_scratch(m):
    """The value arrays :func:`models_jacobian` writes, one per slot."""
    return (_values(m[0]), _values(m[1]), _values(m[2]), _values(m[3]), _values(m[4]),
            _values(m[5]), _values(m[6]), _values(m[7]), _values(m[8]), _values(m[9]),
            _values(m[10]))


@kernel
def models_scatter(m, vals, J):
    """``J[rows, cols] += vals`` for every slot (positions may repeat)."""
    _scatter_slot(m[0], vals[0], J)
    _scatter_slot(m[1], vals[1], J)
    _scatter_slot(m[2], vals[2], J)
    _scatter_slot(m[3], vals[3], J)
    _scatter_slot(m[4], vals[4], J)
    _scatter_slot(m[5], vals[5], J)
    _scatter_slot(m[6], vals[6], J)
    _scatter_slot(m[7], vals[7], J)
    _scatter_slot(m[8], vals[8], J)
    _scatter_slot(m[9], vals[9], J)
    _scatter_slot(m[10], vals[10], J)
