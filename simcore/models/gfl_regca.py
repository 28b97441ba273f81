"""Grid-following renewable converter: WECC REGC_A converter interface with REEC_A electrical
control (the generic model of wind type 4 and solar plants), optional second-order PLL.

Per unit of the unit's rating (MBASE); injections are scaled to the system base. ``v`` and
``theta`` are the terminal bus voltage and angle; currents are positive when they inject:
``ip`` active, ``iq`` reactive (capacitive, "Q out" positive; PSS/E's ``Iqcmd`` has the other
sign). States per device::

    Trv    vt'   = v - vt                                  REEC_A voltage filter
    Tp     pe'   = Pe - pe                                 REEC_A power filter (PF control)
    Tiq    s4'   = Qref / vp - s4                          Q / PF control (frozen in a dip)
           xv'   = Kvi verr                                V control PI (frozen in a dip; AW)
    Tpord  pord' = p_ref - pord                            on [Pmin, Pmax] (frozen in a dip)
    Tg     ip'   = min(Ipcmd - ip, Tg Rrpwr)               REGC_A, upper limit LVPL(vl)
    Tg     iq'   = clip(Iqcmd - iq, Tg Iqrmin, Tg Iqrmax)  REGC_A
    Tfltr  vl'   = v - vl                                  REGC_A LVPL voltage filter
           th'   = Kp_pll v sin(theta - th) + w            PLL (option ``pll``)
           w'    = Ki_pll v sin(theta - th)

with ``vp = max(v, 0.01)``, ``Qref`` = ``q0`` (``q_control="q"``) or ``pe tan(phi0)``
(``"pf"``), on ``[Qmin, Qmax]``; ``Qsel = s4`` (``"q"``, ``"pf"``) or
``clip(Kvp verr + xv, -Iqmax, Iqmax)`` (``"v"``, ``verr = v_ref - vt - Kc (Qe - q0)``,
``v_ref`` the power-flow voltage, ``Kc`` an optional reactive droop);
``Iqinj = clip(Kqv db(v_ref0 - vt), Iql1, Iqh1)`` during a voltage dip
(``v < Vdip`` or ``v > Vup``), zero otherwise; ``Iqcmd = clip(Qsel + Iqinj, -Iqmax, Iqmax)``,
``Ipcmd = clip(pord / vp, 0, Ipmax)``. Current limit, Q priority: ``Iqmax = min(VDL1(vt),
Imax)``, ``Ipmax = sqrt(max(Imax^2 - Iqcmd^2, 0))``; P priority: ``Ipmax = min(VDL2(vt),
Imax)``, ``Iqmax = sqrt(max(Imax^2 - Ipcmd^2, 0))``. Output (REGC_A): ``Ipout = ip LVG(v)``
(low-voltage active current management), ``Iqout = max(iq - max(Khv (v - Volim), 0), Iolim)``
(high-voltage reactive current management) and ``S = v (Ipout + j Iqout) e^{j (theta - th)}``
(without the PLL ``th = theta``: PSS/E's REGCA1 and ANDES's use the terminal angle).

Limits, the dip flag and the freeze are chosen at every residual evaluation;
``limits_active = False`` linearises without any of them (small-signal analysis). A time
constant 0 makes its state algebraic (``0 = u - x``; such a state is not frozen).
The residual and the Jacobian come from one evaluation with forward derivatives
(:class:`_D`), so the equations live in :meth:`GFLModel._equations` only.
"""

from __future__ import annotations

import numpy as np

from simcore.dae import Block, EvalContext, Layout
from simcore.models.blocks import BlockBuilder
from simcore.models.gfl_params import GFLParams

V_FLOOR = 0.01  # pu: vp = max(v, V_FLOOR)
BASE_STATES = ("vt", "pe", "s4", "xv", "pord", "ip", "iq", "vl")
PLL_STATES = ("th", "w")
MASS = {"vt": "Trv", "pe": "Tp", "s4": "Tiq", "pord": "Tpord", "ip": "Tg", "iq": "Tg",
        "vl": "Tfltr"}


class _D:
    """A value ``(b, n)`` with its partial derivatives ``{variable: (b, n)}``."""

    __slots__ = ("d", "v")

    def __init__(self, v, d=None):
        self.v = v
        self.d = d or {}

    def _lin(self, other, a: float, c: float) -> _D:  # a * self + c * other
        if not isinstance(other, _D):
            return _D(a * self.v + c * other, {k: a * g for k, g in self.d.items()})
        d = {k: a * g for k, g in self.d.items()}
        for k, g in other.d.items():
            d[k] = d[k] + c * g if k in d else c * g
        return _D(a * self.v + c * other.v, d)

    def __add__(self, o):
        return self._lin(o, 1.0, 1.0)

    __radd__ = __add__

    def __sub__(self, o):
        return self._lin(o, 1.0, -1.0)

    def __rsub__(self, o):
        return self._lin(o, -1.0, 1.0)

    def __neg__(self):
        return self.scale(-1.0)

    def scale(self, s) -> _D:
        return _D(s * self.v, {k: s * g for k, g in self.d.items()})

    def __mul__(self, o):
        if not isinstance(o, _D):
            return self.scale(o)
        d = {k: g * o.v for k, g in self.d.items()}
        for k, g in o.d.items():
            d[k] = d[k] + self.v * g if k in d else self.v * g
        return _D(self.v * o.v, d)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, _D):
            return self.scale(1.0 / o)
        return self * o.inv()

    def inv(self) -> _D:
        return _D(1.0 / self.v, {k: -g / self.v**2 for k, g in self.d.items()})

    def func(self, value, slope) -> _D:
        """``f(self)`` given ``f``'s value and slope at ``self.v``."""
        return _D(value, {k: slope * g for k, g in self.d.items()})

    def where(self, mask, other) -> _D:
        """``self`` where ``mask``, ``other`` elsewhere."""
        other = other if isinstance(other, _D) else _D(np.broadcast_to(other, self.v.shape))
        d = {}
        for k in set(self.d) | set(other.d):
            a, c = self.d.get(k, 0.0), other.d.get(k, 0.0)
            d[k] = np.where(mask, a, c)
        return _D(np.where(mask, self.v, other.v), d)


def _clip_lo_first(u: _D, lo, hi, active: bool) -> _D:
    """``min(max(u, lo), hi)``: ``hi`` wins where ``lo > hi``."""
    if not active:
        return u
    lo = lo if isinstance(lo, _D) else _D(np.broadcast_to(lo, u.v.shape))
    hi = hi if isinstance(hi, _D) else _D(np.broadcast_to(hi, u.v.shape))
    w = u.where(u.v >= lo.v, lo)
    return w.where(w.v <= hi.v, hi)


def _sqrt_pos(u: _D) -> _D:
    """``sqrt(max(u, 0))`` (slope 0 at and below 0)."""
    pos = u.v > 0
    r = np.sqrt(np.where(pos, u.v, 0.0))
    return u.func(r, np.where(pos, 0.5 / np.where(pos, r, 1.0), 0.0))


def _piecewise(u: _D, xs, ys) -> _D:
    """Piecewise-linear ``ys(xs)`` (one table ``(k,)`` for every device) at ``u``, flat
    outside ``[xs[0], xs[-1]]``; the slope is 0 outside and on flat segments."""
    x, y = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    val = np.interp(u.v, x, y)
    seg = np.clip(np.searchsorted(x, u.v, side="right") - 1, 0, x.size - 2)
    slopes = np.diff(y) / np.diff(x)
    inside = (u.v > x[0]) & (u.v < x[-1])
    return u.func(val, np.where(inside, slopes[seg], 0.0))


class GFLModel:
    """All grid-following converters of a system (one control mode and PLL option for all).

    ``bus_pos`` (n,), ``s_n`` (n,) MVA ratings, ``params`` a :class:`GFLParams`, ``B`` the
    batch size. Initialise with :meth:`init`; ``setpoints["p_ref"]`` (B, n) is the active power
    reference (pu MBASE) that a test or an event may change."""

    name = "gfl"

    def __init__(self, layout: Layout, bus_pos, s_n, base_mva: float, params: GFLParams,
                 labels: list[str], B: int, omega_b: float):
        self.layout = layout
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self.n = self.bus_pos.size
        self.B = B
        self.labels = labels
        self.params = params
        self.omega_b = float(omega_b)
        self.s_n = np.asarray(s_n, dtype=float)
        self.scale = self.s_n / base_mva  # pu MBASE -> pu system base
        self.STATES = BASE_STATES + (PLL_STATES if params.pll else ())
        ns = len(self.STATES)
        start = layout.add_states([f"{lab}.{s}" for lab in labels for s in self.STATES])
        self.x_idx = start + np.arange(ns * self.n).reshape(self.n, ns)
        self.status = np.ones((B, self.n))
        self.limits_active = True
        self.gen_positions: np.ndarray | None = None
        self.setpoints: dict[str, np.ndarray] = {}
        self._builder = BlockBuilder(layout)

    # --- layout helpers -------------------------------------------------------------------
    def col(self, state: str) -> np.ndarray:
        return self.x_idx[:, self.STATES.index(state)]

    def _var_cols(self) -> dict[str, np.ndarray]:
        lay = self.layout
        cols = {"v": lay.v_col(self.bus_pos), "theta": lay.theta_col(self.bus_pos)}
        cols.update({s: self.col(s) for s in self.STATES})
        return cols

    def angle_columns(self) -> np.ndarray:
        """The PLL angles move with a uniform shift of all angles."""
        return self.col("th") if self.params.pll else np.zeros(0, dtype=int)

    # --- initialisation -------------------------------------------------------------------
    def init(self, v: np.ndarray, theta: np.ndarray, s_gen_sys: np.ndarray) -> np.ndarray:
        """States ``(n, ns)`` at the power-flow point ``v, theta (n_bus,)``, generation
        ``s_gen_sys (n,)`` pu system base. Raises ValueError naming the converter and the
        limit that the operating point violates."""
        p = self.params
        vb = v[self.bus_pos]
        s0 = np.asarray(s_gen_sys, dtype=complex) / self.scale  # pu MBASE
        p0, q0 = s0.real, s0.imag
        vp = np.maximum(vb, V_FLOOR)
        ip0, iq0 = p0 / vp, q0 / vp
        phi0 = np.arctan2(q0, p0)
        checks = [
            ("p_max", p0 > p.p_max + 1e-9, "P above p_max"),
            ("p_min", p0 < p.p_min - 1e-9, "P below p_min"),
            ("q_max", q0 > p.q_max + 1e-9, "Q above q_max"),
            ("q_min", q0 < p.q_min - 1e-9, "Q below q_min"),
            ("i_max", np.hypot(ip0, iq0) > p.i_max + 1e-9, "current above i_max"),
            ("v_dip", (vb < p.v_dip) | (vb > p.v_up), "voltage outside [v_dip, v_up]"),
            ("volim", vb > p.volim, "voltage above volim (high-voltage management active)"),
            ("lvpnt1", vb < p.lvpnt1, "voltage below lvpnt1 (LVG active)"),
        ]
        if p.q_control == "pf":
            checks.append(("q_control", np.abs(p0) < 1e-9, "P = 0: power factor undefined"))
        for name, bad, why in checks:
            if np.any(bad):
                k = int(np.nonzero(bad)[0][0])
                raise ValueError(f"{name}: converter {self.labels[k]} at its power-flow point "
                                 f"(P = {p0[k]:.4g}, Q = {q0[k]:.4g} pu MBASE, v = {vb[k]:.4g} "
                                 f"pu): {why}")
        self.setpoints = {
            "p_ref": np.tile(p0, (self.B, 1)), "q_ref": np.tile(q0, (self.B, 1)),
            "tan_phi": np.tile(np.tan(phi0), (self.B, 1)), "v_ref": np.tile(vb, (self.B, 1)),
            "v_ref0": np.tile(vb if p.v_ref0 == 0 else np.full(self.n, p.v_ref0), (self.B, 1)),
        }
        xv0 = iq0 if p.q_control == "v" else np.zeros(self.n)  # v - v_ref = 0 at the start
        cols = {"vt": vb, "pe": p0, "s4": iq0,
                "xv": xv0, "pord": p0, "ip": ip0, "iq": iq0, "vl": vb,
                "th": theta[self.bus_pos], "w": np.zeros(self.n)}
        return np.stack([cols[s] for s in self.STATES], axis=-1)

    # --- equations ------------------------------------------------------------------------
    def _equations(self, ctx: EvalContext, derivs: bool):
        """Right-hand sides ``{state: _D}`` and the injection ``(P, Q)`` (pu MBASE, as _D)."""
        p, lim = self.params, self.limits_active
        sel = ctx.sel
        sp = self.setpoints if ctx.full else {k: a[sel] for k, a in self.setpoints.items()}
        b = ctx.x.shape[0]
        one = np.ones((b, self.n))

        def var(name, values):
            return _D(values, {name: one} if derivs else {})

        v = var("v", ctx.v[:, self.bus_pos])
        theta = var("theta", ctx.theta[:, self.bus_pos])
        xs = {s: var(s, ctx.x[:, self.col(s)]) for s in self.STATES}
        vt, ip, iq = xs["vt"], xs["ip"], xs["iq"]
        dip = ((v.v < p.v_dip) | (v.v > p.v_up)) if lim else np.zeros((b, self.n), bool)
        vp = v.where(v.v > V_FLOOR, V_FLOOR) if lim else v
        # --- REGC_A output (states and terminal voltage only)
        dv_hv = (v - p.volim) * p.khv
        hvg = dv_hv.where(dv_hv.v > 0, 0.0) if lim else _D(np.zeros((b, self.n)))
        iqout = iq - hvg
        if lim:
            iqout = iqout.where(iqout.v > p.iolim, p.iolim)
        if lim:
            lvg = _piecewise(v, (p.lvpnt0, p.lvpnt1), (0.0, 1.0))
            ipout = ip * lvg
        else:
            ipout = ip
        if p.pll:
            e = theta - xs["th"]
            c, s = e.func(np.cos(e.v), -np.sin(e.v)), e.func(np.sin(e.v), np.cos(e.v))
            pe = v * (ipout * c - iqout * s)
            qe = v * (ipout * s + iqout * c)
        else:
            pe, qe = v * ipout, v * iqout
        # --- REEC_A: reactive path
        qref = xs["pe"] * sp["tan_phi"] if p.q_control == "pf" else _D(sp["q_ref"])
        qref = _clip_lo_first(qref, p.q_min, p.q_max, lim)
        if p.vdl:
            iq_lim_v = _piecewise(vt, p.vq_points, p.iq_points)
            ip_lim_v = _piecewise(vt, p.vp_points, p.ip_points)
            iq_lim_v = iq_lim_v.where(iq_lim_v.v < p.i_max, p.i_max)
            ip_lim_v = ip_lim_v.where(ip_lim_v.v < p.i_max, p.i_max)
        else:
            iq_lim_v = ip_lim_v = _D(np.full((b, self.n), p.i_max))
        verr = _D(sp["v_ref"]) - vt
        if p.kc:  # reactive droop (REPC_A VCmpFlag = 0 style) on the unit's own Q
            verr = verr - (qe - sp["q_ref"]) * p.kc
        pord_lim = _clip_lo_first(xs["pord"], p.p_min, p.p_max, lim)
        ip_raw = pord_lim / vp
        if p.pq_priority == "p":
            ipmax = ip_lim_v
            ipcmd = _clip_lo_first(ip_raw, 0.0, ipmax, lim)
            iqmax = _sqrt_pos(p.i_max**2 - ipcmd * ipcmd) if lim else None
        else:
            iqmax = iq_lim_v if lim else None
        if p.q_control == "v":
            qsel = verr * p.kvp + xs["xv"]
            if lim:
                qsel = _clip_lo_first(qsel, -iqmax, iqmax, True)
        else:
            qsel = xs["s4"]
        err0 = _D(sp["v_ref0"]) - vt
        db = (err0 - p.dbd2).where(err0.v > p.dbd2,
                                   (err0 - p.dbd1).where(err0.v < p.dbd1, 0.0))
        iqinj = _clip_lo_first(db * p.kqv, p.iql1, p.iqh1, lim).where(dip, 0.0)
        iqcmd = qsel + iqinj
        if lim:
            iqcmd = _clip_lo_first(iqcmd, -iqmax, iqmax, True)
        if p.pq_priority == "q":
            ipmax = _sqrt_pos(p.i_max**2 - iqcmd * iqcmd)
            ipcmd = _clip_lo_first(ip_raw, 0.0, ipmax, lim) if lim else ip_raw
        # --- right-hand sides
        f: dict[str, _D] = {}
        f["vt"] = v - vt
        f["pe"] = pe - xs["pe"]
        s4_in = qref / vp
        f["s4"] = s4_in - xs["s4"]
        xv_rate = verr * p.kvi
        if lim and p.q_control == "v":  # conditional integration at the PI output limits
            raw = verr * p.kvp + xs["xv"]
            stop = ((raw.v >= iqmax.v) & (xv_rate.v > 0)) | ((raw.v <= -iqmax.v) & (xv_rate.v < 0))
            xv_rate = xv_rate.where(~stop, 0.0)
        f["xv"] = xv_rate if p.q_control == "v" else -xs["xv"]
        pord_rate = _D(sp["p_ref"]) - xs["pord"]
        if lim:  # anti-windup on [p_min, p_max]
            stop = (((xs["pord"].v >= p.p_max) & (pord_rate.v > 0))
                    | ((xs["pord"].v <= p.p_min) & (pord_rate.v < 0)))
            pord_rate = pord_rate.where(~stop, 0.0)
        f["pord"] = pord_rate
        ip_rate = ipcmd - ip
        iq_rate = iqcmd - iq
        if lim:
            ip_rate = ip_rate.where(ip_rate.v < p.tg * p.rrpwr, p.tg * p.rrpwr)
            if p.lvplsw:
                lvpl = _piecewise(xs["vl"], (p.zerox, p.brkpt), (0.0, p.lvpl1))
                lvpl = lvpl.where(xs["vl"].v < p.brkpt, 1e4)  # no limit above brkpt
                over = (ip.v >= lvpl.v) & (ip_rate.v > 0)
                pull = lvpl - ip
                ip_rate = ip_rate.where(~over, pull.where(pull.v < 0, 0.0))
            iq_rate = _clip_lo_first(iq_rate, p.tg * p.iqrmin, p.tg * p.iqrmax, True)
        f["ip"], f["iq"] = ip_rate, iq_rate
        f["vl"] = v - xs["vl"]
        if p.pll:
            vq = v * s
            f["th"] = vq * p.kp_pll + xs["w"]
            f["w"] = vq * p.ki_pll
        if lim:  # voltage-dip freeze of the REEC_A states with a lag (T > 0)
            for name, tkey in (("s4", "tiq"), ("pord", "tpord")):
                if getattr(p, tkey) > 0:
                    f[name] = f[name].where(~dip, 0.0)
            if p.q_control == "v":
                f["xv"] = f["xv"].where(~dip, 0.0)
        return f, pe, qe

    def residual(self, ctx: EvalContext) -> None:
        f, pe, qe = self._equations(ctx, derivs=False)
        for s in self.STATES:
            ctx.f[:, self.col(s)] = f[s].v
        st = self.status[ctx.sel] * self.scale
        ctx.add_bus_power_real(self.bus_pos, st * pe.v, st * qe.v)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        f, pe, qe = self._equations(ctx, derivs=True)
        cols = self._var_cols()
        lay = self.layout
        st = self.status[ctx.sel] * self.scale
        # every (row, variable) pair, zeros included: the pattern is the same at every call
        entries = []
        for s in self.STATES:
            for k, c in cols.items():
                entries.append((self.col(s), c, f[s].d.get(k, 0.0)))
        for row, out in ((lay.p_row(self.bus_pos), pe), (lay.q_row(self.bus_pos), qe)):
            for k, c in cols.items():
                entries.append((row, c, st * out.d.get(k, 0.0)))
        return self._builder.blocks(entries, ctx.x.shape[0])

    def mass_blocks(self, B: int) -> list[Block]:
        out = []
        for s in self.STATES:
            key = MASS.get(s)
            val = 1.0 if key is None else getattr(self.params, key.lower())
            out.append(Block(self.col(s), self.col(s), np.full((B, self.n), float(val))))
        return out

    def angle_stiff(self) -> np.ndarray:
        return np.zeros(self.B, dtype=bool)

    def active_limits(self, x: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
        """Binding limits and the dip flag at ``(x, y)``: ``{"<label>.<limit>": (B,) bool}``."""
        p = self.params
        v = y[:, self.layout.n_bus + self.bus_pos]
        pord = x[:, self.col("pord")]
        out = {}
        for k, lab in enumerate(self.labels):
            out[f"{lab}.v_dip"] = (v[:, k] < p.v_dip) | (v[:, k] > p.v_up)
            out[f"{lab}.p_max"] = pord[:, k] >= p.p_max
            out[f"{lab}.volim"] = v[:, k] > p.volim
            out[f"{lab}.lvg"] = v[:, k] < p.lvpnt1
        return out

    def currents(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """``ip``, ``iq`` (pu MBASE) of every realisation, ``(B, n)``."""
        return {"ip": x[:, self.col("ip")], "iq": x[:, self.col("iq")]}

    def injection(self, x: np.ndarray, y: np.ndarray, sel: np.ndarray | None = None
                  ) -> np.ndarray:
        """``P + jQ`` of every converter into its bus, ``(b, n)`` pu system base, at
        ``x (b, nx)``, ``y (b, ny)`` (realisations ``sel``, default all in order)."""
        sel = np.arange(x.shape[0]) if sel is None else np.asarray(sel)
        full = sel.size == self.B and bool(np.all(sel == np.arange(self.B)))
        ctx = EvalContext(x=x, y=y, sel=sel, layout=self.layout, full=full)
        _, pe, qe = self._equations(ctx, derivs=False)
        st = self.status[sel] * self.scale
        return st * (pe.v + 1j * qe.v)
