"""What every synchronous-machine model shares: swing equation, algebraic stator, injections.

Per machine, pu on its base ``S_n`` (``scale = S_n / S_b`` to the system base), ``omega`` in pu,
angles in rad, in the machine's ``d, q`` frame with ``vd = v sin(delta - theta)``,
``vq = v cos(delta - theta)`` (PSAT/Sauer-Pai convention)::

    delta'   = Omega_b (omega - 1)
    2H omega' = pm - pe - D (omega - 1),          pe = (vq + ra iq) iq + (vd + ra id) id
    0 = vd + ra id - E_d - X_q iq                 (algebraic ``id``)
    0 = vq + ra iq - E_q + X_d id                 (algebraic ``iq``)
    0 = pm_0 - pm  [+ governor output - pm_0]     (algebraic ``pm``)
    0 = vf_0 - vf  [+ exciter output - vf_0]      (algebraic ``vf``)
    P = vd id + vq iq,  Q = vq id - vd iq         (into the bus, times ``scale``)

``E_d, E_q, X_d, X_q`` are the model's internal emf and stator reactances (classical:
``0, e'q, x'd, x'd``; two-axis: ``e'd, e'q, x'd, x'q``; sixth: ``e''d, e''q, x''d, x''q``); the
subclass adds its rotor equations. A governor or exciter couples in by adding to the ``pm`` or
``vf`` row (PSAT's convention), so the machine works alone with constant ``pm`` and ``vf``.

A tripped machine (``status`` 0, its breaker open) keeps its rows but is decoupled: the stator
rows become ``0 = id``, ``0 = iq`` (no current, so ``pe = 0`` and no injection) and the turbine
power leaves the swing equation (the valves close: ``2H omega' = -D (omega - 1)``); the rotor
and field equations and the controls keep running on bounded inputs, so the DAE stays regular.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from simcore.dae import Block, Layout
from simcore.jit import kernel
from simcore.machines_data import MachineData
from simcore.models.blocks import BlockBuilder, KernelEvaluation

ALGEBS = ("id", "iq", "pm", "vf")
PARAMS = ("H", "D", "ra", "xd", "xq", "x1d", "x1q", "x2d", "x2q", "t1d0", "t1q0", "t2d0",
          "t2q0", "sat_a", "sat_b", "gd", "gq")
"""Columns of the kernels' packed parameters ``prm (B, n, 17)`` (zero where a model has none)."""
(H, D, RA, XD, XQ, X1D, X1Q, X2D, X2Q, T1D0, T1Q0, T2D0, T2Q0, SAT_A, SAT_B, GD, GQ) = range(17)
CORE_ENTRIES = (
    ("delta", "omega"), ("omega", "omega"), ("omega", "pm"), ("omega", "id"), ("omega", "iq"),
    ("omega", "delta"), ("omega", "theta"), ("omega", "v"),
    ("id", "delta"), ("id", "theta"), ("id", "v"), ("id", "id"), ("id", "iq"),
    ("iq", "delta"), ("iq", "theta"), ("iq", "v"), ("iq", "iq"), ("iq", "id"),
    ("pm", "pm"), ("vf", "vf"),
    ("P", "delta"), ("P", "theta"), ("P", "v"), ("P", "id"), ("P", "iq"),
    ("Q", "delta"), ("Q", "theta"), ("Q", "v"), ("Q", "id"), ("Q", "iq"),
)
"""(row, column) of the Jacobian entries every machine has, in :func:`machine_jacobian`'s order
(``P, Q``: the bus balances; ``theta, v``: the bus variables)."""


class SynchronousMachine(KernelEvaluation):
    """Base class: a subclass sets ``name``, ``STATES``, ``FIELDS`` and the rotor hooks."""

    name = "machine"
    kind = ""
    STATES: tuple[str, ...] = ("delta", "omega")
    FIELDS: tuple[str, ...] = ("H", "D", "ra", "x1d")
    E_D: str | None = None  # state carrying E_d (None: zero)
    E_Q: str | None = None  # state carrying E_q (None: the constant set-point)

    def __init__(self, layout: Layout, bus_pos, data: list[MachineData], labels: list[str],
                 s_b_mva: float, omega_b: float, B: int, damping: float | None = None,
                 saturation: bool = False):
        self.layout = layout
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self.n = self.bus_pos.size
        self.B = B
        self.labels = labels
        self.data = data
        self.omega_b = omega_b
        self.scale = np.array([d.s_n_mva for d in data]) / s_b_mva
        prm = {f: np.array([getattr(d, f) for d in data], dtype=float) for f in self.FIELDS}
        if damping is not None:
            prm["D"] = np.full(self.n, float(damping))
        if not saturation:
            prm["sat_a"] = np.zeros(self.n)
            prm["sat_b"] = np.zeros(self.n)
        self.p = {k: np.broadcast_to(v, (B, self.n)) for k, v in prm.items()}
        self.status = np.ones((B, self.n))
        ns = len(self.STATES)
        start = layout.add_states([f"{lab}.{s}" for lab in labels for s in self.STATES])
        self.x_idx = start + np.arange(ns * self.n).reshape(self.n, ns)
        ystart = layout.add_algebs([f"{lab}.{a}" for lab in labels for a in ALGEBS])
        self.y_idx = ystart + np.arange(4 * self.n).reshape(self.n, 4)  # positions in y
        self.setpoints: dict[str, np.ndarray] = {}
        self._unique = np.unique(self.bus_pos).size == self.n
        self._builder = BlockBuilder(layout)
        self._derived()

    def _derived(self) -> None:
        """Derived per-device constants (subclasses)."""

    # ------------------------------------------------------------------ columns
    def col(self, state: str) -> np.ndarray:
        """Global columns (and ``f`` rows) of ``state`` of every machine, ``(n,)``."""
        return self.x_idx[:, self.STATES.index(state)]

    def algeb_col(self, name: str) -> np.ndarray:
        """Global columns (and ``g`` rows) of algebraic ``name`` (id, iq, pm, vf), ``(n,)``."""
        return self.layout.nx + self.y_pos(name)

    def y_pos(self, name: str) -> np.ndarray:
        """Positions in ``y`` of algebraic ``name`` (id, iq, pm, vf) of every machine, ``(n,)``."""
        return self.y_idx[:, ALGEBS.index(name)]

    def angle_columns(self) -> np.ndarray:
        return self.col("delta")

    def angle_stiff(self) -> np.ndarray:
        return np.zeros(self.B, dtype=bool)

    # ------------------------------------------------------------------ stator reactances
    STATOR_X: ClassVar[tuple[str, str]] = ("x1d", "x1d")  # parameters giving X_d, X_q

    # ------------------------------------------------------------------ initialisation
    def init(self, v: np.ndarray, theta: np.ndarray, s_gen_sys: np.ndarray):
        """States ``(n, ns)`` and algebraics ``(n, 4)`` from the power flow; sets ``pm_0``,
        ``vf_0`` (and the classical ``e'q``). The point is an equilibrium."""
        p = {k: val[0] for k, val in self.p.items()}
        vk, thk = v[self.bus_pos], theta[self.bus_pos]
        V = vk * np.exp(1j * thk)
        I = np.conj(s_gen_sys / self.scale / V)
        x_axis = self.init_axis_reactance(p)
        E = V + (p["ra"] + 1j * x_axis) * I
        delta = np.angle(E)
        rot = np.exp(-1j * (delta - np.pi / 2))
        Idq, Vdq = I * rot, V * rot
        id_, iq = Idq.real, Idq.imag
        vd, vq = Vdq.real, Vdq.imag
        pm = vd * id_ + vq * iq + p["ra"] * (id_**2 + iq**2)
        x0 = np.zeros((self.n, len(self.STATES)))
        x0[:, 0] = delta
        x0[:, 1] = 1.0
        vf = self.init_rotor(x0, p, vd, vq, id_, iq, np.abs(E))
        self.setpoints.update({"pm_0": pm, "vf_0": vf})
        return x0, np.stack([id_, iq, pm, vf], -1)

    def init_axis_reactance(self, p: dict) -> np.ndarray:
        """Reactance that places the emf on the q axis at steady state (``xq``, classical
        ``x'd``)."""
        return p["xq"]

    def init_rotor(self, x0, p, vd, vq, id_, iq, e_mag) -> np.ndarray:
        """Fill the rotor states of ``x0``; return the field voltage ``vf_0``."""
        raise NotImplementedError

    # ------------------------------------------------------------------ equations
    # kernels of the subclass (its file): residual and Jacobian of one realisation
    KERNELS: ClassVar[tuple] = ()
    EXTRA: ClassVar[tuple[tuple[str, str], ...]] = ()  # (row, column) of the subclass's entries

    def kernel_params(self) -> tuple:
        """The arguments of the machine kernels after ``b, x, y`` (see
        :func:`machine_residual`); parameters re-read from ``self.p`` when it changed."""
        key = (*(id(self.p.get(k)) for k in PARAMS), *map(id, self.setpoints.values()))
        if getattr(self, "_kp_key", None) != key:
            prm = np.zeros((self.B, self.n, len(PARAMS)))
            for j, k in enumerate(PARAMS):
                if k in self.p:
                    prm[..., j] = self.p[k]
            emf = np.array([-1 if e is None else self.STATES.index(e)
                            for e in (self.E_D, self.E_Q)], dtype=np.int64)
            sp = self.setpoints
            self._kp = (prm, emf, np.array([PARAMS.index(c) for c in self.STATOR_X],
                                           dtype=np.int64),
                        np.asarray(sp.get("e1q", np.zeros(self.n)), dtype=float),
                        np.ascontiguousarray(np.stack([sp["pm_0"], sp["vf_0"]], -1)))
            self._kp_key = key
        return (self.layout.n_bus, np.ascontiguousarray(self.x_idx, dtype=np.int64),
                np.ascontiguousarray(self.y_idx, dtype=np.int64),
                self.bus_pos.astype(np.int64), self._kp[0], self._kp[1], self._kp[2],
                self._kp[3], self.scale, self.status, self._kp[4], float(self.omega_b))

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of the values the kernel writes: entry-major, ``(e n + k)`` for
        entry ``e`` of device ``k``; the entries of :data:`CORE_ENTRIES`, then ``EXTRA``."""
        lay = self.layout
        cols = {s: self.col(s) for s in self.STATES}
        cols.update({a: self.algeb_col(a) for a in ALGEBS})
        cols.update({"theta": lay.theta_col(self.bus_pos), "v": lay.v_col(self.bus_pos),
                     "P": lay.p_row(self.bus_pos), "Q": lay.q_row(self.bus_pos)})
        pairs = CORE_ENTRIES + self.EXTRA
        rows = np.concatenate([cols[r] for r, _ in pairs]).astype(np.int64)
        return rows, np.concatenate([cols[c] for _, c in pairs]).astype(np.int64)

    def kinematic_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``delta' = Omega_b omega + const``: (rows, drivers, coefficients)."""
        return self.col("delta"), self.col("omega"), np.full(self.n, self.omega_b)

    def mass_blocks(self, B: int) -> list[Block]:
        out = [Block(self.col("delta"), self.col("delta"), np.ones((B, self.n))),
               Block(self.col("omega"), self.col("omega"), 2.0 * self.p["H"])]
        for state, key in self.MASS.items():
            out.append(Block(self.col(state), self.col(state), np.array(self.p[key])))
        return out

    MASS: ClassVar[dict[str, str]] = {}

    # ------------------------------------------------------------------ reporting
    def initial_conditions(self, x0: np.ndarray) -> dict[str, np.ndarray]:
        """``delta_deg, ed1, eq1, efd`` per machine (``(n,)``) at the initial point ``x0
        (nx,)``: the book's ``delta, E'd, E'q, Efd``."""
        xs = x0[self.x_idx]
        e1d = xs[:, self.STATES.index("e1d")] if "e1d" in self.STATES else np.zeros(self.n)
        e1q = (xs[:, self.STATES.index("e1q")] if "e1q" in self.STATES
               else self.setpoints["e1q"])
        return {"delta_deg": np.rad2deg(xs[:, 0]), "ed1": e1d, "eq1": e1q,
                "efd": self.setpoints["vf_0"]}


def saturation(p: dict, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``S(e) = sat_a exp(sat_b e)`` and its derivative (zero when ``sat_a = 0``)."""
    s = p["sat_a"] * np.exp(p["sat_b"] * e)
    return s, p["sat_b"] * s


# ---------------------------------------------------------------------------- kernels
# What every machine shares, once, for one realisation ``b`` (see simcore.models.gsc): the
# swing equation, the algebraic stator, the pm/vf rows and the injections. The subclass's
# kernels (its file) call these and add the rotor rows. Parameters
# (SynchronousMachine.kernel_params): ``x_idx (n, ns)`` state columns (delta, omega first),
# ``y_idx (n, 4)`` positions in ``y`` of id, iq, pm, vf, ``bus (n,)``, ``prm (B, n, 17)``
# (:data:`PARAMS`), ``emf (2,)`` the state index of E_d, E_q (-1: zero, resp. ``e1q_c``),
# ``xcols (2,)`` the columns of ``prm`` giving X_d, X_q, ``e1q_c (n,)`` the classical constant
# emf, ``scale (n,)``, ``status (B, n)``, ``setp (n, 2)`` pm_0, vf_0.


@kernel
def machine_residual(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, f, g):
    """Swing and stator rows, pm/vf rows and injections of every machine; a tripped machine
    has ``0 = id``, ``0 = iq`` and no turbine power."""
    for k in range(bus.shape[0]):
        p = prm[b, k]
        i = bus[k]
        delta = x[x_idx[k, 0]]
        omega = x[x_idx[k, 1]]
        id_, iq, pm, vf = y[y_idx[k, 0]], y[y_idx[k, 1]], y[y_idx[k, 2]], y[y_idx[k, 3]]
        v = y[nb + i]
        phi = delta - y[i]
        vd = v * np.sin(phi)
        vq = v * np.cos(phi)
        ed = 0.0 if emf[0] < 0 else x[x_idx[k, emf[0]]]
        eq = e1q_c[k] if emf[1] < 0 else x[x_idx[k, emf[1]]]
        Xd, Xq, ra = p[xcols[0]], p[xcols[1]], p[RA]
        pe = (vq + ra * iq) * iq + (vd + ra * id_) * id_
        stator_d = vd + ra * id_ - ed - Xq * iq
        stator_q = vq + ra * iq - eq + Xd * id_
        pm_in = pm
        if status[b, k] == 0:  # open breaker: no stator current, no turbine power
            stator_d, stator_q, pm_in = id_, iq, 0.0
        f[x_idx[k, 0]] = omega_b * (omega - 1.0)
        f[x_idx[k, 1]] = pm_in - pe - p[D] * (omega - 1.0)
        g[y_idx[k, 0]] += stator_d
        g[y_idx[k, 1]] += stator_q
        g[y_idx[k, 2]] += setp[k, 0] - pm
        g[y_idx[k, 3]] += setp[k, 1] - vf
        w = scale[k] * status[b, k]
        g[i] += (vd * id_ + vq * iq) * w
        g[nb + i] += (vq * id_ - vd * iq) * w


@kernel
def machine_jacobian(b, x, y, nb, x_idx, y_idx, bus, prm, emf, xcols, e1q_c, scale, status,
                     setp, omega_b, vals):
    """The :data:`CORE_ENTRIES` of every machine into ``vals`` (entry-major: ``e n + k``)."""
    n = bus.shape[0]
    for k in range(n):
        p = prm[b, k]
        i = bus[k]
        delta = x[x_idx[k, 0]]
        id_, iq = y[y_idx[k, 0]], y[y_idx[k, 1]]
        v = y[nb + i]
        phi = delta - y[i]
        vd = v * np.sin(phi)
        vq = v * np.cos(phi)
        Xd, Xq, ra = p[xcols[0]], p[xcols[1]], p[RA]
        on = status[b, k] != 0
        keep = 1.0 if on else 0.0
        pe_d = vq * id_ - vd * iq
        pe_v = (vq * iq + vd * id_) / v
        vals[k] = omega_b
        vals[n + k] = -p[D]
        vals[2 * n + k] = keep
        vals[3 * n + k] = -(vd + 2 * ra * id_)
        vals[4 * n + k] = -(vq + 2 * ra * iq)
        vals[5 * n + k] = -pe_d
        vals[6 * n + k] = pe_d
        vals[7 * n + k] = -pe_v
        vals[8 * n + k] = vq * keep
        vals[9 * n + k] = -vq * keep
        vals[10 * n + k] = vd / v * keep
        vals[11 * n + k] = ra if on else 1.0
        vals[12 * n + k] = -Xq * keep
        vals[13 * n + k] = -vd * keep
        vals[14 * n + k] = vd * keep
        vals[15 * n + k] = vq / v * keep
        vals[16 * n + k] = ra if on else 1.0
        vals[17 * n + k] = Xd * keep
        vals[18 * n + k] = -1.0
        vals[19 * n + k] = -1.0
        w = scale[k] * status[b, k]
        P = vd * id_ + vq * iq
        Q = vq * id_ - vd * iq
        dP_d = vq * id_ - vd * iq
        dQ_d = -vd * id_ - vq * iq
        vals[20 * n + k] = w * dP_d
        vals[21 * n + k] = -w * dP_d
        vals[22 * n + k] = w * P / v
        vals[23 * n + k] = w * vd
        vals[24 * n + k] = w * vq
        vals[25 * n + k] = w * dQ_d
        vals[26 * n + k] = -w * dQ_d
        vals[27 * n + k] = w * Q / v
        vals[28 * n + k] = w * vq
        vals[29 * n + k] = -w * vd


N_CORE = len(CORE_ENTRIES)
