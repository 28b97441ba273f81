"""Elimination of the kinematic rows from the integrator's iteration matrix.

A kinematic state has the equation ``x_k' = c_k x_d + const`` with a unit mass row and column
(``l' = rho`` and ``delta' = Omega_b (omega - 1)`` of a GSC, ``delta'`` of a machine). Its
trapezoidal step row is linear, ``x_k - x0_k - h/2 c_k (x_d + x0_d) - ... = 0``, so the Newton
update solves it exactly: ``dx_k = -r_k + h/2 c_k dx_d``. Substituting that into the other rows
folds column ``k`` of the iteration matrix into column ``d`` (a Schur complement of an identity
block): the matrix the linear solver stores and applies shrinks from ``N`` to ``N - n_k``
(30 to 24 for the WSCC 9-bus case with three converters), and the inversion and the
matrix-vector products with it cost ``(N_r / N)^3`` and ``(N_r / N)^2`` of the full ones.

The residual ``r_k`` of a kinematic row is zero after the first update of a step but not at
the guess, so the other rows get ``- A_{.,k} r_k`` on their right-hand side. The operator
``G = A_r^-1 [I, -A_{.,K}]`` ``(n_r, n)`` applied to the full residual (in its own order)
gives the reduced step ``A_r^-1 (r_r - A_{.,K} r_K)``: the full Newton step in
24 * 30 / 30^2 = 0.8 of the work per iteration, and an inversion of 24^3 / 30^3 = 0.51.
(Making the guess consistent instead, ``x_k`` from the extrapolated ``x_d``, costs 8 % more
iterations: the trapezoidal rule rings on stiff modes, which spoils the extrapolated ``omega``
far more than the extrapolated ``delta``.)
"""

from __future__ import annotations

import numpy as np


class KinematicReduction:
    """Which rows are eliminated, and the maps between full and reduced vectors and matrices."""

    def __init__(self, rows: np.ndarray, drivers: np.ndarray, coef: np.ndarray, T: np.ndarray,
                 n: int):
        """``rows, drivers, coef`` as declared by the models (global positions), ``T`` the mass
        matrix ``(B, nx, nx)``, ``n`` the number of variables. Declarations that do not hold
        (mass row or column not a unit vector, driver eliminated or shared, driver not a state)
        are not used: those rows stay in the matrix."""
        nx = T.shape[1]
        rows, drivers, coef = (np.asarray(a) for a in (rows, drivers, coef))
        usable = np.zeros(rows.size, dtype=bool)
        seen: set[int] = set()
        for i, (k, d) in enumerate(zip(rows.tolist(), drivers.tolist(), strict=True)):
            unit_row = np.all(T[:, k, :] == np.eye(nx)[k])
            unit_col = np.all(T[:, :, k] == np.eye(nx)[k])
            ok = d < nx and d not in rows and d not in seen and k not in seen and unit_row
            usable[i] = bool(ok and unit_col)
            if usable[i]:
                seen.update((k, d))
        order = np.argsort(rows[usable], kind="stable")
        self.rows = rows[usable][order].astype(int)  # (k,) eliminated states
        self.drivers = drivers[usable][order].astype(int)  # (k,) the state each one follows
        self.coef = coef[usable][order].astype(float)  # (k,)
        self.n = n
        self.keep = np.setdiff1d(np.arange(n), self.rows)  # (n_r,) variables left in the matrix
        self.keep_x = self.keep[self.keep < nx]  # the states among them
        position = np.full(n, -1)
        position[self.keep] = np.arange(self.keep.size)
        self.driver_pos = position[self.drivers]  # (k,) drivers in the reduced vector
        self.checked = False

    @property
    def size(self) -> int:
        """Order of the reduced matrix."""
        return self.keep.size

    def reduce_matrix(self, A: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """From the full iteration matrix ``A (b, n, n)``: the reduced one ``(b, n_r, n_r)``
        (column ``k`` times ``h/2 c_k`` added to column ``d``, rows and columns ``k`` dropped)
        and the coupling ``A_{.,K}`` ``(b, n_r, k)``."""
        kept = A[:, self.keep]  # (b, n_r, n)
        if self.rows.size == 0:
            return kept, kept[:, :, :0]
        if not self.checked:
            self._check(A, h)
        out = kept[:, :, self.keep]
        couple = kept[:, :, self.rows]
        out[:, :, self.driver_pos] += couple * ((0.5 * h) * self.coef)
        return out, couple

    def _check(self, A: np.ndarray, h: float) -> None:
        """The declared rows must be ``e_k - h/2 c_k e_d`` in the iteration matrix."""
        expect = np.zeros((self.rows.size, self.n))
        expect[np.arange(self.rows.size), self.rows] = 1.0
        expect[np.arange(self.rows.size), self.drivers] -= 0.5 * h * self.coef
        got = A[:, self.rows, :]
        bad = ~np.all(np.abs(got - expect) <= 1e-12 * np.maximum(1.0, np.abs(expect)), axis=(0, 2))
        if np.any(bad):
            raise RuntimeError(
                f"state rows {self.rows[bad].tolist()} are declared kinematic "
                "(x' = c x_d + const) but their Jacobian rows differ")
        self.checked = h > 0  # with h = 0 the driver entries are not seen

    def operator(self, inverse: np.ndarray, A_k: np.ndarray) -> np.ndarray:
        """``G = A_r^-1 [I, -A_{.,K}]`` ``(b, n_r, n)`` from the explicit inverse of the reduced
        matrix and the coupling (see :meth:`reduce_matrix`); ``G r`` is the reduced step."""
        if self.rows.size == 0:
            return inverse
        G = np.empty((inverse.shape[0], self.size, self.n), dtype=inverse.dtype)
        G[:, :, self.keep] = inverse
        G[:, :, self.rows] = -(inverse @ A_k)
        return G

    def expand_step(self, step_r: np.ndarray, r: np.ndarray, h: float) -> np.ndarray:
        """The full Newton step ``(b, n)`` (``z_new = z - step``) from the reduced one ``G r``
        and the full residual ``r``: ``step_k = r_k + h/2 c_k step_d``."""
        if self.rows.size == 0:
            return step_r
        step = np.empty((step_r.shape[0], self.n))
        step[:, self.keep] = step_r
        step[:, self.rows] = r[:, self.rows] + (0.5 * h) * self.coef * step_r[:, self.driver_pos]
        return step
