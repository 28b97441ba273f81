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

from simcore.dae import Block, EvalContext, Layout
from simcore.machines_data import MachineData
from simcore.models.blocks import BlockBuilder, Entry

ALGEBS = ("id", "iq", "pm", "vf")


class SynchronousMachine:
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
    def stator_x(self, p: dict) -> tuple[np.ndarray, np.ndarray]:
        """``X_d, X_q`` of the algebraic stator (subclasses)."""
        raise NotImplementedError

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
    def _params(self, ctx: EvalContext) -> dict:
        if ctx.full:
            return self.p
        return {k: v[ctx.sel] for k, v in self.p.items()}

    def _unpack(self, ctx: EvalContext):
        s0, ns = self.x_idx[0, 0], len(self.STATES)
        xv = ctx.x[:, s0 : s0 + ns * self.n].reshape(-1, self.n, ns)
        y0 = self.y_idx[0, 0]
        yv = ctx.y[:, y0 : y0 + 4 * self.n].reshape(-1, self.n, 4)
        v = ctx.v[:, self.bus_pos]
        theta = ctx.theta[:, self.bus_pos]
        return xv, yv, v, theta

    def _emf(self, xv) -> tuple[np.ndarray, np.ndarray]:
        ed = 0.0 if self.E_D is None else xv[..., self.STATES.index(self.E_D)]
        eq = (self.setpoints["e1q"] if self.E_Q is None
              else xv[..., self.STATES.index(self.E_Q)])
        return ed, eq

    def residual(self, ctx: EvalContext) -> None:
        p = self._params(ctx)
        xv, yv, v, theta = self._unpack(ctx)
        delta, omega = xv[..., 0], xv[..., 1]
        id_, iq, pm, vf = yv[..., 0], yv[..., 1], yv[..., 2], yv[..., 3]
        phi = delta - theta
        vd, vq = v * np.sin(phi), v * np.cos(phi)
        ed, eq = self._emf(xv)
        Xd, Xq = self.stator_x(p)
        ra = p["ra"]
        pe = (vq + ra * iq) * iq + (vd + ra * id_) * id_
        s0, ns = self.x_idx[0, 0], len(self.STATES)
        fv = ctx.f[:, s0 : s0 + ns * self.n].reshape(-1, self.n, ns)
        off = self._tripped(ctx)
        stator_d = vd + ra * id_ - ed - Xq * iq
        stator_q = vq + ra * iq - eq + Xd * id_
        pm_in = pm
        if off is not None:  # open breaker: no stator current, no turbine power
            stator_d, stator_q = np.where(off, id_, stator_d), np.where(off, iq, stator_q)
            pm_in = np.where(off, 0.0, pm)
        fv[..., 0] = self.omega_b * (omega - 1.0)
        fv[..., 1] = pm_in - pe - p["D"] * (omega - 1.0)
        self.rotor_residual(fv, xv, p, id_, iq, vf)
        y0 = self.y_idx[0, 0]
        gv = ctx.g[:, y0 : y0 + 4 * self.n].reshape(-1, self.n, 4)
        gv[..., 0] += stator_d
        gv[..., 1] += stator_q
        gv[..., 2] += self.setpoints["pm_0"] - pm
        gv[..., 3] += self.setpoints["vf_0"] - vf
        w = self.scale * self.status[ctx.sel]
        P, Q = vd * id_ + vq * iq, vq * id_ - vd * iq
        ctx.add_bus_power_real(self.bus_pos, P * w, Q * w, self._unique)

    def _tripped(self, ctx: EvalContext) -> np.ndarray | None:
        """``(b, n)`` True where the machine is tripped; None where none is (the common case:
        the equations are then evaluated exactly as without trips)."""
        off = self.status[ctx.sel] == 0
        return off if off.any() else None

    def rotor_residual(self, fv, xv, p, id_, iq, vf) -> None:
        """Write the rotor rows of ``fv`` (subclasses)."""

    def rotor_entries(self, xv, p, id_, iq) -> list[Entry]:
        """Jacobian entries of the rotor rows (subclasses)."""
        return []

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        p = self._params(ctx)
        b = ctx.x.shape[0]
        lay = self.layout
        xv, yv, v, theta = self._unpack(ctx)
        delta = xv[..., 0]
        id_, iq = yv[..., 0], yv[..., 1]
        phi = delta - theta
        vd, vq = v * np.sin(phi), v * np.cos(phi)
        Xd, Xq = self.stator_x(p)
        ra = p["ra"]
        cd, cw = self.col("delta"), self.col("omega")
        cid, ciq, cpm, cvf = (self.algeb_col(a) for a in ALGEBS)
        cth, cv = lay.theta_col(self.bus_pos), lay.v_col(self.bus_pos)
        pr, qr = lay.p_row(self.bus_pos), lay.q_row(self.bus_pos)
        # pe derivatives
        pe_d = vq * id_ - vd * iq
        pe_v = (vq * iq + vd * id_) / v
        off = self._tripped(ctx)
        keep = (lambda val: val) if off is None else (lambda val: np.where(off, 0.0, val))
        diag = (lambda val: val) if off is None else (lambda val: np.where(off, 1.0, val))
        ent: list[Entry] = [
            (cd, cw, self.omega_b),
            (cw, cw, -p["D"]),
            (cw, cpm, keep(1.0)),
            (cw, cid, -(vd + 2 * ra * id_)),
            (cw, ciq, -(vq + 2 * ra * iq)),
            (cw, cd, -pe_d),
            (cw, cth, pe_d),
            (cw, cv, -pe_v),
            # d-axis stator (tripped: 0 = id)
            (cid, cd, keep(vq)), (cid, cth, keep(-vq)), (cid, cv, keep(vd / v)),
            (cid, cid, diag(ra)), (cid, ciq, keep(-Xq)),
            # q-axis stator (tripped: 0 = iq)
            (ciq, cd, keep(-vd)), (ciq, cth, keep(vd)), (ciq, cv, keep(vq / v)),
            (ciq, ciq, diag(ra)), (ciq, cid, keep(Xd)),
            (cpm, cpm, -1.0),
            (cvf, cvf, -1.0),
        ]
        if self.E_D is not None:
            ent.append((cid, self.col(self.E_D), keep(-1.0)))
        if self.E_Q is not None:
            ent.append((ciq, self.col(self.E_Q), keep(-1.0)))
        ent += self.rotor_entries(xv, p, id_, iq)
        w = self.scale * self.status[ctx.sel]
        P, Q = vd * id_ + vq * iq, vq * id_ - vd * iq
        dP_d, dQ_d = vq * id_ - vd * iq, -vd * id_ - vq * iq
        ent += [
            (pr, cd, w * dP_d), (pr, cth, -w * dP_d), (pr, cv, w * P / v),
            (pr, cid, w * vd), (pr, ciq, w * vq),
            (qr, cd, w * dQ_d), (qr, cth, -w * dQ_d), (qr, cv, w * Q / v),
            (qr, cid, w * vq), (qr, ciq, -w * vd),
        ]
        return self._builder.blocks(ent, b)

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
