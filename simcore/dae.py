"""DAE vocabulary and assembly: ``T x' = f(x, y)``, ``0 = g(x, y)``, batched over realisations.

Layout: ``x`` holds the device states (each model owns a contiguous block), ``y`` holds
``theta`` of every bus, then ``v`` of every bus, then each model's own algebraic variables.
``g`` rows in the same order: the active-power balance of every bus, the reactive-power balance
of every bus, then each model's own equations.

The Jacobian ``[[fx, fy], [gx, gy]]`` is assembled from *blocks*: ``(rows, cols, values)`` with
``rows``/``cols`` global positions in the ``N x N`` matrix (``N = nx + ny``; rows ``0..nx-1`` are
``f``, columns ``0..nx-1`` are ``x``) and ``values`` of shape ``(b, k)``. A block never repeats a
position; different blocks may (they add). The linear-solver backend turns blocks into matrices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from simcore.network import Network
from simcore.network import _jacobian_batch as network_jacobian_batch
from simcore.network import _residual_batch as network_residual_batch


@dataclass
class Block:
    rows: np.ndarray  # (k,) int
    cols: np.ndarray  # (k,) int
    values: np.ndarray  # (b, k) float
    flat: np.ndarray | None = None  # (k,) rows * N + cols, when the model keeps it precomputed


@dataclass
class Layout:
    """Names and positions of every variable and equation."""

    n_bus: int
    bus_numbers: list[int]
    state_names: list[str] = field(default_factory=list)
    extra_algeb_names: list[str] = field(default_factory=list)

    @property
    def nx(self) -> int:
        return len(self.state_names)

    @property
    def ny(self) -> int:
        return 2 * self.n_bus + len(self.extra_algeb_names)

    @property
    def n(self) -> int:
        return self.nx + self.ny

    @property
    def algeb_names(self) -> list[str]:
        th = [f"theta_{b}" for b in self.bus_numbers]
        v = [f"v_{b}" for b in self.bus_numbers]
        return th + v + self.extra_algeb_names

    def add_states(self, names: list[str]) -> int:
        start = self.nx
        self.state_names.extend(names)
        return start

    def add_algebs(self, names: list[str]) -> int:
        start = self.ny
        self.extra_algeb_names.extend(names)
        return start

    # global positions (rows of the full Jacobian / columns of [x, y])
    def theta_col(self, bus_pos: np.ndarray) -> np.ndarray:
        return self.nx + np.asarray(bus_pos)

    def v_col(self, bus_pos: np.ndarray) -> np.ndarray:
        return self.nx + self.n_bus + np.asarray(bus_pos)

    def p_row(self, bus_pos: np.ndarray) -> np.ndarray:
        return self.nx + np.asarray(bus_pos)

    def q_row(self, bus_pos: np.ndarray) -> np.ndarray:
        return self.nx + self.n_bus + np.asarray(bus_pos)


@dataclass
class EvalContext:
    """One evaluation: the variables of the realisations ``sel`` and the outputs to fill."""

    x: np.ndarray  # (b, nx)
    y: np.ndarray  # (b, ny)
    sel: np.ndarray  # (b,) positions in the batch, to slice per-realisation parameters
    layout: Layout
    f: np.ndarray | None = None  # (b, nx)
    g: np.ndarray | None = None  # (b, ny)
    full: bool = False  # sel is the whole batch in order: parameters need no slicing

    @property
    def theta(self) -> np.ndarray:
        return self.y[:, : self.layout.n_bus]

    @property
    def v(self) -> np.ndarray:
        return self.y[:, self.layout.n_bus : 2 * self.layout.n_bus]

    def add_bus_power_real(self, bus_pos: np.ndarray, p: np.ndarray, q: np.ndarray,
                           unique: bool = False, as_slice: slice | None = None) -> None:
        """:meth:`add_bus_power` with the active and reactive parts given apart; ``as_slice``
        (optional) is ``bus_pos`` as a slice, when it is a range (faster basic indexing)."""
        n = self.layout.n_bus
        if as_slice is not None:
            self.g[:, as_slice] += p
            self.g[:, n + as_slice.start : n + as_slice.stop] += q
            return
        if unique:
            self.g[:, bus_pos] += p
            self.g[:, n + bus_pos] += q
            return
        np.add.at(self.g, (slice(None), bus_pos), p)
        np.add.at(self.g, (slice(None), n + bus_pos), q)

    def add_bus_power(self, bus_pos: np.ndarray, s: np.ndarray, unique: bool = False) -> None:
        """Add complex injections ``s`` (b, k) (pu system base) to the balances of ``bus_pos``.

        ``bus_pos`` may repeat (several devices on one bus) unless ``unique`` is set."""
        n = self.layout.n_bus
        if unique:
            self.g[:, bus_pos] += s.real
            self.g[:, n + bus_pos] += s.imag
            return
        np.add.at(self.g, (slice(None), bus_pos), s.real)
        np.add.at(self.g, (slice(None), n + bus_pos), s.imag)


class Model(Protocol):
    """What the DAE assembly needs from a device model (see simcore/models/gsc.py)."""

    def residual(self, ctx: EvalContext) -> None: ...

    def jacobian(self, ctx: EvalContext) -> list[Block]: ...

    def mass_blocks(self, B: int) -> list[Block]: ...

    def angle_stiff(self) -> np.ndarray: ...


class NetworkModel:
    """The network's power flows ``S = V conj(Y V)``, subtracted from every bus balance.

    The equations are the kernels of simcore.network (one realisation each, compiled), over
    the stored entries of ``Y`` (kept row by row, CSR): memory and time grow with the
    branches, not ``n^2``; the compiled Newton kernel (simcore.compiled) calls the same
    functions.
    """

    def __init__(self, network: Network, layout: Layout):
        self.layout = layout
        self.set_network(network)

    def set_network(self, network: Network) -> None:
        self.network = network
        self._Y: np.ndarray | None = None
        n = network.n_bus
        order = np.lexsort((network.cols, network.rows))  # row by row (CSR)
        self._rows, self._cols = network.rows[order], network.cols[order]
        vals = network.values[order]
        diag = np.full(n, -1, dtype=np.int64)
        on_diag = np.nonzero(self._rows == self._cols)[0]
        diag[self._rows[on_diag]] = on_diag
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(self._rows, minlength=n), out=indptr[1:])
        self._params = (n, indptr, self._cols.astype(np.int64), np.ascontiguousarray(vals.real),
                        np.ascontiguousarray(vals.imag), diag)
        self._pattern: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._work = np.empty((4, n))  # the kernels' scratch (simcore.network)

    @property
    def Y(self) -> np.ndarray:
        """Dense ``Y (n_bus, n_bus)`` complex (built on first use)."""
        if self._Y is None:
            self._Y = self.network.dense()
        return self._Y

    def kernel_params(self) -> tuple:
        """The arguments of simcore.network's ``network_residual`` and ``network_jacobian``
        after ``y``: ``(n_bus, indptr, cols, gy, by, diag)`` (then ``work (4, n_bus)``)."""
        return self._params

    def jacobian_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns ``(4 nnz,)`` of the values ``network_jacobian`` writes: P and Q rows
        x theta columns, then x v columns, over ``Y``'s pattern."""
        if self._pattern is None:
            r, c, lay = self._rows, self._cols, self.layout
            rows = np.concatenate([lay.p_row(r), lay.q_row(r)] * 2)
            cols = np.concatenate([lay.theta_col(c)] * 2 + [lay.v_col(c)] * 2)
            rows, cols = rows.astype(np.int64), cols.astype(np.int64)
            self._pattern = (rows, cols, rows * lay.n + cols)
        return self._pattern[:2]

    def residual(self, ctx: EvalContext) -> None:
        network_residual_batch(ctx.y, *self._params, self._work, ctx.g)

    def jacobian(self, ctx: EvalContext) -> list[Block]:
        rows, cols = self.jacobian_positions()
        vals = np.empty((ctx.y.shape[0], rows.size))
        network_jacobian_batch(ctx.y, *self._params, np.empty((4, self.network.n_bus)), vals)
        return [Block(rows, cols, vals, self._pattern[2])]
