"""A dynamic system: layout, network, device models and their assembly into ``f``, ``g``,
Jacobian blocks and the mass matrix, for a batch of ``B`` realisations."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from simcore.case import Case
from simcore.dae import Block, EvalContext, Layout, Model, NetworkModel
from simcore.network import build_network
from simcore.sparse import JacobianPattern, SparseJacobian
from simcore.units import omega_base


@dataclass
class DynamicSystem:
    case: Case
    layout: Layout
    network: NetworkModel
    models: list[Model]
    B: int
    x0: np.ndarray  # (B, nx) initial states
    y0: np.ndarray  # (B, ny) initial algebraic variables
    branch_status: np.ndarray = field(default=None)  # (n_branch,) bool

    @property
    def omega_b(self) -> float:
        return omega_base(self.case.f_hz)

    def model(self, name: str) -> Model:
        for m in self.models:
            if m.name == name:
                return m
        raise KeyError(name)

    def has_model(self, name: str) -> bool:
        return any(m.name == name for m in self.models)

    def context(self, x: np.ndarray, y: np.ndarray, sel: np.ndarray) -> EvalContext:
        full = sel.size == self.B and (self.B == 1 or bool(np.all(np.diff(sel) == 1)))
        full = full and (self.B == 0 or sel[0] == 0)
        return EvalContext(x=x, y=y, sel=sel, layout=self.layout, full=full)

    def residual(self, x: np.ndarray, y: np.ndarray, sel: np.ndarray):
        """``f (b, nx)`` and ``g (b, ny)`` at ``(x, y)`` for realisations ``sel``."""
        ctx = self.context(x, y, sel)
        ctx.f = np.zeros(x.shape)
        ctx.g = np.zeros(y.shape)
        self.network.residual(ctx)
        for m in self.models:
            m.residual(ctx)
        return ctx.f, ctx.g

    def jacobian_blocks(self, x: np.ndarray, y: np.ndarray, sel: np.ndarray) -> list[Block]:
        ctx = self.context(x, y, sel)
        blocks = self.network.jacobian(ctx)
        for m in self.models:
            blocks += m.jacobian(ctx)
        return blocks

    def jacobian_dense(self, x: np.ndarray, y: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """Full ``[[fx, fy], [gx, gy]]``, ``(b, N, N)``."""
        return assemble_dense(self.jacobian_blocks(x, y, sel), x.shape[0], self.layout.n)

    def jacobian_sparse(self, x: np.ndarray, y: np.ndarray, sel: np.ndarray,
                        row_pairs: np.ndarray | None = None) -> SparseJacobian:
        """The same Jacobian as :meth:`jacobian_dense`, as CSC values ``(b, nnz)`` over one
        pattern (simcore.sparse), computed once and shared until the blocks' positions change.
        ``row_pairs (p, 2)``: rows whose pattern must be the union of both (row rotations)."""
        blocks = self.jacobian_blocks(x, y, sel)
        pattern = getattr(self, "_sparse_pattern", None)
        if pattern is None or not pattern.matches(blocks, row_pairs):
            pattern = JacobianPattern(blocks, self.layout.n, row_pairs)
            self._sparse_pattern = pattern
        return SparseJacobian(pattern, pattern.assemble(blocks, x.shape[0]))

    def mass_pairs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``T`` without the dense matrix: its diagonal ``(B, nx)``, the pairs of states that an
        off-diagonal entry couples in some realisation ``(p, 2)`` (sorted, each state in one
        pair at most) and ``T`` on each pair ``(B, p, 2, 2)``. A state coupled to two others
        (a 3x3 block or larger) raises ValueError naming the states."""
        nx = self.layout.nx
        d = np.zeros((self.B, nx))
        off: dict[tuple[int, int], np.ndarray] = {}
        for m in self.models:
            for blk in m.mass_blocks(self.B):
                vals = np.broadcast_to(blk.values, (self.B, blk.rows.size))
                on = blk.rows == blk.cols
                np.add.at(d, (slice(None), blk.rows[on]), vals[:, on])
                for k in np.nonzero(~on & np.any(vals != 0, axis=0))[0]:
                    key = (int(blk.rows[k]), int(blk.cols[k]))
                    off[key] = off.get(key, 0.0) + vals[:, k]
        partner: dict[int, int] = {}
        for i, j in off:
            for u, w in ((i, j), (j, i)):
                if partner.setdefault(u, w) != w:
                    names = self.layout.state_names
                    raise ValueError(f"linear_solver: 'sparse' handles 2x2 blocks of the mass "
                                     f"matrix only; state {names[u]} is coupled to more than "
                                     "one other state (use linear_solver='dense')")
        pairs = np.array(sorted({(min(i, j), max(i, j)) for i, j in off}), dtype=int)
        pairs = pairs.reshape(-1, 2)
        blocks = np.zeros((self.B, pairs.shape[0], 2, 2))
        for q, (a, b) in enumerate(pairs):
            blocks[:, q, 0, 0], blocks[:, q, 1, 1] = d[:, a], d[:, b]
            blocks[:, q, 0, 1] = off.get((a, b), 0.0)
            blocks[:, q, 1, 0] = off.get((b, a), 0.0)
        return d, pairs, blocks

    def mass_diagonal(self) -> np.ndarray | None:
        """The diagonal of ``T``, ``(B, nx)``, without the dense matrix; None when some
        off-diagonal entry is non-zero in some realisation (``M`` with couplings)."""
        nx = self.layout.nx
        d = np.zeros((self.B, nx))
        for m in self.models:
            for blk in m.mass_blocks(self.B):
                vals = np.broadcast_to(blk.values, (self.B, blk.rows.size))
                on = blk.rows == blk.cols
                if np.any(vals[:, ~on] != 0):
                    return None
                np.add.at(d, (slice(None), blk.rows[on]), vals[:, on])
        return d

    def mass_matrix(self) -> np.ndarray:
        """``T``, ``(B, nx, nx)``."""
        nx = self.layout.nx
        T = np.zeros((self.B, nx * nx))
        for m in self.models:
            for blk in m.mass_blocks(self.B):
                T[:, blk.rows * nx + blk.cols] += blk.values
        return T.reshape(self.B, nx, nx)

    def kinematic_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States whose equation is ``x_k' = c_k x_d + const`` with a unit mass row (``l' = rho``,
        ``delta' = Omega_b (omega - 1)``): ``(rows, drivers, coefficients)``, global positions.
        The integrator eliminates them from its iteration matrix."""
        parts = [m.kinematic_states() for m in self.models if hasattr(m, "kinematic_states")]
        if not parts:
            return np.array([], int), np.array([], int), np.array([])
        rows, drivers, coef = (np.concatenate(p) for p in zip(*parts, strict=True))
        return rows.astype(int), drivers.astype(int), coef.astype(float)

    def angle_stiff(self) -> np.ndarray:
        """``(B,)``: True where some element fixes the angle reference."""
        out = np.zeros(self.B, dtype=bool)
        for m in self.models:
            out |= m.angle_stiff()
        return out

    def angle_vector(self) -> np.ndarray:
        """``(N,)``: 1 at every angle (device and bus), 0 elsewhere: the uniform angle shift."""
        vec = np.zeros(self.layout.n)
        vec[self.layout.theta_col(np.arange(self.layout.n_bus))] = 1.0
        for m in self.models:
            if hasattr(m, "angle_columns"):
                vec[m.angle_columns()] = 1.0
        return vec

    def set_branch_status(self, status: np.ndarray) -> None:
        self.branch_status = np.asarray(status, dtype=bool)
        self.network.set_network(
            build_network(self.case, in_service=self.branch_status)
        )


def assemble_dense(blocks: list[Block], b: int, n: int) -> np.ndarray:
    J = np.zeros((b, n * n))
    for blk in blocks:
        J[:, blk.rows * n + blk.cols if blk.flat is None else blk.flat] += blk.values
    return J.reshape(b, n, n)
