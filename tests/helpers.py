"""Shared test helpers: analytic Jacobians against central finite differences."""

from __future__ import annotations

import numpy as np

from simcore.build import FilterSpec, GSCSpec
from simcore.system import DynamicSystem

FD_STEP = 1e-6  # relative step, scaled by max(1, |z|)


def random_gsc_spec(
    rng: np.random.Generator,
    B: int,
    n: int = 3,
    singular_M: bool = False,
    dual: bool | None = None,
    filter: FilterSpec | None = None,
) -> GSCSpec:
    """Random full ``M`` (PSD, ``A A^T``), ``D``, ``K`` with couplings, ``(B, n, 2, 2)``.

    ``singular_M`` zeroes ``M11 = M12 = M21``; ``dual=None`` draws the ordering per device."""
    A = rng.normal(size=(B, n, 2, 2))
    M = A @ np.swapaxes(A, -1, -2)
    if singular_M:
        M[..., 0, :] = 0.0
        M[..., :, 0] = 0.0
    D = rng.normal(size=(B, n, 2, 2)) + np.diag([1.0, 10.0])
    K = rng.normal(size=(B, n, 2, 2)) + np.diag([5.0, 1.0])
    flags = rng.random((B, n)) < 0.5 if dual is None else dual
    return GSCSpec(M=M, D=D, K=K, dual=flags, filter=filter or FilterSpec())


def perturbed_state(
    system: DynamicSystem, rng: np.random.Generator, scale: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """``(x0 + noise, y0 + noise)``, a different draw per realisation."""
    x = system.x0 + scale * rng.normal(size=system.x0.shape)
    y = system.y0 + scale * rng.normal(size=system.y0.shape)
    return x, y


def fd_jacobian(system: DynamicSystem, x: np.ndarray, y: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Central finite differences of ``[f, g]`` w.r.t. ``[x, y]``, ``(b, N, N)``.

    All realisations of the batch are perturbed at once (they are independent)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    nx = x.shape[1]
    z = np.concatenate([x, y], axis=1)
    b, n = z.shape
    J = np.empty((b, n, n))
    for j in range(n):
        h = FD_STEP * np.maximum(1.0, np.abs(z[:, j]))
        zp, zm = z.copy(), z.copy()
        zp[:, j] += h
        zm[:, j] -= h
        fp = np.concatenate(system.residual(zp[:, :nx], zp[:, nx:], sel), axis=1)
        fm = np.concatenate(system.residual(zm[:, :nx], zm[:, nx:], sel), axis=1)
        J[:, :, j] = (fp - fm) / (2.0 * h[:, None])
    return J


def assert_jacobian_matches_fd(
    system: DynamicSystem,
    x: np.ndarray,
    y: np.ndarray,
    sel: np.ndarray,
    rtol: float = 1e-6,
) -> None:
    """Assert ``system.jacobian_dense(x, y, sel)`` equals central finite differences.

    Error per entry: ``|J - J_fd| / max(1, |J_fd|)``; the largest must be below ``rtol``.
    The failure message names the worst equation and variable by their layout names."""
    sel = np.asarray(sel)
    J = system.jacobian_dense(x, y, sel)
    J_fd = fd_jacobian(system, x, y, sel)
    assert J.shape == J_fd.shape, f"Jacobian shape {J.shape}, expected {J_fd.shape}"
    err = np.abs(J - J_fd) / np.maximum(1.0, np.abs(J_fd))
    worst = float(err.max()) if err.size else 0.0
    if not worst < rtol:
        k, i, j = np.unravel_index(int(np.argmax(err)), err.shape)
        names = system.layout.state_names + system.layout.algeb_names
        rows = [f"f[{s}]" for s in names[: system.layout.nx]] + _algeb_row_names(system)
        raise AssertionError(
            f"Jacobian mismatch {worst:.3e} > {rtol:.1e} at realisation {sel[k]}, "
            f"row {rows[i]}, column {names[j]}: analytic {J[k, i, j]:.10g}, "
            f"finite differences {J_fd[k, i, j]:.10g}"
        )


def _algeb_row_names(system: DynamicSystem) -> list[str]:
    """Names of the ``g`` rows: bus P and Q balances, then each model's own equations."""
    lay = system.layout
    names, n = lay.algeb_names, lay.n_bus
    p = [f"g[{names[k]}] (P balance at bus {lay.bus_numbers[k]})" for k in range(n)]
    q = [f"g[{names[n + k]}] (Q balance at bus {lay.bus_numbers[k]})" for k in range(n)]
    return p + q + [f"g[{a}]" for a in lay.extra_algeb_names]
