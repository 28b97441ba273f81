"""Complex frequency ``eta = rho + j omega`` of bus voltages from a trajectory.

For ``v exp(j theta)`` in the frame rotating at ``Omega_b``: ``rho = d(ln v)/dt`` (1/s) and
``omega = 1 + theta'/Omega_b`` (pu). Consistently with the trapezoidal rule, the derivative over
a step is the one the method implies, ``(u_{n+1} - u_n) / h`` (the mean of the two end-point
derivatives); it is attributed to the step's mid-point, so ``rho`` and ``omega`` are interval
values, second-order accurate. Zero-width intervals (the jump at an event) carry no value.
"""

from __future__ import annotations

import numpy as np


def interval_complex_frequency(
    t: np.ndarray, v: np.ndarray, theta: np.ndarray, omega_b: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(h, rho, omega)`` per interval: ``h (T-1,)``, ``rho, omega (B, T-1, k)``.

    ``v``, ``theta`` are ``(B, T, k)`` (pu, unwrapped rad); intervals with ``h = 0`` give NaN."""
    h = np.diff(t)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(h > 0, 1.0 / np.where(h > 0, h, 1.0), np.nan)[None, :, None]
        rho = np.diff(np.log(v), axis=1) * inv
        omega = 1.0 + np.diff(theta, axis=1) * inv / omega_b
    return h, rho, omega


def interval_to_nodes(values: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Node values ``(B, T, k)`` from interval values: the mean of the adjacent intervals
    (one side only at the ends and next to an event)."""
    B, n_int, k = values.shape
    out = np.full((B, n_int + 1, k), np.nan)
    left = np.concatenate([np.full((B, 1, k), np.nan), values], axis=1)
    right = np.concatenate([values, np.full((B, 1, k), np.nan)], axis=1)
    both = np.stack([left, right])
    with np.errstate(invalid="ignore"):
        out = np.nanmean(np.where(np.isfinite(both), both, np.nan), axis=0)
    return out
