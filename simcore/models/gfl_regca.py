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
The equations are written once, in the compiled kernel :func:`_device` (one converter of one
realisation, with its forward derivatives with respect to ``v, theta`` and its own states):
the numpy batched path (:class:`~simcore.models.blocks.KernelEvaluation`), the injection and
the compiled Newton kernel (simcore.compiled) call it.
"""

from __future__ import annotations

import numpy as np

from simcore.dae import Block, Layout
from simcore.jit import kernel, njit
from simcore.models.blocks import BlockBuilder, KernelEvaluation, kernel_rows
from simcore.models.gfl_params import GFLParams

V_FLOOR = 0.01  # pu: vp = max(v, V_FLOOR)
BASE_STATES = ("vt", "pe", "s4", "xv", "pord", "ip", "iq", "vl")
PLL_STATES = ("th", "w")
MASS = {"vt": "Trv", "pe": "Tp", "s4": "Tiq", "pord": "Tpord", "ip": "Tg", "iq": "Tg",
        "vl": "Tfltr"}


class GFLModel(KernelEvaluation):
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

    # --- compiled equations (kernels below) -----------------------------------------------
    def kernel_params(self) -> tuple:
        """The arguments of :func:`gfl_residual` after ``b, x, y``: ``(n_bus, x_idx, bus, prm,
        flags, setp, status, scale, vq, iq, vp, ip)``; ``prm`` the parameters
        (:data:`KERNEL_PARAMS`), ``flags`` the options (:data:`FLAGS`), ``setp (B, n, 5)``
        the set-points (:data:`SETPOINTS`, re-read at every call: an event may replace them),
        ``status`` the model's own array (a trip shows at once), ``vq .. ip`` the VDL tables."""
        p = self.params
        prm = np.array([float(getattr(p, k)) for k in KERNEL_PARAMS])
        flags = np.array([Q_CODES[p.q_control], int(p.pq_priority == "p"), int(p.pll),
                          int(p.lvplsw), int(p.vdl), int(bool(self.limits_active))],
                         dtype=np.int64)
        setp = np.ascontiguousarray(np.stack(
            [np.broadcast_to(self.setpoints[k], (self.B, self.n)) for k in SETPOINTS], -1),
            dtype=float)
        tables = tuple(np.asarray(getattr(p, k), dtype=float)
                       for k in ("vq_points", "iq_points", "vp_points", "ip_points"))
        return (self.layout.n_bus, np.ascontiguousarray(self.x_idx, dtype=np.int64),
                self.bus_pos.astype(np.int64), prm, flags, setp, self.status,
                np.ascontiguousarray(self.scale, dtype=float), *tables)

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Every (row, variable) pair, zeros included (the pattern does not depend on the
        branches): rows the states then the bus's P and Q, variables ``v, theta`` then the
        states; entry-major, as :func:`gfl_jacobian` writes them."""
        if getattr(self, "_pos", None) is None:
            lay = self.layout
            states = [self.col(s) for s in self.STATES]
            rows = [*states, lay.p_row(self.bus_pos), lay.q_row(self.bus_pos)]
            cols = [lay.v_col(self.bus_pos), lay.theta_col(self.bus_pos), *states]
            self._pos = (np.concatenate([r for r in rows for _ in cols]).astype(np.int64),
                         np.concatenate([c for _ in rows for c in cols]).astype(np.int64))
        return self._pos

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
        out = np.empty((x.shape[0], self.n, 2))
        _injection_batch(kernel_rows(sel), np.ascontiguousarray(x, dtype=float),
                         np.ascontiguousarray(y, dtype=float), *self.kernel_params(), out)
        return out[..., 0] + 1j * out[..., 1]


# ---------------------------------------------------------------------------- kernels
# One converter ``k`` of realisation ``b``; parameters GFLModel.kernel_params. The derivatives
# are forward mode: row ``r`` of the scratch ``G (N_ROWS, n_var)`` holds the gradient of
# intermediate ``r`` with respect to the variables ``v, theta`` and the states (columns in
# that order; the rows of the variables themselves are the identity). With ``d`` False the
# gradients are skipped (``G`` may be any 2-D array).
KERNEL_PARAMS = ("volim", "khv", "iolim", "lvpnt0", "lvpnt1", "q_min", "q_max", "i_max", "kc",
                 "p_min", "p_max", "kvp", "kvi", "dbd1", "dbd2", "kqv", "iql1", "iqh1",
                 "v_dip", "v_up", "tg", "rrpwr", "zerox", "brkpt", "lvpl1", "iqrmin",
                 "iqrmax", "kp_pll", "ki_pll", "tiq", "tpord")
(VOLIM, KHV, IOLIM, LVPNT0, LVPNT1, QMIN, QMAX, IMAX, KC, PMIN, PMAX, KVP, KVI, DBD1, DBD2,
 KQV, IQL1, IQH1, VDIP, VUP, TG, RRPWR, ZEROX, BRKPT, LVPL1, IQRMIN, IQRMAX, KP_PLL, KI_PLL,
 TIQ, TPORD) = range(len(KERNEL_PARAMS))
FLAGS = ("q_control", "p_priority", "pll", "lvplsw", "vdl", "limits")
Q_CODES = {"q": 0, "pf": 1, "v": 2}  # flags[0]
F_QC, F_PPRIO, F_PLL, F_LVPLSW, F_VDL, F_LIM = range(len(FLAGS))
SETPOINTS = ("p_ref", "q_ref", "tan_phi", "v_ref", "v_ref0")
S_PREF, S_QREF, S_TAN, S_VREF, S_VREF0 = range(len(SETPOINTS))
# gradient rows: the variables (v, theta, the states in BASE_STATES + PLL_STATES order), then
# the intermediates
C_V, C_THETA, C_VT, C_PE, C_S4, C_XV, C_PORD, C_IP, C_IQ, C_VL, C_TH, C_W = range(12)
(R_ZERO, R_VP, R_HVG, R_IQOUT, R_IPOUT, R_E, R_PE, R_QE, R_QREF, R_IQLV, R_IPLV, R_VERR,
 R_PORDL, R_IPRAW, R_IPCMD, R_IQMAX, R_NIQMAX, R_RAW, R_QSEL, R_DB, R_IQINJ, R_IQCMD, R_IPMAX,
 R_LVPL) = range(12, 36)
R_F = 36  # the right-hand sides: rows R_F + state index
N_ROWS = R_F + 10


@njit
def _lin(G, r, a, i, c, j, d):
    """``G[r] = a G[i] + c G[j]``."""
    if d:
        for q in range(G.shape[1]):
            G[r, q] = a * G[i, q] + c * G[j, q]


@njit
def _copy(G, r, i, d):
    if d:
        for q in range(G.shape[1]):
            G[r, q] = G[i, q]


@njit
def _scale(G, r, a, i, d):
    if d:
        for q in range(G.shape[1]):
            G[r, q] = a * G[i, q]


@njit
def _clip(G, r, u, lo, r_lo, hi, r_hi, d):
    """``min(max(u, lo), hi)`` of ``u`` (gradient row ``r``, overwritten) with bounds of
    gradient rows ``r_lo, r_hi``: ``hi`` wins where ``lo > hi``."""
    w = u
    if not (u >= lo):
        w = lo
        _copy(G, r, r_lo, d)
    if not (w <= hi):
        w = hi
        _copy(G, r, r_hi, d)
    return w


@njit
def _sqrt_pos(G, r, u, i, d):
    """``sqrt(max(u, 0))`` of ``u`` (gradient row ``i``) into row ``r``; slope 0 at and
    below 0."""
    if u > 0:
        s = np.sqrt(u)
        _scale(G, r, 0.5 / s, i, d)
        return s
    _copy(G, r, R_ZERO, d)
    return 0.0


@njit
def _interp(u, xs, ys):
    """Piecewise-linear ``ys(xs)`` at ``u`` and its slope: flat outside ``[xs[0], xs[-1]]``
    (slope 0 there and on the end points), as ``np.interp``."""
    m = xs.shape[0]
    if u <= xs[0]:
        return ys[0], 0.0
    if u >= xs[m - 1]:
        return ys[m - 1], 0.0
    if u != u:
        return u, 0.0
    j = 0
    while j < m - 2 and xs[j + 1] <= u:
        j += 1
    slope = (ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j])
    return ys[j] + slope * (u - xs[j]), slope


@njit
def _ramp(u, x0, x1, y1):
    """:func:`_interp` of the two-point table ``(x0, 0), (x1, y1)``."""
    if u <= x0:
        return 0.0, 0.0
    if u >= x1:
        return y1, 0.0
    if u != u:
        return u, 0.0
    slope = y1 / (x1 - x0)
    return slope * (u - x0), slope


@njit
def _device(b, k, x, y, nb, x_idx, bus, p, flags, setp, vq_t, iq_t, vp_t, ip_t, G, d, fv):
    """The right-hand sides of converter ``k`` into ``fv (ns,)`` (gradients in rows ``R_F +
    s``); returns its ``(P, Q)`` (pu MBASE; gradients in rows ``R_PE, R_QE``). The
    specification is the module docstring."""
    lim = flags[F_LIM] != 0
    qc = flags[F_QC]
    pll = flags[F_PLL] != 0
    ns = x_idx.shape[1]
    if d:
        for r in range(G.shape[0]):
            for q in range(G.shape[1]):
                G[r, q] = 0.0
        for j in range(2 + ns):
            G[j, j] = 1.0
    v = y[nb + bus[k]]
    theta = y[bus[k]]
    vt, pe_s, s4, xv = x[x_idx[k, 0]], x[x_idx[k, 1]], x[x_idx[k, 2]], x[x_idx[k, 3]]
    pord, ip, iq, vl = x[x_idx[k, 4]], x[x_idx[k, 5]], x[x_idx[k, 6]], x[x_idx[k, 7]]
    sp = setp[b, k]
    dip = lim and (v < p[VDIP] or v > p[VUP])
    vp = v
    _copy(G, R_VP, C_V, d)
    if lim and not (v > V_FLOOR):
        vp = V_FLOOR
        _copy(G, R_VP, R_ZERO, d)
    # --- REGC_A output (states and terminal voltage only)
    iqout = iq
    ipout = ip
    _copy(G, R_IQOUT, C_IQ, d)
    _copy(G, R_IPOUT, C_IP, d)
    if lim:
        dv_hv = (v - p[VOLIM]) * p[KHV]
        hvg = 0.0
        _copy(G, R_HVG, R_ZERO, d)
        if dv_hv > 0:
            hvg = dv_hv
            _scale(G, R_HVG, p[KHV], C_V, d)
        iqout = iq - hvg
        _lin(G, R_IQOUT, 1.0, C_IQ, -1.0, R_HVG, d)
        if not (iqout > p[IOLIM]):
            iqout = p[IOLIM]
            _copy(G, R_IQOUT, R_ZERO, d)
        lvg, lvg_slope = _ramp(v, p[LVPNT0], p[LVPNT1], 1.0)
        ipout = ip * lvg
        _lin(G, R_IPOUT, lvg, C_IP, ip * lvg_slope, C_V, d)
    c, s = 1.0, 0.0
    if pll:
        e = theta - x[x_idx[k, 8]]
        c, s = np.cos(e), np.sin(e)
        _lin(G, R_E, 1.0, C_THETA, -1.0, C_TH, d)
    pe = v * (ipout * c - iqout * s)
    qe = v * (ipout * s + iqout * c)
    if d:
        for q in range(G.shape[1]):
            dip_q, diq_q, de = G[R_IPOUT, q], G[R_IQOUT, q], G[R_E, q]
            G[R_PE, q] = ((ipout * c - iqout * s) * G[C_V, q]
                          + v * (c * dip_q - s * diq_q) - qe * de)
            G[R_QE, q] = ((ipout * s + iqout * c) * G[C_V, q]
                          + v * (s * dip_q + c * diq_q) + pe * de)
    # --- REEC_A: reactive path
    qref = sp[S_QREF]
    _copy(G, R_QREF, R_ZERO, d)
    if qc == 1:
        qref = pe_s * sp[S_TAN]
        _scale(G, R_QREF, sp[S_TAN], C_PE, d)
    if lim:
        qref = _clip(G, R_QREF, qref, p[QMIN], R_ZERO, p[QMAX], R_ZERO, d)
    iq_lim_v = ip_lim_v = p[IMAX]
    _copy(G, R_IQLV, R_ZERO, d)
    _copy(G, R_IPLV, R_ZERO, d)
    if flags[F_VDL] != 0:
        iq_lim_v, slope = _interp(vt, vq_t, iq_t)
        _scale(G, R_IQLV, slope, C_VT, d)
        if not (iq_lim_v < p[IMAX]):
            iq_lim_v = p[IMAX]
            _copy(G, R_IQLV, R_ZERO, d)
        ip_lim_v, slope = _interp(vt, vp_t, ip_t)
        _scale(G, R_IPLV, slope, C_VT, d)
        if not (ip_lim_v < p[IMAX]):
            ip_lim_v = p[IMAX]
            _copy(G, R_IPLV, R_ZERO, d)
    verr = sp[S_VREF] - vt
    _scale(G, R_VERR, -1.0, C_VT, d)
    if p[KC] != 0.0:  # reactive droop (REPC_A VCmpFlag = 0 style) on the unit's own Q
        verr = verr - (qe - sp[S_QREF]) * p[KC]
        _lin(G, R_VERR, 1.0, R_VERR, -p[KC], R_QE, d)
    pord_lim = pord
    _copy(G, R_PORDL, C_PORD, d)
    if lim:
        pord_lim = _clip(G, R_PORDL, pord, p[PMIN], R_ZERO, p[PMAX], R_ZERO, d)
    ip_raw = pord_lim / vp
    _lin(G, R_IPRAW, 1.0 / vp, R_PORDL, -pord_lim / (vp * vp), R_VP, d)
    ipcmd = ip_raw
    _copy(G, R_IPCMD, R_IPRAW, d)
    iqmax = 0.0
    imax2 = p[IMAX] * p[IMAX]
    if flags[F_PPRIO] != 0:
        if lim:
            ipcmd = _clip(G, R_IPCMD, ip_raw, 0.0, R_ZERO, ip_lim_v, R_IPLV, d)
            _scale(G, R_IQMAX, -2.0 * ipcmd, R_IPCMD, d)  # of imax^2 - ipcmd^2
            iqmax = _sqrt_pos(G, R_IQMAX, imax2 - ipcmd * ipcmd, R_IQMAX, d)
    elif lim:
        iqmax = iq_lim_v
        _copy(G, R_IQMAX, R_IQLV, d)
    _scale(G, R_NIQMAX, -1.0, R_IQMAX, d)
    raw = 0.0
    if qc == 2:
        raw = verr * p[KVP] + xv
        _lin(G, R_RAW, p[KVP], R_VERR, 1.0, C_XV, d)
        qsel = raw
        _copy(G, R_QSEL, R_RAW, d)
        if lim:
            qsel = _clip(G, R_QSEL, raw, -iqmax, R_NIQMAX, iqmax, R_IQMAX, d)
    else:
        qsel = s4
        _copy(G, R_QSEL, C_S4, d)
    iqinj = 0.0
    _copy(G, R_IQINJ, R_ZERO, d)
    if dip:
        err0 = sp[S_VREF0] - vt
        db = 0.0
        _copy(G, R_DB, R_ZERO, d)
        if err0 > p[DBD2]:
            db = err0 - p[DBD2]
            _scale(G, R_DB, -1.0, C_VT, d)
        elif err0 < p[DBD1]:
            db = err0 - p[DBD1]
            _scale(G, R_DB, -1.0, C_VT, d)
        _scale(G, R_IQINJ, p[KQV], R_DB, d)
        iqinj = _clip(G, R_IQINJ, db * p[KQV], p[IQL1], R_ZERO, p[IQH1], R_ZERO, d)
    iqcmd = qsel + iqinj
    _lin(G, R_IQCMD, 1.0, R_QSEL, 1.0, R_IQINJ, d)
    if lim:
        iqcmd = _clip(G, R_IQCMD, iqcmd, -iqmax, R_NIQMAX, iqmax, R_IQMAX, d)
    if flags[F_PPRIO] == 0 and lim:
        _scale(G, R_IPMAX, -2.0 * iqcmd, R_IQCMD, d)  # of imax^2 - iqcmd^2
        ipmax = _sqrt_pos(G, R_IPMAX, imax2 - iqcmd * iqcmd, R_IPMAX, d)
        ipcmd = _clip(G, R_IPCMD, ip_raw, 0.0, R_ZERO, ipmax, R_IPMAX, d)
    # --- right-hand sides
    fv[0] = v - vt
    _lin(G, R_F + 0, 1.0, C_V, -1.0, C_VT, d)
    fv[1] = pe - pe_s
    _lin(G, R_F + 1, 1.0, R_PE, -1.0, C_PE, d)
    fv[2] = qref / vp - s4
    if d:
        for q in range(G.shape[1]):
            G[R_F + 2, q] = G[R_QREF, q] / vp - qref / (vp * vp) * G[R_VP, q] - G[C_S4, q]
    if qc == 2:
        rate = verr * p[KVI]
        _scale(G, R_F + 3, p[KVI], R_VERR, d)
        if lim and (((raw >= iqmax) and (rate > 0)) or ((raw <= -iqmax) and (rate < 0))):
            rate = 0.0  # conditional integration at the PI output limits
            _copy(G, R_F + 3, R_ZERO, d)
        fv[3] = rate
    else:
        fv[3] = -xv
        _scale(G, R_F + 3, -1.0, C_XV, d)
    rate = sp[S_PREF] - pord
    _scale(G, R_F + 4, -1.0, C_PORD, d)
    if lim and (((pord >= p[PMAX]) and (rate > 0)) or ((pord <= p[PMIN]) and (rate < 0))):
        rate = 0.0  # anti-windup on [p_min, p_max]
        _copy(G, R_F + 4, R_ZERO, d)
    fv[4] = rate
    ip_rate = ipcmd - ip
    _lin(G, R_F + 5, 1.0, R_IPCMD, -1.0, C_IP, d)
    iq_rate = iqcmd - iq
    _lin(G, R_F + 6, 1.0, R_IQCMD, -1.0, C_IQ, d)
    if lim:
        cap = p[TG] * p[RRPWR]
        if not (ip_rate < cap):
            ip_rate = cap
            _copy(G, R_F + 5, R_ZERO, d)
        if flags[F_LVPLSW] != 0:
            lvpl, slope = _ramp(vl, p[ZEROX], p[BRKPT], p[LVPL1])
            _scale(G, R_LVPL, slope, C_VL, d)
            if not (vl < p[BRKPT]):  # no limit above brkpt
                lvpl = 1e4
                _copy(G, R_LVPL, R_ZERO, d)
            if ip >= lvpl and ip_rate > 0:
                pull = lvpl - ip
                ip_rate = 0.0
                _copy(G, R_F + 5, R_ZERO, d)
                if pull < 0:
                    ip_rate = pull
                    _lin(G, R_F + 5, 1.0, R_LVPL, -1.0, C_IP, d)
        iq_rate = _clip(G, R_F + 6, iq_rate, p[TG] * p[IQRMIN], R_ZERO, p[TG] * p[IQRMAX],
                        R_ZERO, d)
    fv[5] = ip_rate
    fv[6] = iq_rate
    fv[7] = v - vl
    _lin(G, R_F + 7, 1.0, C_V, -1.0, C_VL, d)
    if pll:
        vq = v * s
        if d:
            for q in range(G.shape[1]):
                dvq = s * G[C_V, q] + v * c * G[R_E, q]
                G[R_F + 8, q] = p[KP_PLL] * dvq + G[C_W, q]
                G[R_F + 9, q] = p[KI_PLL] * dvq
        fv[8] = vq * p[KP_PLL] + x[x_idx[k, 9]]
        fv[9] = vq * p[KI_PLL]
    if dip:  # voltage-dip freeze of the REEC_A states with a lag (T > 0)
        if p[TIQ] > 0:
            fv[2] = 0.0
            _copy(G, R_F + 2, R_ZERO, d)
        if p[TPORD] > 0:
            fv[4] = 0.0
            _copy(G, R_F + 4, R_ZERO, d)
        if qc == 2:
            fv[3] = 0.0
            _copy(G, R_F + 3, R_ZERO, d)
    return pe, qe


@kernel
def gfl_residual(b, x, y, nb, x_idx, bus, prm, flags, setp, status, scale, vq_t, iq_t, vp_t,
                 ip_t, f, g):
    """The converters' ``f`` rows and their injections added to ``g`` (realisation ``b``)."""
    ns = x_idx.shape[1]
    G = np.empty((1, 1))
    fv = np.empty(ns)
    for k in range(bus.shape[0]):
        pe, qe = _device(b, k, x, y, nb, x_idx, bus, prm, flags, setp, vq_t, iq_t, vp_t,
                         ip_t, G, False, fv)
        for j in range(ns):
            f[x_idx[k, j]] = fv[j]
        st = status[b, k] * scale[k]
        g[bus[k]] += st * pe
        g[nb + bus[k]] += st * qe


@kernel
def gfl_jacobian(b, x, y, nb, x_idx, bus, prm, flags, setp, status, scale, vq_t, iq_t, vp_t,
                 ip_t, vals):
    """``vals`` entry-major (``e n + k``) at GFLModel.jacobian_positions."""
    n = bus.shape[0]
    ns = x_idx.shape[1]
    nv = 2 + ns
    G = np.empty((N_ROWS, nv))
    fv = np.empty(ns)
    for k in range(n):
        _device(b, k, x, y, nb, x_idx, bus, prm, flags, setp, vq_t, iq_t, vp_t, ip_t, G,
                True, fv)
        st = status[b, k] * scale[k]
        for r in range(ns + 2):
            row = R_F + r if r < ns else (R_PE if r == ns else R_QE)
            w = 1.0 if r < ns else st
            for q in range(nv):
                vals[(r * nv + q) * n + k] = w * G[row, q]


@njit
def _residual_batch(sel, X, Y, nb, x_idx, bus, prm, flags, setp, status, scale, vq_t, iq_t,
                    vp_t, ip_t, F, Gb):
    for i in range(sel.shape[0]):
        gfl_residual(sel[i], X[i], Y[i], nb, x_idx, bus, prm, flags, setp, status, scale,
                     vq_t, iq_t, vp_t, ip_t, F[i], Gb[i])


@njit
def _jacobian_batch(sel, X, Y, nb, x_idx, bus, prm, flags, setp, status, scale, vq_t, iq_t,
                    vp_t, ip_t, vals):
    for i in range(sel.shape[0]):
        gfl_jacobian(sel[i], X[i], Y[i], nb, x_idx, bus, prm, flags, setp, status, scale,
                     vq_t, iq_t, vp_t, ip_t, vals[i])


@njit
def _injection_batch(sel, X, Y, nb, x_idx, bus, prm, flags, setp, status, scale, vq_t, iq_t,
                     vp_t, ip_t, out):
    """``out[i, k] = (P, Q)`` of converter ``k`` in row ``i`` (pu system base)."""
    G = np.empty((1, 1))
    fv = np.empty(x_idx.shape[1])
    for i in range(sel.shape[0]):
        b = sel[i]
        for k in range(bus.shape[0]):
            pe, qe = _device(b, k, X[i], Y[i], nb, x_idx, bus, prm, flags, setp, vq_t, iq_t,
                             vp_t, ip_t, G, False, fv)
            st = status[b, k] * scale[k]
            out[i, k, 0] = st * pe
            out[i, k, 1] = st * qe


GFLModel.KERNELS = (gfl_residual, gfl_jacobian, _residual_batch, _jacobian_batch)
