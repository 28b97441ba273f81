"""GSC converter: the generalized swing law and its algebraic LC filter (docs/model.md).

Per device, on its own base (``S_n``, ``V_n``), states ``u = [l, delta]`` with ``l = ln e`` and
``eta = [rho, omega]``::

    l'     = rho
    delta' = Omega_b (omega - 1)
    M eta' = sigma - D [rho, omega - 1] - K [l - l_o, delta - delta_o]

``sigma = [q_o - q, p_o - p]`` (VSM family) or ``[s (p_o - p), q_o - q]`` (``dual``, with the
sign ``s = dual_sign``, +1 by default: docs/model.md, "The dual VSM sign"), with ``p + jq``
the power leaving the internal node ``e exp(j delta)`` through the series filter
``z_f = r_f + j x_f`` towards the terminal bus; the filter capacitor ``b_f`` sits at that bus.
``M, D, K`` are full 2x2 matrices per realisation and device; ``M`` may be singular.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.dae import Block, EvalContext, Layout
from simcore.jit import kernel, njit
from simcore.models.blocks import kernel_rows
from simcore.psd import M_PSD_RTOL, m_is_psd  # noqa: F401 (the model's test, re-exported)

STATES = ("l", "delta", "rho", "omega")


class ModelError(ValueError):
    """Invalid model parameters; the message names the parameter."""


@dataclass(frozen=True)
class GSCParams:
    """Control parameters, pu on the device base, one set per realisation and device."""

    M: np.ndarray  # (B, n, 2, 2) inertia, s
    D: np.ndarray  # (B, n, 2, 2) damping
    K: np.ndarray  # (B, n, 2, 2) stiffness, 1/s... (pu power per pu of u)
    dual: np.ndarray  # (B, n) bool: sigma ordered [p, q] instead of [q, p]
    dual_sign: np.ndarray | None = None  # (B, n) +-1: sign of p_o - p in a dual voltage row

    def __post_init__(self) -> None:
        if self.dual_sign is None:
            object.__setattr__(self, "dual_sign", np.ones(self.dual.shape))

    @staticmethod
    def broadcast(M, D, K, dual, B: int, n: int, dual_sign=1.0) -> GSCParams:
        def mat(name: str, value) -> np.ndarray:
            arr = np.asarray(value, dtype=float)
            try:
                out = np.broadcast_to(arr, (B, n, 2, 2)).copy()
            except ValueError:
                raise ModelError(
                    f"{name}: shape {arr.shape} does not broadcast to (B, n_gsc, 2, 2)"
                ) from None
            if not np.all(np.isfinite(out)):
                raise ModelError(f"{name}: entries must be finite")
            return out

        M_, D_, K_ = mat("M", M), mat("D", D), mat("K", K)
        if not np.all(m_is_psd(M_)):
            raise ModelError("M: must be positive semi-definite (symmetric part)")
        dual_ = np.broadcast_to(np.asarray(dual, dtype=bool), (B, n)).copy()
        sign = np.broadcast_to(np.asarray(dual_sign, dtype=float), (B, n)).copy()
        if not np.all(np.abs(sign) == 1.0):
            raise ModelError("dual_sign: entries must be +1 or -1")
        return GSCParams(M_, D_, K_, dual_, sign)

    def take(self, sel: np.ndarray) -> GSCParams:
        return GSCParams(self.M[sel], self.D[sel], self.K[sel], self.dual[sel],
                         self.dual_sign[sel])


@dataclass(frozen=True)
class GSCFilter:
    """Series ``r_f + j x_f`` and shunt ``b_f`` of every converter, pu on the device base."""

    r: np.ndarray  # (n,)
    x: np.ndarray  # (n,)
    b: np.ndarray  # (n,)
    # the fields the values came from, named in errors: (x, r, b)
    names: tuple[str, str, str] = ("lf_mH", "rf_ohm", "cf_uF")

    def __post_init__(self) -> None:
        x_name, r_name, b_name = self.names
        if not np.all(np.isfinite(self.x) & (self.x > 0)):
            raise ModelError(f"{x_name}: the filter inductance must be finite and > 0 (L_f = 0 "
                             "would fix the bus voltage, which a phasor model cannot represent)")
        if not np.all(np.isfinite(self.r) & (self.r >= 0)):
            raise ModelError(f"{r_name}: the filter resistance must be finite and >= 0")
        if not np.all(np.isfinite(self.b) & (self.b >= 0)):
            raise ModelError(f"{b_name}: the filter capacitance must be finite and >= 0")


class GSCModel:
    """All GSC converters of a system, vectorised over ``(B, n)``."""

    name = "gsc"

    def __init__(
        self,
        layout: Layout,
        bus_pos: np.ndarray,
        s_n_mva: np.ndarray,
        s_b_mva: float,
        omega_b: float,
        filt: GSCFilter,
        params: GSCParams,
        labels: list[str],
    ):
        self.layout = layout
        self.bus_pos = np.asarray(bus_pos, dtype=int)
        self.n = self.bus_pos.size
        self.scale = np.asarray(s_n_mva, dtype=float) / s_b_mva  # device -> system power
        self.omega_b = omega_b
        self.filt = filt
        self.params = params
        self.labels = labels
        self.status = np.ones(params.dual.shape)  # (B, n): 0 once tripped
        start = layout.add_states([f"{lab}.{s}" for lab in labels for s in STATES])
        self.x_idx = start + np.arange(4 * self.n).reshape(self.n, 4)  # (n, 4) global columns
        self.a = 1.0 / np.conj(filt.r + 1j * filt.x)  # 1 / conj(z_f)
        self.setpoints: dict[str, np.ndarray] = {}
        self._unique_bus_groups = _groups_with_unique_buses(self.bus_pos)
        self._buses_unique = len(self._unique_bus_groups) == 1
        self._packed: np.ndarray | None = None  # parameters are fixed for the model's life
        self._dev: np.ndarray | None = None  # kernel parameters (set-points: after init)
        self._pattern: dict | None = None  # static Jacobian positions
        self._bus_slice = _as_slice(self.bus_pos)  # basic indexing where the buses are a range

    # ---------------------------------------------------------------- initialisation
    def init(self, v: np.ndarray, theta: np.ndarray, s_gen_sys: np.ndarray) -> np.ndarray:
        """States and set-points from the power flow (bus ``v, theta``, generation ``(n,)``).

        Returns the initial states ``(n, 4)``; the point is an equilibrium for any ``M, D, K``."""
        vk, thk = v[self.bus_pos], theta[self.bus_pos]
        V = vk * np.exp(1j * thk)
        s_series = s_gen_sys / self.scale - 1j * self.filt.b * vk**2  # device base, at the bus
        i = np.conj(s_series / V)
        E = V + (self.filt.r + 1j * self.filt.x) * i
        s_int = E * np.conj(i)
        self.setpoints = {
            "l_o": np.log(np.abs(E)),
            "delta_o": np.angle(E),
            "p_o": s_int.real,
            "q_o": s_int.imag,
        }
        x0 = np.zeros((self.n, 4))
        x0[:, 0] = self.setpoints["l_o"]
        x0[:, 1] = self.setpoints["delta_o"]
        x0[:, 3] = 1.0
        self._dev = None
        return x0

    # ---------------------------------------------------------------- equations
    def _unpack(self, ctx: EvalContext):
        """``l, delta, v, theta``, each ``(b, n)`` (strided views of ``ctx``)."""
        xv = ctx.x[:, self.x_idx]
        return xv[..., 0], xv[..., 1], ctx.v[:, self.bus_pos], ctx.theta[:, self.bus_pos]

    def internal_power(self, ctx: EvalContext) -> np.ndarray:
        """``p + jq`` at the internal node, ``(b, n)`` pu device base (zero once tripped)."""
        l, delta, v, theta = self._unpack(ctx)
        EcV = np.exp(l + 1j * delta) * np.conj(v * np.exp(1j * theta))
        return self.a * (np.exp(2 * l) - EcV) * self.status[ctx.sel]

    def packed_coefficients(self) -> np.ndarray:
        """``(B, n, 10)``: D11, D12, D21, D22, K11, K12, K21, K22, dual, dual_sign (built
        once; the kernels' ``coef``)."""
        if self._packed is None:
            prm = self.params
            self._packed = np.ascontiguousarray(np.concatenate(
                [prm.D.reshape(*prm.D.shape[:2], 4), prm.K.reshape(*prm.K.shape[:2], 4),
                 prm.dual[..., None].astype(float), prm.dual_sign[..., None]], axis=-1))
        return self._packed

    def kernel_params(self) -> tuple:
        """The arguments :func:`gsc_residual` and :func:`gsc_jacobian` take after ``b, x,
        y``: ``(n_bus, x_idx, dev, coef, status, omega_b)``; ``status`` is the model's own
        array (a trip shows at once)."""
        if self._dev is None:
            sp = self.setpoints
            self._dev = np.ascontiguousarray(np.stack(
                [self.bus_pos.astype(float), self.scale, self.a.real, self.a.imag, self.filt.b,
                 sp["l_o"], sp["delta_o"], sp["p_o"], sp["q_o"]], axis=1))
            self._x_idx = np.ascontiguousarray(self.x_idx, dtype=np.int64)
        return (self.layout.n_bus, self._x_idx, self._dev, self.packed_coefficients(),
                self.status, float(self.omega_b))

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns ``(22 n,)`` of the values :func:`gsc_jacobian` writes."""
        pat = self._jacobian_pattern()
        return pat["rows"], pat["cols"]

    def residual(self, ctx: EvalContext) -> None:
        _residual_batch(kernel_rows(ctx.sel), ctx.x, ctx.y, *self.kernel_params(), ctx.f, ctx.g)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        b, n = ctx.x.shape[0], self.n
        vals = np.empty((b, 22 * n))
        _jacobian_batch(kernel_rows(ctx.sel), ctx.x, ctx.y, *self.kernel_params(), vals)
        pattern = self._jacobian_pattern()
        main = 18 * n
        out = [Block(pattern["rows"][:main], pattern["cols"][:main], vals[:, :main],
                     pattern["flat"][:main])]
        bus = vals[:, main:].reshape(b, n, 4)
        for grp in pattern["groups"]:  # bus v/theta entries: a block must not repeat a position
            v = bus if self._buses_unique else bus[:, grp["devices"]]
            out.append(Block(grp["rows"], grp["cols"], v.reshape(b, -1), grp["flat"]))
        return out

    def _jacobian_pattern(self) -> dict:
        """Static positions of the Jacobian entries (built once), in the order of
        :func:`gsc_jacobian`: per device 14 ``f`` entries (``l, delta`` rows; ``rho, omega``
        rows x ``l, delta, v, theta``; ``rho, omega`` rows x ``rho, omega``) and 4 bus entries in
        ``l, delta``; then per device the 4 bus entries in ``v, theta``. ``groups`` splits the
        latter into groups of distinct buses (a block must not repeat a position)."""
        if self._pattern is not None:
            return self._pattern
        lay = self.layout
        n_all = lay.n
        cx = self.x_idx
        vc, tc = lay.v_col(self.bus_pos), lay.theta_col(self.bus_pos)
        pr, qr = lay.p_row(self.bus_pos), lay.q_row(self.bus_pos)
        rows, cols = [], []
        for i in range(self.n):
            four = [cx[i, 0], cx[i, 1], vc[i], tc[i]]  # l, delta, v, theta
            rows += [cx[i, 0], cx[i, 1]] + [cx[i, 2]] * 4 + [cx[i, 3]] * 4
            cols += [cx[i, 2], cx[i, 3], *four, *four]
            rows += [cx[i, 2]] * 2 + [cx[i, 3]] * 2  # rho, omega rows x rho, omega columns
            cols += [cx[i, 2], cx[i, 3]] * 2
            rows += [pr[i], qr[i], pr[i], qr[i]]
            cols += [cx[i, 0], cx[i, 0], cx[i, 1], cx[i, 1]]
        for i in range(self.n):
            rows += [pr[i], qr[i], pr[i], qr[i]]
            cols += [vc[i], vc[i], tc[i], tc[i]]
        rows_a, cols_a = np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)
        groups = []
        for devices in self._unique_bus_groups:
            g_rows = np.stack([pr[devices], qr[devices], pr[devices], qr[devices]], -1).ravel()
            g_cols = np.stack([vc[devices], vc[devices], tc[devices], tc[devices]], -1).ravel()
            groups.append({"devices": devices, "rows": g_rows, "cols": g_cols,
                           "flat": g_rows * n_all + g_cols})
        self._pattern = {"rows": rows_a, "cols": cols_a, "flat": rows_a * n_all + cols_a,
                         "groups": groups}
        return self._pattern

    def mass_blocks(self, B: int) -> list[Block]:
        """Mass-matrix entries: 1 on the ``l, delta`` rows, ``M`` on the ``rho, omega`` rows."""
        ones = np.ones((B, self.n))
        blocks = [
            Block(self.x_idx[:, 0], self.x_idx[:, 0], ones),
            Block(self.x_idx[:, 1], self.x_idx[:, 1], ones),
        ]
        for i in range(2):
            for j in range(2):
                blocks.append(
                    Block(self.x_idx[:, 2 + i], self.x_idx[:, 2 + j], self.params.M[:, :, i, j])
                )
        return blocks

    def kinematic_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``l' = rho`` and ``delta' = Omega_b omega + const``: (rows, drivers, coefficients)."""
        rows = np.concatenate([self.x_idx[:, 0], self.x_idx[:, 1]])
        drivers = np.concatenate([self.x_idx[:, 2], self.x_idx[:, 3]])
        coef = np.concatenate([np.ones(self.n), np.full(self.n, self.omega_b)])
        return rows, drivers, coef

    def angle_stiff(self) -> np.ndarray:
        """``(B,)``: True where some converter has angle stiffness (``K12`` or ``K22`` != 0)."""
        K = self.params.K
        on = self.status > 0
        return np.any(((K[:, :, 0, 1] != 0) | (K[:, :, 1, 1] != 0)) & on, axis=1)

    def angle_columns(self) -> np.ndarray:
        return self.x_idx[:, 1]


# ---------------------------------------------------------------------------- kernels
# The equations, once, for one realisation ``b``: ``x (nx,)`` and ``y (ny,)`` its variables
# (``y = [theta, v, ...]``), ``f (nx,)`` and ``g (ny,)`` its residuals. Parameters
# (GSCModel.kernel_params): ``x_idx (n, 4)`` the state columns l, delta, rho, omega; ``dev (n, 9)``
# bus position, device-to-system scale, Re and Im of a = 1/conj(z_f), b_f, l_o, delta_o, p_o,
# q_o; ``coef (B, n, 10)`` D11 D12 D21 D22 K11 K12 K21 K22 dual dual_sign; ``status (B, n)``.


@kernel
def gsc_residual(b, x, y, nb, x_idx, dev, coef, status, omega_b, f, g):
    """Writes the converters' ``f`` rows and adds their injections to the bus balances."""
    for k in range(dev.shape[0]):
        bus = int(dev[k, 0])
        scale, ar, ai, bf = dev[k, 1], dev[k, 2], dev[k, 3], dev[k, 4]
        l_o, d_o, p_o, q_o = dev[k, 5], dev[k, 6], dev[k, 7], dev[k, 8]
        il, idl, ir, iw = x_idx[k, 0], x_idx[k, 1], x_idx[k, 2], x_idx[k, 3]
        l, delta, rho, omega = x[il], x[idl], x[ir], x[iw]
        theta = y[bus]
        v = y[nb + bus]
        # p + jq at the internal node, P + jQ into the bus (device base), E conj(V) = X + j Yv
        e = np.exp(l)
        phi = delta - theta
        ev = e * v
        X = ev * np.cos(phi)
        Yv = ev * np.sin(phi)
        d_int = e * e - X
        v2 = v * v
        d_bus = X - v2
        p_int = ar * d_int + ai * Yv
        q_int = ai * d_int - ar * Yv
        p_bus = ar * d_bus + ai * Yv
        q_bus = ai * d_bus - ar * Yv + bf * v2
        st = status[b, k]
        c = coef[b, k]
        dp = (p_o - p_int) * st
        dq = (q_o - q_int) * st
        w = omega - 1.0
        dual = c[8]
        sig1 = dq + dual * (c[9] * dp - dq)
        sig2 = dp + dual * (dq - dp)
        dl = l - l_o
        dd = delta - d_o
        f[il] = rho
        f[idl] = omega_b * w
        f[ir] = sig1 - c[0] * rho - c[1] * w - c[4] * dl - c[5] * dd
        f[iw] = sig2 - c[2] * rho - c[3] * w - c[6] * dl - c[7] * dd
        ws = st * scale
        g[bus] += p_bus * ws
        g[nb + bus] += q_bus * ws


@kernel
def gsc_jacobian(b, x, y, nb, x_idx, dev, coef, status, omega_b, vals):
    """The Jacobian entries ``vals (22 n,)`` at GSCModel.jacobian_positions."""
    n = dev.shape[0]
    for k in range(n):
        bus = int(dev[k, 0])
        scale, bf = dev[k, 1], dev[k, 4]
        a = dev[k, 2] + 1j * dev[k, 3]
        l, delta = x[x_idx[k, 0]], x[x_idx[k, 1]]
        theta = y[bus]
        v = y[nb + bus]
        EcV = np.exp(l) * v * np.exp(1j * (delta - theta))
        cEcV = np.conj(EcV)
        e2 = np.exp(2 * l)
        st = status[b, k]
        c = coef[b, k]
        ws = st * scale
        # d s_int, d s_bus / d (l, delta, v, theta), device base
        inv_v = 1.0 / v
        ds_int = (a * (2 * e2 - EcV), -1j * a * EcV, -a * EcV * inv_v, 1j * a * EcV)
        ds_bus = (a * cEcV, -1j * a * cEcV, a * cEcV * inv_v - 2 * a * v + 2j * bf * v,
                  1j * a * cEcV)
        dual = c[8] != 0
        sgn = c[9]
        m0 = 18 * k
        vals[m0] = 1.0
        vals[m0 + 1] = omega_b
        # sigma_1, sigma_2 rows: -dq, -dp (VSM) or -s dp, -dq (dual, s = dual_sign)
        for m in range(4):
            re = -ds_int[m].real * st
            im = -ds_int[m].imag * st
            vals[m0 + 2 + m] = sgn * re if dual else im
            vals[m0 + 6 + m] = im if dual else re
        vals[m0 + 2] -= c[4]
        vals[m0 + 3] -= c[5]
        vals[m0 + 6] -= c[6]
        vals[m0 + 7] -= c[7]
        for m in range(4):
            vals[m0 + 10 + m] = -c[m]
        vals[m0 + 14] = ds_bus[0].real * ws
        vals[m0 + 15] = ds_bus[0].imag * ws
        vals[m0 + 16] = ds_bus[1].real * ws
        vals[m0 + 17] = ds_bus[1].imag * ws
        b0 = 18 * n + 4 * k
        vals[b0] = ds_bus[2].real * ws
        vals[b0 + 1] = ds_bus[2].imag * ws
        vals[b0 + 2] = ds_bus[3].real * ws
        vals[b0 + 3] = ds_bus[3].imag * ws


@njit
def _residual_batch(sel, X, Y, nb, x_idx, dev, coef, status, omega_b, F, G):
    for i in range(sel.shape[0]):
        gsc_residual(sel[i], X[i], Y[i], nb, x_idx, dev, coef, status, omega_b, F[i], G[i])


@njit
def _jacobian_batch(sel, X, Y, nb, x_idx, dev, coef, status, omega_b, vals):
    for i in range(sel.shape[0]):
        gsc_jacobian(sel[i], X[i], Y[i], nb, x_idx, dev, coef, status, omega_b, vals[i])


def _groups_with_unique_buses(bus_pos: np.ndarray) -> list[np.ndarray]:
    """Split device positions into groups in which no bus repeats: the k-th device at a bus
    goes to group k (what first-fit gives), in O(n)."""
    seen: dict[int, int] = {}
    groups: list[list[int]] = []
    for k, bus in enumerate(bus_pos.tolist()):
        g = seen.get(bus, 0)
        seen[bus] = g + 1
        if g == len(groups):
            groups.append([])
        groups[g].append(k)
    return [np.array(g, dtype=np.int64) for g in groups]


def _as_slice(pos: np.ndarray) -> slice | None:
    """``pos`` as an equivalent slice when it is a range of step 1, else None."""
    if pos.size and np.array_equal(pos, np.arange(pos[0], pos[0] + pos.size)):
        return slice(int(pos[0]), int(pos[0]) + pos.size)
    return None
