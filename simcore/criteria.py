"""The paper's stability criteria, each recorded per realisation, plus our operating limits.

1. ``cf_settled``: over the last ``window_s`` of the run every in-service converter's internal
   complex frequency stays within ``eps`` of its final value: ``|rho - rho_f| <= eps.real`` and
   ``|omega - omega_f| <= eps.imag`` (paper: ``eps = 1e-10 (1 + j)``);
2. ``eig_stable``: ``max Re(lambda) < 0`` at the operating point;
3. ``eig_fast_ok``: every mode slower than ``T_min``: ``-Re(lambda) < 1/T_min`` and
   ``|Im(lambda)| < 2 pi / T_min`` (paper: ``T_min = 0.01 s``);
4. ``limits_ok`` (our addition, recorded apart): settled frequency within ``freq_band`` of 1 pu
   and final bus voltages within ``v_range``;
and ``sim_ok``: no numerical failure. ``paper_stable = cf_settled & eig_stable & eig_fast_ok &
sim_ok``; ``stable`` also requires ``limits_ok`` when ``check_limits`` is on (default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CRITERIA = ("cf_settled", "eig_stable", "eig_fast_ok", "sim_ok", "limits_ok")


@dataclass(frozen=True)
class CriteriaOptions:
    eps: complex = 1e-10 + 1e-10j
    window_s: float = 1.0
    t_min: float = 0.01
    check_limits: bool = True
    freq_band: float = 0.1  # pu
    v_range: tuple[float, float] = (0.5, 1.5)  # pu

    def __post_init__(self) -> None:
        if not (self.eps.real > 0 and self.eps.imag > 0):
            raise ValueError(f"eps: real and imaginary parts must be > 0, got {self.eps}")
        if not self.window_s > 0:
            raise ValueError(f"window_s: must be > 0, got {self.window_s}")
        if not self.t_min > 0:
            raise ValueError(f"t_min: must be > 0, got {self.t_min}")
        if not self.freq_band > 0:
            raise ValueError(f"freq_band: must be > 0, got {self.freq_band}")
        if not 0 <= self.v_range[0] < self.v_range[1]:
            raise ValueError(f"v_range: expected 0 <= low < high, got {self.v_range}")


class SettlingWindow:
    """Integrator observer keeping converter ``rho, omega`` over ``[t_end - window, t_end]``."""

    def __init__(self, rho_cols: np.ndarray, omega_cols: np.ndarray, t_start: float):
        self.rho_cols, self.omega_cols, self.t_start = rho_cols, omega_cols, t_start
        self.rho: list[np.ndarray] = []
        self.omega: list[np.ndarray] = []

    def start(self, t, z, offset) -> None:
        self.rho, self.omega = [], []
        self._shape = (z.shape[0], self.rho_cols.size)
        if t >= self.t_start:
            self._keep(z)

    def _keep(self, z) -> None:
        self.rho.append(z[:, self.rho_cols].copy())
        self.omega.append(z[:, self.omega_cols].copy())

    def step(self, t0, t1, z0, z1, offset, alive) -> None:
        if t1 >= self.t_start - 1e-12:
            self._keep(z1)

    def deviations(self) -> tuple[np.ndarray, np.ndarray]:
        """Largest ``|rho - rho_f|`` and ``|omega - omega_f|`` in the window, ``(B, n)``;
        infinite where the run never reached the window (every realisation failed before)."""
        if not self.rho:
            return np.full(self._shape, np.inf), np.full(self._shape, np.inf)
        rho, omega = np.stack(self.rho, 1), np.stack(self.omega, 1)
        return (np.max(np.abs(rho - rho[:, -1:]), axis=1),
                np.max(np.abs(omega - omega[:, -1:]), axis=1))


@dataclass(frozen=True)
class Verdict:
    """Per-realisation criteria ``(B,)`` and the overall verdict."""

    cf_settled: np.ndarray
    eig_stable: np.ndarray
    eig_fast_ok: np.ndarray
    sim_ok: np.ndarray
    limits_ok: np.ndarray
    paper_stable: np.ndarray
    stable: np.ndarray
    failure_reason: np.ndarray  # (B,) str: the numeric failure, else the first failed criterion

    def row(self, b: int) -> dict:
        crit = {name: bool(getattr(self, name)[b]) for name in CRITERIA}
        return {"criteria": crit, "stable": bool(self.stable[b]),
                "paper_stable": bool(self.paper_stable[b]),
                "failure_reason": str(self.failure_reason[b])}


def eigen_criteria(eigenvalues: np.ndarray, t_min: float) -> tuple[np.ndarray, np.ndarray]:
    """``(eig_stable, eig_fast_ok)`` from ``(B, n_modes)`` eigenvalues (NaN = padding)."""
    lam = eigenvalues
    valid = ~np.isnan(lam)
    re = np.where(valid, lam.real, -np.inf)
    stable = np.all(re < 0, axis=1)
    fast = (-lam.real >= 1.0 / t_min) | (np.abs(lam.imag) >= 2 * np.pi / t_min)
    return stable, ~np.any(fast & valid, axis=1)


def judge(
    opt: CriteriaOptions,
    rho_dev: np.ndarray,
    omega_dev: np.ndarray,
    in_service: np.ndarray,
    eigenvalues: np.ndarray,
    failed: np.ndarray,
    fail_reason: np.ndarray,
    omega_final: np.ndarray,
    v_final: np.ndarray,
    simulated: np.ndarray | None = None,
) -> Verdict:
    """Combine the criteria. ``rho_dev, omega_dev, in_service, omega_final`` are ``(B, n_gsc)``,
    ``v_final`` ``(B, n_bus)``, ``failed``/``fail_reason``/``simulated`` ``(B,)``. Where the time
    domain was not simulated (eigen screening) its criteria are False and the reason comes from
    the eigenvalues alone."""
    simulated = np.ones(failed.shape, dtype=bool) if simulated is None else simulated
    ok_dev = (rho_dev <= opt.eps.real) & (omega_dev <= opt.eps.imag)
    cf = np.all(ok_dev | ~in_service, axis=1) & ~failed & simulated
    eig_stable, eig_fast = eigen_criteria(eigenvalues, opt.t_min)
    sim_ok = ~failed
    with np.errstate(invalid="ignore"):
        f_ok = np.all((np.abs(omega_final - 1.0) <= opt.freq_band) | ~in_service, axis=1)
        v_ok = np.all((v_final >= opt.v_range[0]) & (v_final <= opt.v_range[1]), axis=1)
    limits = f_ok & v_ok & sim_ok & simulated
    paper = cf & eig_stable & eig_fast & sim_ok
    stable = paper & (limits if opt.check_limits else True)
    reason = np.full(failed.shape, "", dtype=object)
    for name, ok in (("limits", limits | ~simulated if opt.check_limits else True),
                     ("eig_fast", eig_fast), ("cf_not_settled", cf | ~simulated),
                     ("eig_unstable", eig_stable)):
        reason = np.where(~np.asarray(ok), name, reason)
    reason = np.where(failed, fail_reason, reason)
    return Verdict(cf, eig_stable, eig_fast, sim_ok, limits, paper, stable, reason)
