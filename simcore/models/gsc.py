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

STATES = ("l", "delta", "rho", "omega")


class ModelError(ValueError):
    """Invalid model parameters; the message names the parameter."""


M_PSD_RTOL = 1e-12
"""Relative tolerance of the positive-semidefinite test of ``M`` (:func:`m_is_psd`)."""


def m_is_psd(M) -> np.ndarray:
    """Where ``M`` (shape ``(..., 2, 2)``) has a positive semi-definite symmetric part.

    The one test of ``M`` (the model, the campaign spec and the chunk runner all call it):
    only ``x^T M x`` matters, so a skew part is allowed. The symmetric part's smallest
    eigenvalue may be as low as ``-M_PSD_RTOL * max(1, max_ij |M_ij|)``, the largest entry
    *of that one matrix* (one converter of one realisation): rounding of a semi-definite
    matrix, not a negative inertia. (Before this function, the spec took the same scale,
    the chunk runner the largest entry of the realisation's converters and the model that of
    the whole batch; on matrices with entries of order 1 to 100 the three agree except for
    eigenvalues within about 1e-10 of zero, which no shipped preset or test draws.)
    The symmetric part is formed as ``0.5 M + 0.5 M^T`` (the same numbers as ``0.5 (M + M^T)``,
    without its overflow for entries near the largest float: there the old form made the
    eigenvalues NaN, which the spec and the model passed and the chunk runner marked invalid;
    now all three pass such a matrix where it is semi-definite, as ``[[1e308] * 2] * 2`` is).
    A NaN eigenvalue (non-finite input) counts as not semi-definite.
    Returns a bool array of shape ``M.shape[:-2]``.
    """
    M = np.asarray(M, dtype=float)
    sym = 0.5 * M + 0.5 * np.swapaxes(M, -1, -2)
    tol = M_PSD_RTOL * np.maximum(1.0, np.abs(M).max(axis=(-2, -1)))
    return np.linalg.eigvalsh(sym).min(axis=-1) >= -tol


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

    def __post_init__(self) -> None:
        if not np.all(np.isfinite(self.x) & (self.x > 0)):
            raise ModelError("lf_mH: the filter inductance must be finite and > 0 (L_f = 0 "
                             "would fix the bus voltage, which a phasor model cannot represent)")
        if not np.all(np.isfinite(self.r) & (self.r >= 0)):
            raise ModelError("rf_ohm: the filter resistance must be finite and >= 0")
        if not np.all(np.isfinite(self.b) & (self.b >= 0)):
            raise ModelError("cf_uF: the filter capacitance must be finite and >= 0")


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
        self._terms: tuple | None = None  # the D, K terms that are non-zero somewhere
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
        return x0

    # ---------------------------------------------------------------- equations
    def _unpack(self, ctx: EvalContext, copy: bool = False):
        """``l, delta, rho, omega, v, theta``, each ``(b, n)``; the states are strided views of
        ``ctx.x`` unless ``copy`` (contiguous arrays: faster arithmetic on large batches)."""
        s0 = self.x_idx[0, 0]
        xv = ctx.x[:, s0 : s0 + 4 * self.n].reshape(-1, self.n, 4)  # a view: states are contiguous
        v = ctx.v[:, self.bus_pos]
        theta = ctx.theta[:, self.bus_pos]
        if copy:
            return (*(xv[..., k].copy() for k in range(4)), v, theta)
        return xv[..., 0], xv[..., 1], xv[..., 2], xv[..., 3], v, theta

    def _powers(self, l, delta, v, theta):
        E = np.exp(l + 1j * delta)
        V = v * np.exp(1j * theta)
        EcV = E * np.conj(V)
        s_int = self.a * (np.exp(2 * l) - EcV)  # p + jq at the internal node, device base
        s_bus = self.a * (np.conj(EcV) - v**2) + 1j * self.filt.b * v**2  # into the bus
        return E, V, EcV, s_int, s_bus

    def _powers_real(self, l, delta, v, theta):
        """``p, q`` at the internal node and ``P, Q`` into the bus (device base), in real
        arithmetic: the same formulas as :meth:`_powers`, with ``a = 1/conj(z_f) = ar + j ai``."""
        e = np.exp(l)
        phi = delta - theta
        ev = e * v
        X, Yv = ev * np.cos(phi), ev * np.sin(phi)  # E conj(V) = X + j Yv
        ar, ai = self.a.real, self.a.imag
        d_int = e * e - X
        v2 = v * v
        d_bus = X - v2
        aiY, arY = ai * Yv, ar * Yv
        p_int = ar * d_int + aiY
        q_int = ai * d_int - arY
        p_bus = ar * d_bus + aiY
        q_bus = ai * d_bus - arY + self.filt.b * v2
        return p_int, q_int, p_bus, q_bus

    def internal_power(self, ctx: EvalContext) -> np.ndarray:
        """``p + jq`` at the internal node, ``(b, n)`` pu device base (zero once tripped)."""
        l, delta, _, _, v, theta = self._unpack(ctx)
        return self._powers(l, delta, v, theta)[3] * self.status[ctx.sel]

    def packed_coefficients(self, last: bool = False) -> np.ndarray:
        """``(10, B, n)`` D11, D12, D21, D22, K11, K12, K21, K22, dual, dual_sign (built
        once); with ``last`` the same as ``(B, n, 10)``."""
        if self._packed is None:
            prm = self.params
            packed = np.concatenate(
                [prm.D.reshape(*prm.D.shape[:2], 4), prm.K.reshape(*prm.K.shape[:2], 4),
                 prm.dual[..., None].astype(float), prm.dual_sign[..., None]], axis=-1)
            self._packed = np.ascontiguousarray(np.moveaxis(packed, -1, 0))
            self._packed_last = packed
        return self._packed_last if last else self._packed

    def _coefficients(self, ctx: EvalContext) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`packed_coefficients` of ``ctx.sel``, ``(10, b, n)``; and ``status (b, n)``."""
        if ctx.full:
            return self.packed_coefficients(), self.status
        # a first-axis gather (cheap), returned as a (10, b, n) view
        return (self.packed_coefficients(last=True)[ctx.sel].transpose(2, 0, 1),
                self.status[ctx.sel])

    def _control_terms(self) -> tuple[tuple[tuple[int, int], ...], ...]:
        """Per row of ``sigma - D [rho, w] - K [dl, dd]``: the (coefficient, variable) pairs
        whose coefficient is non-zero in some realisation (variables 0..3 = rho, w, dl, dd).
        A coefficient that is zero everywhere contributes an exact zero and is skipped."""
        if self._terms is None:
            c = self.packed_coefficients()
            rows = (((0, 0), (1, 1), (4, 2), (5, 3)), ((2, 0), (3, 1), (6, 2), (7, 3)))
            self._terms = tuple(tuple((k, var) for k, var in row if np.any(c[k] != 0))
                                for row in rows)
        return self._terms

    def residual(self, ctx: EvalContext) -> None:
        c, status = self._coefficients(ctx)
        dual = c[8]
        l, delta, rho, omega, v, theta = self._unpack(ctx, copy=True)
        p_int, q_int, p_bus, q_bus = self._powers_real(l, delta, v, theta)
        sp = self.setpoints
        dp = (sp["p_o"] - p_int) * status
        dq = (sp["q_o"] - q_int) * status
        w = omega - 1.0
        variables = (rho, w, l - sp["l_o"], delta - sp["delta_o"])
        s0 = self.x_idx[0, 0]
        fv = ctx.f[:, s0 : s0 + 4 * self.n].reshape(-1, self.n, 4)
        fv[..., 0] = rho
        fv[..., 1] = self.omega_b * w
        sigma = (dq + dual * (c[9] * dp - dq), dp + dual * (dq - dp))
        for i, terms in enumerate(self._control_terms()):
            acc = sigma[i]
            for k, j in terms:
                acc = acc - c[k] * variables[j]
            fv[..., 2 + i] = acc
        w_bus = status * self.scale
        ctx.add_bus_power_real(self.bus_pos, p_bus * w_bus, q_bus * w_bus, self._buses_unique,
                               self._bus_slice)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        c = self.packed_coefficients(last=True)
        c, status = (c, self.status) if ctx.full else (c[ctx.sel], self.status[ctx.sel])
        dual = c[..., 8:9] != 0
        sign = c[..., 9:10]
        b = ctx.x.shape[0]
        l, delta, _, _, v, theta = self._unpack(ctx)
        EcV = np.exp(l + 1j * delta) * np.conj(v * np.exp(1j * theta))  # as in _powers
        k = self._jacobian_constants()
        e2 = np.exp(2 * l)
        cEcV = np.conj(EcV)
        # d s_int / d (l, delta, v, theta), device base
        ds_int = np.stack([self.a * (2 * e2 - EcV), k["-ja"] * EcV, k["-a"] * EcV / v,
                           k["ja"] * EcV], -1)
        ds_bus = np.stack([self.a * cEcV, k["-ja"] * cEcV,
                           self.a * cEcV / v - k["2a"] * v + k["2jb"] * v, k["ja"] * cEcV], -1
                          ) * (status * self.scale)[..., None]
        # per device, in the order of _jacobian_pattern
        main = np.empty((b, self.n, 18))
        main[..., 0] = 1.0
        main[..., 1] = self.omega_b
        # sigma_1, sigma_2 derivatives: -dq, -dp (VSM) or -s dp, -dq (dual, s = dual_sign)
        re, im = -ds_int.real, -ds_int.imag
        main[..., 2:6] = np.where(dual, sign * re, im) * status[..., None]
        main[..., 6:10] = np.where(dual, im, re) * status[..., None]
        main[..., 2:4] -= c[..., 4:6]  # K11, K12
        main[..., 6:8] -= c[..., 6:8]  # K21, K22
        np.negative(c[..., 0:4], out=main[..., 10:14])  # D11, D12, D21, D22
        bus = ds_bus.view(np.float64)  # (b, n, 8): re, im of each derivative
        main[..., 14:18] = bus[..., :4]
        pattern = self._jacobian_pattern()
        out = [Block(pattern["rows"], pattern["cols"], main.reshape(b, -1), pattern["flat"])]
        for grp in pattern["groups"]:  # bus v/theta entries: a block must not repeat a position
            vals = bus[:, :, 4:] if self._buses_unique else bus[:, grp["devices"], 4:]
            out.append(Block(grp["rows"], grp["cols"], vals.reshape(b, -1), grp["flat"]))
        return out

    def _jacobian_constants(self) -> dict[str, np.ndarray]:
        """Per-device complex factors of the Jacobian, ``(n,)`` (computed once)."""
        if not hasattr(self, "_jac_k"):
            a = self.a
            self._jac_k = {"-ja": -1j * a, "-a": -a, "ja": 1j * a, "2a": 2 * a,
                           "2jb": 2j * self.filt.b}
        return self._jac_k

    def _jacobian_pattern(self) -> dict:
        """Static positions of the Jacobian entries (built once): per device 14 ``f`` entries
        (``l, delta`` rows; ``rho, omega`` rows x ``l, delta, v, theta``; ``rho, omega`` rows x
        ``rho, omega``) and 4 bus entries in ``l, delta``, then per group of distinct buses the
        4 bus entries in ``v, theta``."""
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
        rows_a, cols_a = np.array(rows), np.array(cols)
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


def _groups_with_unique_buses(bus_pos: np.ndarray) -> list[np.ndarray]:
    """Split device positions into groups in which no bus repeats."""
    groups: list[list[int]] = []
    for k, bus in enumerate(bus_pos):
        for group in groups:
            if all(bus_pos[j] != bus for j in group):
                group.append(k)
                break
        else:
            groups.append([k])
    return [np.array(g) for g in groups]


def _as_slice(pos: np.ndarray) -> slice | None:
    """``pos`` as an equivalent slice when it is a range of step 1, else None."""
    if pos.size and np.array_equal(pos, np.arange(pos[0], pos[0] + pos.size)):
        return slice(int(pos[0]), int(pos[0]) + pos.size)
    return None
