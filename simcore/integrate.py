"""Batched implicit integration of ``T x' = f(x, y)``, ``0 = g(x, y)`` (trapezoidal rule).

Method. ``T`` may be singular and non-diagonal (GSC ``M``). Its rows are rotated once,
``U^T T`` (SVD; skipped when ``T`` is diagonal): the rows with a non-zero singular value are
integrated by the trapezoidal rule, the others are algebraic and are solved at the new point,
like ``g``::

    U_d^T [T (x1 - x0) - h/2 (f(z1) + f(z0))] = 0,     U_a^T f(z1) = 0,     g(z1) = 0.

The trapezoidal rule is A-stable and second order; with ``h = 0`` the same equations are the
consistent re-initialisation after an event (``T x`` continuous, algebraic parts re-solved).

Back-ends. The Newton iteration of a step runs in the compiled kernel (simcore.compiled) for
systems of GSC converters and ZIP loads with a diagonal ``T``, and over the whole batch in
numpy for every system (``IntegratorOptions.backend``); both follow the rules below. The
numpy path's per-iteration and per-step bookkeeping (the decisions, the update and its norm,
the diagonal-``T`` residual, the bound checks, the angle turns) runs in the exact compiled
kernels of simcore.step_kernels.

Newton. Each realisation keeps the inverse of its iteration matrix and refreshes it only when
the contraction slows (ratio above ``refresh_ratio``), after ``REFRESH_EVERY`` iterations on
one matrix, when ``h`` changes, or after an event.
Iterations stop when the update, or the error left after it (estimated from the contraction
rate, ``theta / (1 - theta) |dz|``), is below the tolerance (inf-norm), after at least one
update. The tolerance is absolute and tight: the interval frequencies ``(u1 - u0) / h`` and
the settling test see Newton errors amplified by ``1 / h`` (a relative tolerance, even at 1e-7
of the step's correction, changes ``mu`` more than halving ``h`` does). A realisation that
does not converge with a fresh matrix, is not converged after ``max_refresh`` fresh matrices in one
step, produces NaN, or leaves the voltage bounds is masked as failed with a reason, and the
others go on. Above ``SPARSE_ABOVE`` variables round-off alone keeps the update of a converged
iteration around 1e-12 to 1e-11 (case300, ACTIVSg2000), so there an update that stopped
contracting (``theta >= STALL_RATIO``) below ``STALL_TOL`` also counts as converged (numpy
path, dense or sparse; small grids and the compiled kernel keep the plain rule).

Linear solver (``IntegratorOptions.linear_solver``). ``"dense"``: batched inverses of the
(kinematically reduced, simcore.reduction) iteration matrices; ``"sparse"``: the iteration
matrix assembled into a CSC array over a fixed pattern (simcore.sparse) and an LU per
realisation (simcore.linsolve.SparseLUSolver, KLU), with ``T`` kept as its diagonal
(``(B, nx)``) and 2x2 blocks where ``M`` couples two states (rotated pair by pair,
:class:`PairMassRows`), and no kinematic reduction; ``"auto"``: dense
up to ``SPARSE_ABOVE`` variables, sparse above. The compiled kernel is dense: never with sparse.

Angles. Where nothing fixes the angle reference, every angle (device and bus) is shifted by the
same ``2 pi k`` after each step (an exact symmetry) to keep precision; recorded angles are
unwrapped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from simcore import compiled
from simcore.events import Event, validate_events
from simcore.linsolve import DenseBatchedSolver, LinearSolver, SparseLUSolver
from simcore.reduction import KinematicReduction
from simcore.rowwise import row_max
from simcore.sparse import IterationPattern
from simcore.step_kernels import (
    apply_update,
    bound_flags,
    newton_rules,
    trapezoid_residual,
    wrap_angles,
)
from simcore.system import DynamicSystem

FAIL_NONE = ""
FAIL_NEWTON = "newton_divergence"
FAIL_NAN = "nan"
FAIL_VFLOOR = "voltage_floor"
FAIL_ECEIL = "internal_voltage_ceiling"
FAIL_SKIPPED = "not_simulated"  # excluded by the caller before the run (e.g. eigen screening)

BACKENDS = ("auto", "compiled", "numpy")
LINEAR_SOLVERS = ("auto", "dense", "sparse")
SPARSE_ABOVE = 400  # variables: "auto" picks the sparse solver above (measured, docs/model.md)
REFRESH_EVERY = 4  # iterations on one matrix before it is rebuilt at the current iterate
DIVERGED = 1e3  # an update larger than this (inf-norm) counts as divergence
GATHER_BELOW = 0.5  # below this share of pending realisations, Newton gathers them
COMPACT_ABOVE = 0.1  # above this share of failed members, the working set is compacted
PREDICTOR_POINTS = 5  # quartic extrapolation of the Newton guess (9 % fewer iterations than 3)
STALL_RATIO = 0.25  # above SPARSE_ABOVE variables, an update this much of the previous one on
STALL_TOL = 1e-9  # the same matrix and below this (inf-norm) is round-off: converged
SINGULAR_TOL = 1e-12  # singular values of T below this (relative to max(1, |T|)) are zero


@dataclass(frozen=True)
class IntegratorOptions:
    t_end: float = 20.0  # s
    dt: float = 0.01  # s, fixed step (initial step when adaptive)
    adaptive: bool = False
    rtol: float = 1e-4  # adaptive: local error tolerance, relative
    atol: float = 1e-6  # adaptive: absolute
    dt_min: float = 1e-5
    dt_max: float = 0.05
    newton_tol: float = 1e-12  # on |dz|_inf
    max_newton: int = 25  # iterations per step before the realisation fails
    max_refresh: int = 4  # fresh matrices in one step without convergence: the realisation fails
    refresh_ratio: float = 0.25
    v_floor: float = 0.2  # pu: any bus voltage below fails the realisation
    e_ceiling: float = 10.0  # pu: any GSC internal voltage above fails it
    backend: str = "auto"  # Newton: "compiled" (simcore.compiled), "numpy", or "auto"
    linear_solver: str = "auto"  # "dense" (batched inverses), "sparse" (LU per realisation)

    def __post_init__(self) -> None:
        checks = {
            "t_end": self.t_end > 0,
            "dt": 0 < self.dt <= self.t_end,
            "newton_tol": self.newton_tol > 0,
            "max_refresh": self.max_refresh >= 1,
            "max_newton": self.max_newton >= 1,
            "rtol": self.rtol > 0,
            "atol": self.atol > 0,
            "dt_min": 0 < self.dt_min <= self.dt_max,
            "v_floor": self.v_floor >= 0,
            "e_ceiling": self.e_ceiling > 0,
            "backend": self.backend in BACKENDS,
            "linear_solver": self.linear_solver in LINEAR_SOLVERS,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"{name}: invalid value {getattr(self, name)!r}")


class Observer(Protocol):
    """Receives every accepted step; ``h = 0`` marks the jump at an event. ``z0`` and ``z1``
    are the integrator's own buffers, valid during the call only: copy what you keep."""

    def start(self, t: float, z: np.ndarray, offset: np.ndarray) -> None: ...

    def step(self, t0: float, t1: float, z0: np.ndarray, z1: np.ndarray, offset: np.ndarray,
             alive: np.ndarray) -> None: ...


@dataclass
class IntegrationStats:
    steps: int = 0
    rejected: int = 0
    newton_iterations: int = 0
    jacobian_updates: int = 0  # realisation-matrices refreshed
    residual_calls: int = 0


@dataclass
class IntegrationResult:
    t_end: float
    z: np.ndarray  # (B, N) final variables (last good point of a failed realisation)
    failed: np.ndarray  # (B,) bool
    reason: np.ndarray  # (B,) str, "" when it did not fail
    fail_time: np.ndarray  # (B,) s, NaN when it did not fail
    stats: IntegrationStats = field(default_factory=IntegrationStats)


class MassRows:
    """Row rotation that separates the differential and algebraic rows of ``f`` (see module)."""

    def __init__(self, T: np.ndarray, rotated: np.ndarray | None = None):
        """``rotated``: the states whose rows may be mixed (default all); the others must have
        unit rows and columns in ``T`` and keep ``U = I`` (the kinematic rows, see
        simcore.reduction)."""
        off = T.copy()
        idx = np.arange(T.shape[1])
        off[:, idx, idx] = 0.0
        scale = np.maximum(1.0, np.abs(T).max(axis=(1, 2)))[:, None]
        self._cf_h: float | None = None
        self._t_dense: np.ndarray | None = None
        self.diagonal = not np.any(off)
        if self.diagonal:
            d = T[:, idx, idx]
            self.Ut = None
            self.alg = np.abs(d) <= SINGULAR_TOL * scale
            self.Tt = d  # (B, nx): U^T T is diagonal
        else:
            sub = idx if rotated is None else np.asarray(rotated)
            U_sub, s_sub, _ = np.linalg.svd(T[:, sub[:, None], sub])
            U = np.broadcast_to(np.eye(T.shape[1]), T.shape).copy()
            U[:, sub[:, None], sub] = U_sub
            s = np.abs(T[:, idx, idx])  # unit rows outside ``sub``
            s[:, sub] = s_sub
            self.Ut = np.swapaxes(U, 1, 2)
            self.alg = s <= SINGULAR_TOL * scale
            self.Tt = self.Ut @ T  # (B, nx, nx)

    @classmethod
    def from_diagonal(cls, d: np.ndarray) -> MassRows:
        """The rows of a diagonal ``T`` given as its diagonal ``d (B, nx)`` (no dense matrix:
        the sparse path); the same ``alg`` as the dense constructor."""
        self = cls.__new__(cls)
        self._cf_h = None
        self._t_dense = None
        self.diagonal = True
        self.Ut = None
        scale = np.maximum(1.0, np.abs(d).max(axis=1, initial=0.0))[:, None]
        self.alg = np.abs(d) <= SINGULAR_TOL * scale
        self.Tt = d
        return self

    def t_diagonal(self, sel: np.ndarray) -> np.ndarray:
        """The diagonal of ``U^T T = T`` of realisations ``sel``, ``(b, nx)`` (diagonal only)."""
        return self.Tt if sel.size == self.Tt.shape[0] else self.Tt[sel]

    def row_factor(self, h: float, sel: np.ndarray) -> np.ndarray:
        """``(b, nx)``: the weight of ``f(z1)`` per row, ``h/2`` (differential) or 1 (algebraic)."""
        if self._cf_h != h:
            self._cf = np.where(self.alg, 1.0, 0.5 * h)
            self._cf_h = h
        return self._cf if sel.size == self._cf.shape[0] else self._cf[sel]

    def f_weight(self, h: float, sel: np.ndarray) -> np.ndarray:
        """``(b, nx)``: the weight of the step's known ``f(z0)`` per row, ``h/2``
        (differential) or 0 (algebraic)."""
        if getattr(self, "_fw_h", None) != h:
            self._fw = np.where(self.alg, 0.0, 0.5 * h)
            self._fw_h = h
        return self._fw if sel.size == self._fw.shape[0] else self._fw[sel]

    def rotate(self, v: np.ndarray, sel: np.ndarray) -> np.ndarray:
        """``U^T v`` for ``v`` of shape (b, nx) or (b, nx, m)."""
        if self.Ut is None:
            return v
        if v.ndim == 2:
            return np.einsum("bij,bj->bi", self.Ut[sel], v)
        return self.Ut[sel] @ v

    def t_times(self, dx: np.ndarray, sel: np.ndarray, out: np.ndarray | None = None
                ) -> np.ndarray:
        """``U^T T dx`` (b, nx); ``out`` may be ``dx`` itself."""
        if self.diagonal:
            Tt = self.Tt if sel.size == self.Tt.shape[0] else self.Tt[sel]
            return np.multiply(Tt, dx, out=out)
        prod = np.einsum("bij,bj->bi", self.Tt[sel], dx)
        if out is None:
            return prod
        out[...] = prod
        return out

    def t_matrix(self, sel: np.ndarray) -> np.ndarray:
        """``U^T T`` of realisations ``sel``, ``(b, nx, nx)``."""
        if self.diagonal:
            if self._t_dense is None:  # built once
                B, nx = self.Tt.shape
                self._t_dense = np.zeros((B, nx, nx))
                idx = np.arange(nx)
                self._t_dense[:, idx, idx] = self.Tt
            return self._t_dense[sel]
        return self.Tt[sel]


class PairMassRows(MassRows):
    """:class:`MassRows` of a ``T`` that is diagonal except for 2x2 blocks on pairs of states
    (a GSC's ``M`` with couplings), without dense ``(B, nx, nx)`` arrays: each pair's rows are
    rotated by the ``U^T`` of its own SVD (the sparse path)."""

    def __init__(self, d: np.ndarray, pairs: np.ndarray, blocks: np.ndarray):
        """``d (B, nx)`` the diagonal of ``T``, ``pairs (p, 2)`` the coupled states and
        ``blocks (B, p, 2, 2)`` ``T`` on them (see DynamicSystem.mass_pairs)."""
        self._cf_h = None
        self._t_dense = None
        self.diagonal = False
        self.pairs = pairs
        self.a, self.b = pairs[:, 0], pairs[:, 1]
        U, s_pair, _ = np.linalg.svd(blocks)  # (B, p, 2, 2), (B, p, 2)
        self.Ut_pairs = np.swapaxes(U, -1, -2)
        self.T_pairs = self.Ut_pairs @ blocks  # U^T T on the pairs
        self.Ut = self.Ut_pairs  # not None: the rows are rotated
        scale = np.maximum(1.0, np.maximum(np.abs(d).max(axis=1, initial=0.0),
                                           np.abs(blocks).max(axis=(1, 2, 3), initial=0.0)))
        s = np.abs(d)
        s[:, self.a], s[:, self.b] = s_pair[..., 0], s_pair[..., 1]
        self.alg = s <= SINGULAR_TOL * scale[:, None]
        self.Tt = d.copy()  # the diagonal of U^T T
        self.Tt[:, self.a] = self.T_pairs[..., 0, 0]
        self.Tt[:, self.b] = self.T_pairs[..., 1, 1]

    def _take(self, arr: np.ndarray, sel: np.ndarray) -> np.ndarray:
        return arr if sel.size == arr.shape[0] else arr[sel]

    def rotate(self, v: np.ndarray, sel: np.ndarray) -> np.ndarray:
        U = self._take(self.Ut_pairs, sel)
        va, vb = v[:, self.a], v[:, self.b]
        out = v.copy()
        out[:, self.a] = U[..., 0, 0] * va + U[..., 0, 1] * vb
        out[:, self.b] = U[..., 1, 0] * va + U[..., 1, 1] * vb
        return out

    def t_times(self, dx: np.ndarray, sel: np.ndarray, out: np.ndarray | None = None
                ) -> np.ndarray:
        Tp = self._take(self.T_pairs, sel)
        da, db = dx[:, self.a], dx[:, self.b]  # copies (fancy indexing): out may be dx
        res = np.multiply(self._take(self.Tt, sel), dx, out=out)
        res[:, self.a] = Tp[..., 0, 0] * da + Tp[..., 0, 1] * db
        res[:, self.b] = Tp[..., 1, 0] * da + Tp[..., 1, 1] * db
        return res

    def t_matrix(self, sel: np.ndarray) -> np.ndarray:
        raise NotImplementedError("the sparse path keeps T as its diagonal and 2x2 blocks")


class History:
    """The last ``PREDICTOR_POINTS`` accepted points of the current segment (ring buffer)."""

    def __init__(self, z: np.ndarray, t: float):
        self.buf = np.empty((PREDICTOR_POINTS, *z.shape))
        self.restart(z, t)

    def restart(self, z: np.ndarray, t: float) -> None:
        self.times: list[float] = []
        self.slots: list[int] = []
        self.push(z, t)

    def push(self, z: np.ndarray, t: float) -> None:
        slot = (self.slots[-1] + 1) % PREDICTOR_POINTS if self.slots else 0
        self.buf[slot] = z
        self.times = [*self.times, t][-PREDICTOR_POINTS:]
        self.slots = [*self.slots, slot][-PREDICTOR_POINTS:]

    def last(self) -> np.ndarray:
        return self.buf[self.slots[-1]]

    def predict(self, t_new: float, rows: np.ndarray) -> np.ndarray:
        """Polynomial extrapolation to ``t_new`` through the stored points (Lagrange form,
        any spacing), at ``rows``."""
        ts = self.times
        w = []
        for i, ti in enumerate(ts):
            wi = 1.0  # Python floats: the same IEEE products as numpy's, faster one by one
            for j, tj in enumerate(ts):
                if j != i:
                    wi *= (t_new - tj) / (ti - tj)
            w.append(wi)
        return compiled.extrapolate(self.buf, np.array(self.slots), np.array(w), rows)


class TrapezoidIntegrator:
    """Integrates a :class:`DynamicSystem` over a schedule of events."""

    def __init__(self, system: DynamicSystem, options: IntegratorOptions | None = None,
                 solver: LinearSolver | None = None):
        self.sys = system
        self.opt = options or IntegratorOptions()
        self.own_solver = solver is None  # a caller's solver keeps Newton in numpy
        lay = system.layout
        self.nx, self.N = lay.nx, lay.n
        self.sparse = self._use_sparse()
        self.solver = solver or (SparseLUSolver() if self.sparse else DenseBatchedSolver())
        self._iteration: IterationPattern | None = None
        self.stats = IntegrationStats()
        B = system.B
        # matrices of the working set (see _working_set): row slot[i] belongs to realisation i
        self.members = np.arange(B)
        self.slot = np.arange(B)
        self._set_mass()
        self.factor_h = np.full(B, np.nan)  # h the stored matrix was built for (per realisation)
        self.wrap = ~system.angle_stiff()
        self.angle_vec = system.angle_vector()
        self.angle_cols = np.nonzero(self.angle_vec)[0]
        # the bounds (_check_bounds): bus voltages, GSC log internal voltages
        self.v_cols = np.ascontiguousarray(lay.v_col(np.arange(lay.n_bus)), dtype=np.int64)
        self.l_cols = np.zeros(0, dtype=np.int64)
        if system.has_model("gsc"):
            self.l_cols = np.ascontiguousarray(system.model("gsc").x_idx[:, 0], dtype=np.int64)
        self.l_ceiling = float(np.log(self.opt.e_ceiling))
        ref = [c for c in self.angle_cols if c < self.nx]
        self.ref_col = ref[0] if ref else (self.angle_cols[0] if self.angle_cols.size else None)

    def _use_sparse(self) -> bool:
        """Whether the iteration matrices are sparse (``IntegratorOptions.linear_solver``):
        ``"auto"`` picks sparse above ``SPARSE_ABOVE`` variables, with the default solver."""
        choice = self.opt.linear_solver
        if choice == "sparse" and not self.own_solver:
            raise ValueError("linear_solver: 'sparse' uses its own solver; do not pass one")
        if choice == "auto":
            return self.own_solver and self.N > SPARSE_ABOVE
        return choice == "sparse"

    def _set_mass(self) -> None:
        """Mass-row rotation and kinematic reduction of the current system; (re)allocates the
        working set's matrices when the reduced order changes. The sparse path keeps ``T`` as
        its diagonal and 2x2 blocks (:class:`PairMassRows`) and does not reduce."""
        if self.sparse:
            d, pairs, blocks = self.sys.mass_pairs()
            self.reduction = None
            self.mass = (MassRows.from_diagonal(d) if pairs.size == 0
                         else PairMassRows(d, pairs, blocks))
        else:
            T = self.sys.mass_matrix()
            self.reduction = KinematicReduction(*self.sys.kinematic_states(), T, self.N)
            self.mass = MassRows(T, self.reduction.keep_x)
        self.compiled = self._use_compiled()
        self.kernel = compiled.kernel_arrays(self.sys) if self.compiled else None
        factor = getattr(self, "factor", None)
        if factor is None or (not self.sparse and factor.shape[1] != self._order()):
            self._allocate(self.members.size)

    def _use_compiled(self) -> bool:
        """Whether Newton runs in the compiled kernel (see ``IntegratorOptions.backend``);
        never with sparse matrices (the kernel stores a dense ``N x N`` inverse per
        realisation)."""
        if self.sparse:
            if self.opt.backend == "compiled":
                raise ValueError(
                    f"backend: 'compiled' stores a dense {self.N} x {self.N} inverse per "
                    "realisation and cannot run with the sparse linear solver (linear_solver="
                    f"{self.opt.linear_solver!r}, {self.N} variables; 'auto' is sparse above "
                    f"{SPARSE_ABOVE}): use backend='numpy' or 'auto', or linear_solver='dense'")
            return False
        possible = compiled.supports(self.sys) and self.mass.diagonal and self.own_solver
        if self.opt.backend == "auto" and self.N > SPARSE_ABOVE:
            return False  # "auto" never stores dense N x N inverses beyond the crossover
        if self.opt.backend == "auto" and possible and not compiled.auto_prefers(self.sys):
            return False  # small batches of machine grids: not worth a first compilation
        if self.opt.backend == "compiled" and not possible:
            raise ValueError("backend: 'compiled' needs numba, a diagonal mass matrix, the "
                             "default solver and models the kernel implements "
                             f"({sorted(compiled.SUPPORTED_MODELS)}); this system: "
                             f"{self._compiled_obstacle()}")
        return possible and self.opt.backend != "numpy"

    def _compiled_obstacle(self) -> str:
        """Why this system cannot run on the compiled kernel (for the error)."""
        if not compiled.available():
            return "numba is not installed"
        missing = compiled.unsupported_models(self.sys)
        if missing:
            return "; ".join(f"{m}: {compiled.UNSUPPORTED_WHY.get(m, 'no compiled kernel')}"
                             for m in missing)
        if not self.mass.diagonal:
            return "the mass matrix is not diagonal (rotated rows)"
        return "a caller's linear solver was given"

    def _order(self) -> int:
        return self.N if self.compiled else self.reduction.size

    def _allocate(self, b: int) -> None:
        """Matrices of a working set of ``b``: the compiled kernel's inverses, the operators
        ``G (n_r, N)`` that map a residual to the reduced Newton step (simcore.reduction), or
        the sparse LU factors (an object array)."""
        if self.sparse:
            self.factor = np.full(b, None, dtype=object)
        elif self.compiled:
            self.factor = np.zeros((b, self.N, self.N))  # inverses
        else:
            self.factor = np.zeros((b, self.reduction.size, self.N))

    # ------------------------------------------------------------- residual and matrix
    def _split(self, z: np.ndarray):
        return z[:, : self.nx], z[:, self.nx :]

    def _residual(self, z, x0, fterm, h, sel):
        """Residual of the step equations and the rotated ``f`` at ``z``:
        ``[U^T T (x - x0) - c U^T f - fterm, g]`` (b, N), built in one buffer."""
        x, y = self._split(z)
        f, g = self.sys.residual(x, y, sel)
        self.stats.residual_calls += 1
        mass = self.mass
        if mass.Ut is None:  # diagonal T: the same arithmetic in one compiled pass
            r = np.empty((x.shape[0], self.N))
            trapezoid_residual(x, x0, mass.t_diagonal(sel), mass.row_factor(h, sel), f, fterm,
                               g, r)
            return r, f
        fr = self.mass.rotate(f, sel)
        rx = x - x0
        self.mass.t_times(rx, sel, out=rx)
        rx -= self.mass.row_factor(h, sel) * fr
        rx -= fterm
        return np.concatenate([rx, g], axis=1), fr

    def _refresh(self, z, h, sel):
        if self.sparse:
            return self._refresh_sparse(z, h, sel)
        x, y = self._split(z)
        J = self.sys.jacobian_dense(x, y, sel)
        nx = self.nx
        neg_cf = -self.mass.row_factor(h, sel)[:, :, None]
        if self.mass.Ut is None:  # the f rows in place: -c J_f + [T, 0]
            np.multiply(neg_cf, J[:, :nx, :], out=J[:, :nx, :])
            J[:, :nx, :nx] += self.mass.t_matrix(sel)
        else:
            top = neg_cf * self.mass.rotate(J[:, :nx, :], sel)
            top[:, :, :nx] += self.mass.t_matrix(sel)
            J[:, :nx, :] = top
        A_r, A_k = self.reduction.reduce_matrix(J, h)
        self.factor[self.slot[sel]] = self.reduction.operator(self.solver.factorize(A_r), A_k)
        self.factor_h[sel] = h
        self.stats.jacobian_updates += sel.size

    def _refresh_sparse(self, z, h, sel):
        """The sparse iteration matrices of ``sel``: Jacobian values assembled into the CSC
        array (simcore.sparse), ``f`` rows scaled and ``T`` added in place, one LU each."""
        x, y = self._split(z)
        pairs = getattr(self.mass, "pairs", None)
        J = self.sys.jacobian_sparse(x, y, sel, pairs)
        if self._iteration is None or self._iteration.pattern is not J.pattern:
            self._iteration = IterationPattern(J.pattern, self.nx)
        mass = self.mass
        extra = () if pairs is None else (mass._take(mass.Ut_pairs, sel),
                                          mass._take(mass.T_pairs, sel))
        data = self._iteration.assemble(J.data, -mass.row_factor(h, sel),
                                        mass.t_diagonal(sel), *extra)
        self.factor[self.slot[sel]] = self.solver.factorize(J.pattern, data)
        self.factor_h[sel] = h
        self.stats.jacobian_updates += sel.size

    def _solve(self, G: np.ndarray, r: np.ndarray, h: float) -> np.ndarray:
        """Newton step ``A^-1 r`` (full vector) through the reduced operator ``G`` (or the
        sparse factors: no reduction there)."""
        if self.sparse:
            return self.solver.solve(G, r)
        return self.reduction.expand_step(self.solver.solve(G, r), r, h)

    def _fterm(self, fr_n: np.ndarray, h: float, sel: np.ndarray) -> np.ndarray:
        return self.mass.f_weight(h, sel) * fr_n

    # ------------------------------------------------------------- one step
    def _newton(self, z_guess, x0, fterm, h, sel, skip=None):
        """Solve one step for realisations ``sel`` (except ``skip``); returns (z, fr, ok)."""
        if self.compiled:
            return self._newton_compiled(z_guess, x0, fterm, h, sel, skip)
        with np.errstate(all="ignore"):  # skipped (failed) realisations may hold NaN
            return self._newton_impl(z_guess, x0, fterm, h, sel, skip)

    def _newton_compiled(self, z_guess, x0, fterm, h, sel, skip):
        opt = self.opt
        b = sel.size
        z = np.ascontiguousarray(z_guess, dtype=float).copy()
        fr_out = np.empty((b, self.nx))
        ok = np.zeros(b, dtype=bool)
        skip = np.zeros(b, dtype=bool) if skip is None else np.ascontiguousarray(skip)
        counts = np.zeros(3, dtype=np.int64)
        alg = self.mass.alg
        compiled.newton(
            z, np.ascontiguousarray(x0), np.ascontiguousarray(fterm), float(h),
            np.ascontiguousarray(sel, dtype=np.int64), skip, self.slot, self.factor,
            self.factor_h, opt.newton_tol, opt.max_newton, opt.max_refresh,
            opt.refresh_ratio, REFRESH_EVERY, DIVERGED, self.kernel.args(),
            self.mass.Tt, alg, fr_out, ok, counts)
        self.stats.newton_iterations += int(counts[0])
        self.stats.jacobian_updates += int(counts[1])
        self.stats.residual_calls += int(counts[2])  # as many passes as the slowest needed
        return z, fr_out, ok

    def _newton_impl(self, z_guess, x0, fterm, h, sel, skip):
        opt = self.opt
        b = sel.size
        z = z_guess.copy()
        fr_out = np.zeros((b, self.nx))
        # ok; matrix built at the current iterate; a fresh matrix is due (set by newton_rules)
        ok, exact, refresh = np.zeros((3, b), dtype=bool)
        act = np.ones(b, dtype=bool) if skip is None else ~skip  # still iterating
        # iterations done on the current matrix and in all; fresh matrices in this step
        # (stale ones excluded)
        age, iters, refreshes = np.zeros((3, b), dtype=np.int64)
        stale = ~(np.abs(self.factor_h[sel] - h) <= 1e-9 * max(h, 1e-300)) & act
        if np.any(stale):
            self._refresh(z[stale], h, sel[stale])
            exact[stale] = True
        prev, norm_buf = np.full((2, b), np.inf)
        bad_buf = np.empty(b, dtype=bool)
        whole = b == self.members.size  # sel is the working set (alive positions are sorted)
        n_act = int(np.count_nonzero(act))
        while n_act:
            if n_act >= GATHER_BELOW * b:
                # evaluate everybody (no gather), apply the updates of the active ones only
                r, fr = self._residual(z, x0, fterm, h, sel)
                # the update is dz = -step: z - step is z + dz exactly, without the negation
                step = self._solve(self.factor if whole else self.factor[self.slot[sel]], r, h)
                norm, bad = norm_buf, bad_buf
                apply_update(z, step, act, DIVERGED, norm, bad)  # bad: diverged or NaN
                if act.all():
                    fr_out = fr  # a fresh array of this call
                else:
                    np.copyto(fr_out, fr, where=act[:, None])
            else:
                idx = np.nonzero(act)[0]
                gsel = sel[idx]
                r, fr = self._residual(z[idx], x0[idx], fterm[idx], h, gsel)
                dz = -self._solve(self.factor[self.slot[gsel]], r, h)
                norm = np.full(b, np.inf)
                norm[idx] = row_max(np.abs(dz))
                bad = ~(norm <= DIVERGED)
                z[idx] += np.where(bad[idx, None], 0.0, dz)
                fr_out[idx] = fr
            self.stats.newton_iterations += n_act
            # converged when the error left after this update, estimated from the contraction
            # rate on the same matrix (theta / (1 - theta) |dz|), is below the tolerance; large
            # grids: round-off keeps |dz| above 1e-12 (the stall rule). The rules, compiled:
            # simcore.step_kernels (this runs under np.errstate(all="ignore"), see _newton)
            n_act, n_refresh = newton_rules(
                norm, bad, act, age, iters, refreshes, exact, prev, ok, refresh,
                opt.newton_tol, opt.max_newton, opt.max_refresh, opt.refresh_ratio,
                REFRESH_EVERY, self.N > SPARSE_ABOVE, STALL_RATIO, STALL_TOL)
            if n_refresh:
                self._refresh(z[refresh], h, sel[refresh])
        return z, fr_out, ok

    # ------------------------------------------------------------- driver
    def run(self, events: list[Event] = (), observers: list[Observer] = (),
            z0: np.ndarray | None = None, skip: np.ndarray | None = None) -> IntegrationResult:
        """Integrate from ``z0`` (default: the system's initial point) to ``t_end``.

        ``skip (B,)`` marks realisations not to integrate: they are reported failed with the
        reason ``FAIL_SKIPPED`` and cost (almost) nothing."""
        opt, sys = self.opt, self.sys
        B = sys.B
        events = validate_events(list(events), opt.t_end)
        z = np.concatenate([sys.x0, sys.y0], axis=1) if z0 is None else z0.copy()
        if self.members.size != B:  # a previous run compacted the working set
            self.members, self.slot = np.arange(B), np.arange(B)
            self._allocate(B)
            self.factor_h[:] = np.nan
        failed = np.zeros(B, dtype=bool) if skip is None else np.asarray(skip, bool).copy()
        reason = np.where(failed, FAIL_SKIPPED, FAIL_NONE).astype(object)
        fail_time = np.where(failed, 0.0, np.nan)
        offset = np.zeros(B)
        all_idx = np.arange(B)
        f0, _ = sys.residual(z[:, : self.nx], z[:, self.nx :], all_idx)
        fr_n = self.mass.rotate(f0, all_idx)
        for ob in observers:
            ob.start(0.0, z, offset)
        t = 0.0
        h = opt.dt
        history = History(z, t)
        bounds = [ev.time for ev in events] + [opt.t_end]
        ev_i = 0
        for t_stop in bounds:
            while t < t_stop - 1e-12 * max(1.0, t_stop):
                remaining = t_stop - t
                if opt.adaptive:
                    h_try = min(h, remaining, opt.dt_max)
                else:
                    n_left = max(1, int(np.ceil(remaining / opt.dt - 1e-9)))
                    h_try = remaining / n_left
                alive = np.nonzero(~failed)[0]
                if alive.size == 0:
                    t = t_stop
                    break
                alive = self._working_set(alive)  # failed members are carried, masked
                z_guess = history.predict(t + h_try, alive)
                x0 = z[alive, : self.nx]
                fterm = self._fterm(fr_n[alive], h_try, alive)
                z_new, fr_new, ok = self._newton(z_guess, x0, fterm, h_try, alive,
                                                 skip=failed[alive])
                if opt.adaptive:
                    err = self._error_estimate(z_new[ok], z_guess[ok], alive[ok])
                    if err > 1.0 and h_try > opt.dt_min:
                        h = max(opt.dt_min, h_try * max(0.2, 0.9 * err ** (-1 / 3)))
                        self.stats.rejected += 1
                        continue
                    h = min(opt.dt_max, h_try * min(2.0, 0.9 * max(err, 1e-10) ** (-1 / 3)))
                t_new = t + h_try
                self._accept(z, fr_n, z_new, fr_new, ok, alive, failed, reason, fail_time,
                             t_new)
                z_prev = history.last()  # observers read it before _wrap_angles shifts it
                for ob in observers:
                    ob.step(t, t_new, z_prev, z, offset, ~failed)
                self._wrap_angles(z, offset, history)
                history.push(z, t_new)
                t = t_new
                self.stats.steps += 1
            if ev_i < len(events) and abs(t - events[ev_i].time) < 1e-9:
                self._apply_event(events[ev_i], z, fr_n, failed, reason, fail_time, observers,
                                  offset, t)
                history.restart(z, t)
                ev_i += 1
        return IntegrationResult(opt.t_end, z, failed, reason, fail_time, self.stats)

    def _working_set(self, alive: np.ndarray) -> np.ndarray:
        """The realisations a step works on: the members of the working set, which holds the
        alive ones and, masked, those that failed since it was last compacted (carrying them
        costs less than gathering every array at every iteration). It is compacted to ``alive``
        when more than ``COMPACT_ABOVE`` of it has failed; the matrices move with it."""
        if alive.size < (1.0 - COMPACT_ABOVE) * self.members.size:
            self.factor = self.factor[self.slot[alive]]
            self.slot[:] = -1
            self.slot[alive] = np.arange(alive.size)
            self.members = alive
        return self.members

    def _error_estimate(self, z_corr, z_pred, sel) -> float:
        """Largest weighted local error over the batch (differential variables)."""
        if z_corr.shape[0] == 0:
            return 0.0
        diff = ~self.mass.alg[sel]
        scale = self.opt.atol + self.opt.rtol * np.abs(z_corr[:, : self.nx])
        est = np.abs(z_corr[:, : self.nx] - z_pred[:, : self.nx]) / 6.0 / scale
        return float(np.max(np.where(diff, est, 0.0)))

    def _accept(self, z, fr_n, z_new, fr_new, ok, alive, failed, reason, fail_time, t):
        ok = ok & ~failed[alive]
        good = alive[ok]
        bad = alive[~ok]
        if alive.size == z.shape[0] and good.size == alive.size:  # every row, in order
            np.copyto(z, z_new)
            np.copyto(fr_n, fr_new)
        elif alive.size == z.shape[0]:  # a masked copy, no gather
            np.copyto(z, z_new, where=ok[:, None])
            np.copyto(fr_n, fr_new, where=ok[:, None])
        else:
            z[good] = z_new[ok]
            fr_n[good] = fr_new[ok]
        self._mark(bad, FAIL_NEWTON, failed, reason, fail_time, t)
        self._check_bounds(z, good, failed, reason, fail_time, t)

    def _check_bounds(self, z, idx, failed, reason, fail_time, t):
        zz = z if idx.size == z.shape[0] else z[idx]  # idx is sorted: all rows, in order
        nan, low, high = flags = np.empty((3, idx.size), dtype=bool)
        if bound_flags(zz, self.v_cols, self.l_cols, self.opt.v_floor, self.l_ceiling, *flags):
            self._mark(idx[nan], FAIL_NAN, failed, reason, fail_time, t)
            self._mark(idx[low], FAIL_VFLOOR, failed, reason, fail_time, t)
            self._mark(idx[high], FAIL_ECEIL, failed, reason, fail_time, t)

    @staticmethod
    def _mark(idx, why, failed, reason, fail_time, t):
        if idx.size == 0:
            return
        idx = idx[~failed[idx]]
        failed[idx] = True
        reason[idx] = why
        fail_time[idx] = t

    def _wrap_angles(self, z, offset, history):
        if self.ref_col is not None:
            wrap_angles(z, self.ref_col, self.wrap, self.angle_cols, offset, history.buf,
                        np.array(history.slots))

    def _apply_event(self, event, z, fr_n, failed, reason, fail_time, observers, offset, t):
        z_before = z.copy()
        event.apply(self.sys)
        self._set_mass()
        self.wrap = ~self.sys.angle_stiff()
        self.factor_h[:] = np.nan  # the system changed: every matrix is stale
        alive = np.nonzero(~failed)[0]
        if alive.size:
            x0 = z[alive, : self.nx]
            fterm = np.zeros((alive.size, self.nx))
            z_new, fr_new, ok = self._newton(z[alive], x0, fterm, 0.0, alive)
            self._accept(z, fr_n, z_new, fr_new, ok, alive, failed, reason, fail_time, t)
            # the algebraic rows of f were solved; recompute f at the new point for the next step
            good = alive[ok & ~failed[alive]]
            if good.size:
                f, _ = self.sys.residual(z[good, : self.nx], z[good, self.nx :], good)
                fr_n[good] = self.mass.rotate(f, good)
        self.factor_h[:] = np.nan
        for ob in observers:
            ob.step(t, t, z_before, z, offset, ~failed)
