"""Sparse small-signal analysis: the modes criteria 2 and 3 need, without a dense state matrix.

Pencil: ``E z' = J z`` with ``z = (x, y)``, ``J = [[fx, fy], [gx, gy]]`` and
``E = blockdiag(T, 0)`` (sparse). Three exact, sparse steps turn it into an operator:

1. **Structural zero mode** (no angle stiffness): the uniform angle shift ``n`` (1 at every
   device and bus angle) has ``J n = 0``. With a reference device angle ``r`` (``n_r != 0``,
   ``w_r != 0`` for ``w = E n``) substitute ``z = P xi`` (``P = I`` except column ``r`` = ``n``)
   and take row combinations ``Q = I - (w / w_r - e_r) e_r^T`` (for a kinematic reference:
   subtract its row ``delta_r' = Omega_b (omega_r - 1)`` from the other device angles' rows).
   Column ``r`` of ``Q J P`` is ``Q J n = 0`` and of ``Q E P`` is ``w_r e_r``: the pencil is block
   triangular, and dropping row and column ``r`` removes exactly the zero eigenvalue (angles
   are then relative to the reference). Nothing is guessed from the spectrum.
2. **Differential coordinates**: ``T`` is block diagonal with small blocks (one per state or per
   converter ``M``); a per-block SVD ``T = U S V^T`` gives sparse ``U, V``. In the coordinates
   ``xi = V^T x`` (rows rotated by ``U^T``) ``E`` is diagonal ``(s_d, 0)``; the coordinates with
   ``s_d > SINGULAR_TOL max(1, |T|)`` are differential (``d``), the rest algebraic (``a``, with
   ``y``). The reduced state matrix ``A = S_d^{-1} (J_dd - J_da J_aa^{-1} J_ad)`` is the dense
   path's ``A`` (same rank rule) but is never formed.
3. **Operators**: ``A u`` costs one solve with the sparse LU of ``J_aa``; ``(A - p)^{-1} u`` is
   the ``d`` part of ``(J~ - p E~)^{-1} [S_d u; 0]`` (one sparse LU of the whole pencil at ``p``;
   its transpose solve gives ``(A^T - p)^{-1}``).

Size: where ``A`` has at most ``DENSE_BELOW`` coordinates, its dense eig (``A`` formed with the
sparse LU of ``J_aa``) gives every mode: measured, it is faster than the search on every grid
tried (docs/model.md); where only eigenvalues are wanted and ``A`` has the structure of
undamped or uniformly damped swing equations (classical machines), from a problem of half the
size (:mod:`simcore.eig_second_order`). Above, or forced (``compute_modes(dense_below=0)``),
the **search** (ARPACK through ``scipy.sparse.linalg``) finds the modes criteria 2 and 3 need,
the rightmost (``max Re``), the fastest decay (``max(-Re)``) and the fastest oscillation
(``max |Im|``):

1. ``'LM'`` on ``A`` (``K_OUTER`` modes): every mode with ``|lambda| > R``, ``R`` the smallest
   modulus returned (the *outer radius*), is among them; shift-invert at 0 adds the ``K_NEAR``
   modes nearest the origin.
2. **Covering**: the regions beyond the extremes found, ``Re > max Re``, ``Re < -max(-Re)``,
   ``Im > max |Im|`` (upper half plane; the spectrum is symmetric), inside ``|lambda| <= R``,
   are tiled by squares (a quadtree, one root per region). A square is done when it lies in a
   disc of one of two kinds, each from one sparse LU of the pencil at its centre ``p``:

   - *k nearest*: shift-invert Arnoldi on ``(A - p)^-1`` returns the ``k`` largest
     ``|1 / (lambda - p)|``: every mode closer to ``p`` than the ``k``-th is among them (``k``:
     the known modes near the square plus ``K_SPARE``); its modes are added to the found ones;
   - *eigenvalue-free* (far from every known mode): ``|lambda - p| >= sigma_min(A - p) =
     1 / ||(A - p)^-1||_2`` for every eigenvalue, the norm from Lanczos on ``R^H R``.

   Otherwise it is split in four (the two kinds alternate down the tree: a norm disc is too
   small next to unknown modes, Arnoldi slow far from all of them); squares no longer beyond
   the (moving) extremes, or outside ``|lambda| <= R``, drop out.
3. The modes that set the three extremes are polished (inverse iteration next to each,
   Rayleigh quotient).

What is guaranteed: every returned value is an eigenvalue of ``A`` (Ritz value of an exact
transform, to the ARPACK tolerance ``COVER_TOL``; the extremes polished to round-off); and no
mode is missing beyond the extremes returned, *provided* each ARPACK run returned the largest
``|nu|`` it reports converged (fixed start vector: reproducible) and each Lanczos norm is the
norm to ``NORM_TOL`` (its radius is taken at ``NORM_SAFETY`` of it): the union of the discs
and ``|lambda| > R`` then covers the three regions (``SparseModes.search`` keeps the discs;
tests check them against known spectra). A search that needs more than ``MAX_SHIFTS`` discs,
or an ARPACK run on ``A`` that does not converge, falls back to the dense eig of ``A``
(``fallback``, with ``fallback_reason``): the verdict never rests on an unfinished search.
Cost: the search finds every mode near the boundaries of those regions (the covering cannot
skip them), so spectra with many modes close to the rightmost one (lightly damped modes along
the imaginary axis, as the paper's log-uniform draws give) cost many discs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.sparse.csgraph import connected_components

from simcore import klu
from simcore.dae import Block
from simcore.eig_second_order import second_order_eigvals

SINGULAR_TOL = 1e-12  # as the dense path: s > tol * max(1, |T|) is differential
ZERO_MODE_TOL = 1e-8  # |J n| / max(1, |J|) above this: the angle shift is not a null vector
K_OUTER = 16  # 'LM' modes of A: every mode beyond the smallest of them in modulus is known
K_NEAR = 12  # shift-invert modes nearest the origin (first rightmost candidates)
K_SPARE = 4  # modes asked at a shift beyond the known ones near it
K_SHIFT_MAX = 64  # most modes asked at one shift
K_SPLIT = 24  # a square near more known modes than this is split before any shift
EXTREME_MARGIN = 1e-10  # the regions start this far (relative) beyond the extremes found
NEAR_FACTOR = 1.25  # known modes within this many circumradii count as near a square
MAX_SHIFTS = 400  # discs per realisation before the dense fallback
COVER_TOL = 1e-10  # ARPACK tolerance of the covering runs (the extremes are then polished)
COVER_RESTARTS = 60  # restarts of a covering run before its square is split
DISC_SHRINK = 1e-6  # discs and the outer radius are trusted up to this relative margin
NORM_TOL = 1e-3  # Lanczos tolerance of ||(A - p)^-1||^2
NORM_SAFETY = 0.9  # the eigenvalue-free radius: this fraction of 1 / ||(A - p)^-1||_2
NCV_EXTRA = 24  # Arnoldi basis: at least k + this many vectors
SAME_MODE = 1e-8  # found values this close (relative) are one mode
POLISH_BAND = 1e-6  # modes this close (relative to |lambda|) to an extreme are polished
MAX_RESTARTS = 300  # ARPACK restarts per call
ARPACK_TOL = 1e-12  # relative residual of the Ritz values
SEED = 20261217
VECTOR_MODES = 12  # sparse: participation of this many rightmost modes (one LU each)
DENSE_VECTORS = 400  # dense eig with all vectors up to this size of A
DENSE_BELOW = 10000  # reduced size up to which the dense eig of A is used (measured, docs/model.md)


def to_csc(blocks: list[Block], b: int, n: int) -> sp.csc_matrix:
    """Realisation ``b`` of Jacobian (or mass) blocks as an ``n x n`` CSC matrix (COO -> CSC,
    duplicates summed)."""
    if not blocks:
        return sp.csc_matrix((n, n))
    rows = np.concatenate([blk.rows for blk in blocks])
    cols = np.concatenate([blk.cols for blk in blocks])
    vals = np.concatenate([np.asarray(blk.values)[b] for blk in blocks])
    return sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsc()


@dataclass(frozen=True)
class SparseModes:
    """The computed modes of one realisation."""

    eigenvalues: np.ndarray  # (m,) complex, 1/s, sorted by descending real part
    right: np.ndarray  # (nx, m) right vectors on the original states
    left: np.ndarray  # (nx, m) left vectors on the original states (l^T A = lambda l^T)
    zero_mode_removed: bool
    n_total: int  # finite modes of the pencil after the removal (dense would return this many)
    fallback: bool  # True: the search failed, all modes from a dense eig of A
    fallback_reason: str = ""  # why it fell back ("" when it did not)
    search: SearchLog | None = None  # shifts, solves and covering discs (None: dense of A)


class Pencil:
    """The reduced pencil of one realisation (steps 1 and 2 of the module docstring) and its
    operators (step 3)."""

    def __init__(self, J: sp.csc_matrix, T: sp.csc_matrix, n_vec: np.ndarray, deflate: bool):
        N, nx = J.shape[0], T.shape[0]
        self.N, self.nx = N, nx
        self.J_orig = J
        self.removed = False
        self.ref = -1
        keep = np.arange(N)
        E = sp.block_diag([T, sp.csc_matrix((N - nx, N - nx))], format="csc")
        if deflate:
            self.removed, self.ref, self._w, J = _deflate(J, E, n_vec, nx)
        if self.removed:
            self._E_row_ref = E[self.ref][:, np.delete(np.arange(N), self.ref)]
            col = sp.csc_matrix(np.where(np.arange(N) == self.ref, 0.0,
                                         self._w / self._w[self.ref])[:, None])
            E = (E - col @ E[self.ref]).tocsc()
            keep = np.delete(np.arange(N), self.ref)
            J = J[keep][:, keep].tocsc()
            E = E[keep][:, keep].tocsc()
        self.n_vec = n_vec
        self.keep = keep  # original positions of the pencil's coordinates
        nxr = nx - int(self.removed)
        Tr = E[:nxr, :nxr].tocsc()
        U, s, V = _block_svd(Tr)
        scale = max(1.0, float(np.abs(Tr).max()) if Tr.nnz else 0.0)
        diff = s > SINGULAR_TOL * scale
        d, a = np.nonzero(diff)[0], np.nonzero(~diff)[0]
        eye_y = sp.identity(J.shape[0] - nxr, format="csc")
        Ut = sp.block_diag([U.T, eye_y], format="csc")
        Vf = sp.block_diag([V, eye_y], format="csc")
        Jt = (Ut @ J @ Vf).tocsc()
        order = np.concatenate([d, a, np.arange(nxr, J.shape[0])])
        self._order, self._V = order, V
        self.K = Jt[order][:, order].tocsc()
        self.nd = d.size
        self.s_d = s[d]
        self.e_diag = np.concatenate([self.s_d, np.zeros(self.K.shape[0] - self.nd)])
        self.Vd = V[:, d].tocsc()  # (nxr, nd): differential coordinates on the kept states
        self.J_dd = self.K[: self.nd, : self.nd].tocsc()
        self.J_da = self.K[: self.nd, self.nd :].tocsc()
        self.J_ad = self.K[self.nd :, : self.nd].tocsc()
        self.J_aa = self.K[self.nd :, self.nd :].tocsc()
        self.solves = 0  # sparse solves so far

    @cached_property
    def _lu_aa(self):
        """SuperLU of ``J_aa`` (None without algebraic coordinates), made on first use (the
        dense path forms ``A`` without it)."""
        return sla.splu(self.J_aa) if self.J_aa.shape[0] else None

    def _count(self) -> None:
        self.solves += 1

    # ------------------------------------------------------------------ operators
    def a_matvec(self, u: np.ndarray) -> np.ndarray:
        """``A u`` (one solve with ``J_aa``)."""
        self._count()
        w = _solve(self._lu_aa, np.asarray(self.J_ad @ u)) if self._lu_aa else 0.0
        out = self.J_dd @ u - (self.J_da @ w if self._lu_aa else 0.0)
        return out / self.s_d

    def a_operator(self) -> sla.LinearOperator:
        return sla.LinearOperator((self.nd, self.nd), matvec=self.a_matvec, dtype=float)

    def shift_lu(self, p: complex):
        """Sparse LU of ``J~ - p E~`` (complex where ``p`` is)."""
        M = self.K - p * sp.diags(self.e_diag, format="csc")
        return sla.splu(M.tocsc())

    def resolvent(self, lu, p: complex, trans: str = "N"):
        """``u -> (A - p)^{-1} u`` (``trans='T'``: ``(A^T - p)^{-1}``) from ``shift_lu(p)``."""
        nd, n = self.nd, self.K.shape[0]

        def apply(u):
            self._count()
            rhs = np.zeros(n, dtype=np.result_type(u.dtype, np.asarray(p).dtype))
            if trans == "N":
                rhs[:nd] = self.s_d * u
                return _solve(lu, rhs)[:nd]
            rhs[:nd] = u
            return self.s_d * _solve(lu, rhs, "T")[:nd]

        return apply

    def dense_a(self) -> np.ndarray:
        """``A`` formed densely from a sparse LU of ``J_aa``: every mode up to ``DENSE_BELOW``
        coordinates, and the search's fallback."""
        a = self.J_dd.toarray()
        if self.J_aa.shape[0]:
            # only the coordinates that reach the algebraic rows need a solve (e.g. a machine's
            # angle, not its speed); every column in one call, by KLU where it imports (a
            # third faster than SuperLU on ACTIVSg2000)
            cols = np.flatnonzero(np.diff(self.J_ad.indptr))
            if cols.size:
                rhs = self.J_ad[:, cols].toarray()
                X = klu.solve_columns(self.J_aa, rhs) if klu.available() else None
                if X is None:  # no kvxopt, or singular for KLU: SuperLU decides
                    X = self._lu_aa.solve(rhs)
                a[:, cols] -= self.J_da @ X
        return a / self.s_d[:, None]

    # ------------------------------------------------------------------ vectors
    def state_vectors(self, r_d: np.ndarray, l_d: np.ndarray, lam: np.ndarray):
        """Right and left vectors on the original states from those of ``A`` (``(nd, m)``).

        Right: the differential part through ``V_d`` (as the dense path); with the zero mode
        removed the reference angle's coordinate follows from the pencil's row ``r`` and every
        angle gets it added (``z = P xi``). Left: through ``V_d``; the reference's entry makes
        the vector orthogonal to the angle shift (``l^T n = 0`` for ``lambda != 0``)."""
        nxr = self.nx - int(self.removed)
        rx_k = self.Vd @ r_d  # (nxr, m) on the kept states
        lx_k = self.Vd @ l_d
        rx = np.zeros((self.nx, r_d.shape[1]), dtype=complex)
        lx = np.zeros_like(rx)
        states_kept = self.keep[:nxr]
        rx[states_kept] = rx_k
        lx[states_kept] = lx_k
        if self.removed:
            full = self._pencil_vectors(r_d)  # (N - 1, m) in the deflated coordinates
            row_j = self.J_orig[self.ref][:, self.keep]
            w = self._w
            jr = np.asarray(row_j @ full).ravel()
            er = np.asarray(self._E_row_ref @ full).ravel()
            xi_r = (jr - lam * er) / (lam * w[self.ref])
            n_x = self.n_vec[: self.nx]
            rx += n_x[:, None] * xi_r[None, :]
            rx[self.ref] = n_x[self.ref] * xi_r
            others = np.ones(self.nx, dtype=bool)
            others[self.ref] = False
            lx[self.ref] = -(n_x[others] @ lx[others]) / n_x[self.ref]
        return rx, lx

    def _pencil_vectors(self, r_d: np.ndarray) -> np.ndarray:
        """Full pencil vectors ``(x, y)`` in the deflated coordinates from ``xi_d``."""
        w = _solve(self._lu_aa, -np.asarray(self.J_ad @ r_d)) if self._lu_aa else None
        nxr = self.nx - int(self.removed)
        xi = np.vstack([r_d, w]) if w is not None else r_d
        inv = np.empty_like(self._order)
        inv[self._order] = np.arange(self._order.size)
        xi = xi[inv]  # back to (xi_x in SVD coordinates, y)
        x = self._V @ xi[:nxr]
        return np.vstack([x, xi[nxr:]])


def _solve(lu, rhs: np.ndarray, trans: str = "N") -> np.ndarray:
    """``lu.solve`` that also takes a complex right-hand side with a real factorisation."""
    try:
        return lu.solve(rhs, trans=trans)
    except TypeError:
        return lu.solve(rhs.real.copy(), trans=trans) + 1j * lu.solve(rhs.imag.copy(),
                                                                      trans=trans)


def _deflate(J, E, n_vec, nx):
    """``(removed, r, w, Q J)`` of step 1 (``w = E n``), or ``(False, -1, None, J)`` where
    ``J n != 0`` (some element fixes the angle reference) or no device angle can be the
    reference."""
    jn = J @ n_vec
    jmax = float(np.abs(J).max()) if J.nnz else 0.0
    if np.abs(jn).max(initial=0.0) > ZERO_MODE_TOL * max(1.0, jmax):
        return False, -1, None, J
    w = E @ n_vec
    cand = np.nonzero((n_vec[:nx] != 0) & (w[:nx] != 0))[0]
    if cand.size == 0:
        return False, -1, None, J
    r = int(cand[np.argmax(np.abs(w[cand]) * np.abs(n_vec[cand]))])
    wt = w / w[r]
    wt[r] = 0.0
    col = sp.csc_matrix(wt[:, None])
    return True, r, w, (J - col @ J[r]).tocsc()


def _block_svd(T: sp.csc_matrix):
    """``T = U diag(s) V^T`` with ``U, V`` block diagonal over the connected blocks of ``T``."""
    n = T.shape[0]
    if n == 0:
        return sp.csc_matrix((0, 0)), np.zeros(0), sp.csc_matrix((0, 0))
    pattern = (abs(T) + abs(T.T)).tocsr()
    _, label = connected_components(pattern, directed=False)
    dense_rows, dense_cols, u_vals, v_vals = [], [], [], []
    s = np.zeros(n)
    Td = T.tocsr()
    order = np.argsort(label, kind="stable")
    bounds = np.flatnonzero(np.diff(label[order])) + 1
    comps = np.split(order, bounds)
    by_size: dict[int, list[np.ndarray]] = {}
    for c in comps:
        by_size.setdefault(c.size, []).append(c)
    for size, group in by_size.items():
        idx = np.stack(group)  # (g, size)
        blocks = np.stack([Td[c][:, c].toarray() for c in group]) if size > 1 else \
            np.asarray(Td[idx[:, 0], idx[:, 0]]).reshape(-1, 1, 1)
        u, sv, vt = np.linalg.svd(blocks)
        s[idx] = sv
        rr = np.repeat(idx, size, axis=1).ravel()  # row index of entry (i, j) in the block
        cc = np.tile(idx, (1, size)).ravel()
        dense_rows.append(rr)
        dense_cols.append(cc)
        u_vals.append(u.reshape(len(group), -1).ravel())
        v_vals.append(np.swapaxes(vt, 1, 2).reshape(len(group), -1).ravel())
    rows, cols = np.concatenate(dense_rows), np.concatenate(dense_cols)
    U = sp.csc_matrix((np.concatenate(u_vals), (rows, cols)), shape=(n, n))
    V = sp.csc_matrix((np.concatenate(v_vals), (rows, cols)), shape=(n, n))
    return U, s, V


# ---------------------------------------------------------------------- modes
class EigenSolveError(RuntimeError):
    """ARPACK did not converge, or the covering needed more shifts than allowed."""


def _arpack(op: sla.LinearOperator, k: int, which: str, v0: np.ndarray, tol: float = ARPACK_TOL,
            restarts: int = 0):
    """Converged eigenpairs of ``op``; on non-convergence ``ncv`` is doubled (twice), then
    :class:`EigenSolveError` (at once where ``restarts`` caps the restarts)."""
    n = op.shape[0]
    k = min(k, n - 2)
    ncv = min(n - 1, max(2 * k + 1, k + NCV_EXTRA))
    for _ in range(1 if restarts else 3):
        try:
            return sla.eigs(op, k=k, which=which, v0=v0.astype(op.dtype), ncv=ncv, tol=tol,
                            maxiter=restarts or MAX_RESTARTS)
        except sla.ArpackError:  # no convergence, or no shifts could be applied (info = 3)
            if ncv >= n - 1:
                break
            ncv = min(n - 1, 2 * ncv)
    raise EigenSolveError(f"ARPACK '{which}' did not converge (k = {k}, ncv = {ncv}, n = {n})")


class _Found:
    """Eigenpairs found so far (deduplicated, conjugates completed)."""

    def __init__(self, nd: int):
        self.lam = np.zeros(0, dtype=complex)
        self.vec = np.zeros((nd, 0), dtype=complex)

    def add(self, lam: np.ndarray, vec: np.ndarray) -> int:
        """Add pairs not yet present; returns how many were new."""
        new = 0
        for j in np.argsort(-lam.real):
            for val, v in ((lam[j], vec[:, j]), (np.conj(lam[j]), np.conj(vec[:, j]))):
                if not np.isfinite(val):
                    continue
                tol = SAME_MODE * max(1.0, abs(val))
                if self.lam.size and np.min(np.abs(self.lam - val)) <= tol:
                    continue
                self.lam = np.append(self.lam, val)
                self.vec = np.column_stack([self.vec, v])
                new += 1
        return new

    def extremes(self) -> tuple[float, float, float]:
        """``(max Re, max(-Re), max |Im|)`` of the modes found."""
        return (float(self.lam.real.max()), float((-self.lam.real).max()),
                float(np.abs(self.lam.imag).max()))


@dataclass
class _Square:
    """``[x0, x0 + side] x [y0, y0 + side]`` in the closed upper half plane (1/s)."""

    x0: float
    y0: float
    side: float
    arnoldi: bool = False  # its parent's eigenvalue-free disc was too small: ask Arnoldi

    @property
    def centre(self) -> complex:
        return complex(self.x0 + self.side / 2, self.y0 + self.side / 2)

    @property
    def circumradius(self) -> float:
        return self.side / np.sqrt(2.0)

    def children(self, arnoldi: bool = False) -> list[_Square]:
        h = self.side / 2
        return [_Square(self.x0 + i * h, self.y0 + j * h, h, arnoldi)
                for i in (0, 1) for j in (0, 1)]

    def needed(self, radius: float, ext: tuple[float, float, float]) -> bool:
        """Whether the square meets ``{|lambda| <= radius}`` and one of the regions beyond the
        extremes ``ext`` (each moved out by ``EXTREME_MARGIN``): ``Re > max Re``,
        ``Re < -max(-Re)``, ``Im > max |Im|``."""
        x1, y1 = self.x0 + self.side, self.y0 + self.side
        dx = max(self.x0, 0.0, -x1)
        if np.hypot(dx, max(self.y0, 0.0)) > radius:
            return False
        re_max, neg_re_max, im_max = (v + EXTREME_MARGIN * max(1.0, abs(v)) for v in ext)
        return x1 > re_max or self.x0 < -neg_re_max or y1 > im_max

    def inside(self, c: complex, r: float) -> bool:
        """Whether the closed square lies in the open disc ``|lambda - c| < r``."""
        dx = max(abs(self.x0 - c.real), abs(self.x0 + self.side - c.real))
        dy = max(abs(self.y0 - c.imag), abs(self.y0 + self.side - c.imag))
        return bool(np.hypot(dx, dy) < r)


@dataclass
class SearchLog:
    """What the sparse search did for one realisation (``SparseModes.search``)."""

    outer_radius: float = 0.0  # every mode with |lambda| > this is among the 'LM' ones (1/s)
    shifts: int = 0  # discs: shift-invert Arnoldi or resolvent norm (one sparse LU each)
    norm_discs: int = 0  # of which eigenvalue-free discs from the resolvent norm
    solves: int = 0  # sparse solves in all
    # (centre, radius) of each disc: every mode inside it is among those found
    discs: list[tuple[complex, float]] = field(default_factory=list)


def _disc_radius(nu: np.ndarray) -> float:
    """Radius of the disc around the shift inside which every mode is among the ``k`` returned
    (``nu = 1 / (lambda - p)``, the ``k`` largest ``|nu|``): the ``k``-th distance, shrunk by
    ``DISC_SHRINK`` for the ARPACK tolerance."""
    return float(1.0 / np.min(np.abs(nu))) * (1.0 - DISC_SHRINK)


def _known_near(sq: _Square, found: _Found) -> int:
    """Known modes a disc around the square's centre holding the square would hold."""
    return int(np.sum(np.abs(found.lam - sq.centre) < NEAR_FACTOR * sq.circumradius))


def _norm_radius(pen: Pencil, lu, p: complex) -> float:
    """A radius around ``p`` free of eigenvalues: ``sigma_min(A - p) <= |lambda - p|`` for every
    eigenvalue ``lambda`` and ``sigma_min = 1 / ||(A - p)^-1||_2``; the norm from Lanczos on
    ``R^H R`` (``R = (A - p)^-1``), trusted to ``NORM_SAFETY``."""
    res = pen.resolvent(lu, p)
    res_t = pen.resolvent(lu, p, trans="T")

    def gram(x):  # R^H R x, with R^H v = conj(R^T conj(v))
        return np.conj(res_t(np.conj(res(x))))

    op = sla.LinearOperator((pen.nd, pen.nd), matvec=gram, dtype=complex)
    v0 = np.random.default_rng(SEED + 2).standard_normal(pen.nd).astype(complex)
    try:
        top = sla.eigsh(op, k=1, which="LA", v0=v0, ncv=min(pen.nd - 1, 20), tol=NORM_TOL,
                        maxiter=MAX_RESTARTS, return_eigenvectors=False)
    except sla.ArpackError:
        return 0.0
    return NORM_SAFETY / float(np.sqrt(max(float(top[0]), 1e-300)))


def _near_origin(pen: Pencil, found: _Found, v0: np.ndarray) -> None:
    """First rightmost candidates: the ``K_NEAR`` modes nearest the origin (shift-invert at 0,
    or a little to the right where 0 is an exact eigenvalue)."""
    p0 = 0.0
    try:
        lu0 = pen.shift_lu(p0)
    except RuntimeError:
        p0 = 1e-6 * max(1.0, float(np.abs(pen.K).max()))
        lu0 = pen.shift_lu(p0)
    op = sla.LinearOperator((pen.nd, pen.nd), matvec=pen.resolvent(lu0, p0), dtype=float)
    nu, vec = _arpack(op, K_NEAR, "LM", v0, tol=COVER_TOL)
    found.add(p0 + 1.0 / nu, vec)


def _search(pen: Pencil, v0: np.ndarray, log: SearchLog) -> _Found:
    """Rightmost, leftmost and topmost modes of ``A`` with the covering of the regions beyond
    them (module docstring)."""
    nd = pen.nd
    found = _Found(nd)
    lam, vec = _arpack(pen.a_operator(), K_OUTER, "LM", v0, tol=COVER_TOL)
    found.add(lam, vec)
    log.outer_radius = radius = float(np.min(np.abs(lam))) * (1.0 + DISC_SHRINK)
    _near_origin(pen, found, v0)
    re_max, neg_re_max, im_max = found.extremes()
    # one square per region, just beyond its boundary: Re > max Re, Re < -max(-Re),
    # Im > max |Im| (the upper half plane: the spectrum is symmetric)
    re_max, neg_re_max, im_max = (v + EXTREME_MARGIN * max(1.0, abs(v))
                                  for v in (re_max, neg_re_max, im_max))
    queue = [_Square(-radius, im_max, radius), _Square(0.0, im_max, radius),
             _Square(-neg_re_max - radius, 0.0, radius), _Square(re_max, 0.0, radius)]
    v0c = v0.astype(complex)
    while queue:
        sq = queue.pop()
        if not sq.needed(radius, found.extremes()) or any(sq.inside(c, r) for c, r in log.discs):
            continue
        if log.shifts >= MAX_SHIFTS or sq.side < 1e-9 * radius:
            raise EigenSolveError(f"covering not done after {log.shifts} discs (square of "
                                  f"side {sq.side:.3g} 1/s at {sq.centre:.4g})")
        near = _known_near(sq, found)
        if near > K_SPLIT:  # a crowd: smaller squares (those behind the extremes drop out)
            queue.extend(sq.children())
            continue
        p = sq.centre
        lu = pen.shift_lu(p)
        log.shifts += 1
        norm = near == 0 and not sq.arnoldi
        if norm:  # far from every known mode: an eigenvalue-free disc, no Arnoldi
            r = _norm_radius(pen, lu, p)
            log.norm_discs += 1
        else:
            op = sla.LinearOperator((nd, nd), matvec=pen.resolvent(lu, p), dtype=complex)
            k = int(min(near + K_SPARE, K_SHIFT_MAX, nd - 3))
            try:
                nu, vec = _arpack(op, k, "LM", v0c, tol=COVER_TOL, restarts=COVER_RESTARTS)
                found.add(p + 1.0 / nu, vec)
                r = _disc_radius(nu)
            except EigenSolveError:  # a crowd at the k-th distance: smaller squares
                r = 0.0
        log.discs.append((p, r))
        if not sq.inside(p, r):
            # the other kind of disc next: a norm disc too small near unknown modes, Arnoldi
            # slow far from every mode (its k nearest at nearly one distance)
            queue.extend(sq.children(arnoldi=norm))
    return found


def _polish_extremes(pen: Pencil, found: _Found) -> None:
    """Refine the modes that set the three extremes (and their neighbours within the ARPACK
    tolerance) by inverse iteration next to each and a Rayleigh quotient."""
    lam = found.lam
    pick = set()
    for score in (lam.real, -lam.real, np.abs(lam.imag)):
        top = score.max()
        pick |= set(np.nonzero(score >= top - POLISH_BAND * np.maximum(1.0, np.abs(lam)))[0])
    for j in sorted(pick):
        if lam[j].imag < 0:
            continue
        p = lam[j] + 1e-9 * max(1.0, abs(lam[j]))
        p = p.real if abs(lam[j].imag) <= 1e-12 * max(1.0, abs(lam[j])) else p
        res = pen.resolvent(pen.shift_lu(p), p)
        x = found.vec[:, j].astype(complex)
        for _ in range(2):
            x = res(x)
            x /= np.linalg.norm(x)
        ax = pen.a_matvec(x.real) + 1j * pen.a_matvec(x.imag)
        val = np.vdot(x, ax) / np.vdot(x, x)
        if abs(lam[j].imag) <= 1e-12 * max(1.0, abs(lam[j])):
            val = complex(val.real, 0.0)
        twin = np.nonzero(np.abs(lam - np.conj(lam[j])) <= 1e-10 * max(1.0, abs(lam[j])))[0]
        lam[j], found.vec[:, j] = val, x
        for t in twin:
            if t != j:
                lam[t], found.vec[:, t] = np.conj(val), np.conj(x)


def compute_modes(pen: Pencil, vectors: bool = True,
                  dense_below: int | None = None) -> SparseModes:
    """The rightmost, leftmost and topmost modes of ``pen`` with the covering of the regions
    beyond them (module docstring); the dense eigenvalues of ``A`` where ``A`` has at most
    ``dense_below`` coordinates (default ``DENSE_BELOW``) or the search fails (``fallback``,
    with the reason)."""
    nd = pen.nd
    limit = DENSE_BELOW if dense_below is None else dense_below
    if nd <= max(limit, K_OUTER + 2, K_SHIFT_MAX + 3):
        return _dense_modes(pen, vectors, fallback=False)
    v0 = np.random.default_rng(SEED).standard_normal(nd)
    log = SearchLog()
    try:
        found = _search(pen, v0, log)
        _polish_extremes(pen, found)
    except (EigenSolveError, RuntimeError) as exc:  # ARPACK, or an exactly singular shift
        log.solves = pen.solves
        return _dense_modes(pen, vectors, fallback=True, reason=str(exc), log=log)
    log.solves = pen.solves
    order = np.argsort(-found.lam.real, kind="stable")
    lam, vec = found.lam[order], found.vec[:, order]
    try:
        right, left = _vectors(pen, lam, vec) if vectors else (None, None)
    except RuntimeError:  # an LU next to an eigenvalue is exactly singular: no participation
        right = left = None
    return SparseModes(lam, right, left, pen.removed, nd, False, "", log)


def _dense_modes(pen: Pencil, vectors: bool, fallback: bool, reason: str = "",
                 log: SearchLog | None = None) -> SparseModes:
    """Every mode from the dense eig of ``A``; vectors of all of them where ``A`` is small
    (``DENSE_VECTORS``), else of the ``VECTOR_MODES`` rightmost by inverse iteration."""
    A = pen.dense_a()
    if vectors and pen.nd <= DENSE_VECTORS:
        lam, R = np.linalg.eig(A)
        L = np.linalg.inv(R).T
    else:  # eigenvalues only: half the size where A has the swing equations' structure
        lam = second_order_eigvals(A)
        lam, R, L = (np.linalg.eigvals(A) if lam is None else lam), None, None
    order = np.argsort(-lam.real, kind="stable")
    lam = lam[order]
    right = left = None
    if vectors and R is not None:
        right, left = pen.state_vectors(R[:, order], L[:, order], lam)
    elif vectors:
        right, left = _vectors(pen, lam, None)
    return SparseModes(lam, right, left, pen.removed, pen.nd, fallback, reason, log)


def _vectors(pen: Pencil, lam: np.ndarray, vec: np.ndarray | None):
    """State right and left vectors of the ``VECTOR_MODES`` rightmost modes (NaN for the
    others): left ones (and right ones where ``vec`` is None) by inverse iteration on ``A^T``
    (``A``) next to each eigenvalue, one sparse LU per conjugate pair."""
    m = lam.size
    left = np.full((pen.nd, m), np.nan, dtype=complex)
    right = vec if vec is not None else np.full((pen.nd, m), np.nan, dtype=complex)
    rng = np.random.default_rng(SEED + 1)
    done: dict[int, int] = {}
    for j in range(min(m, VECTOR_MODES)):
        twin = next((i for i in done if abs(lam[i] - np.conj(lam[j])) <= 1e-7 *
                     max(1.0, abs(lam[j])) and lam[j].imag != 0), None)
        if twin is not None:
            left[:, j] = np.conj(left[:, twin])
            right[:, j] = np.conj(right[:, twin])
            continue
        p = lam[j] + 1e-9 * max(1.0, abs(lam[j]))
        lu = pen.shift_lu(p)
        for trans, out in (("T", left), ("N", right)):
            if trans == "N" and vec is not None:
                continue
            res = pen.resolvent(lu, p, trans=trans)
            x = rng.standard_normal(pen.nd) + 0j
            for _ in range(2):
                x = res(x)
                x /= np.linalg.norm(x)
            out[:, j] = x
        done[j] = j
    return pen.state_vectors(right, left, lam)


def participation(right: np.ndarray, left: np.ndarray) -> np.ndarray:
    """``p_ki = |r_ki l_ik|`` normalised per mode (``(nx, m)``; vectors of any scale)."""
    p = np.abs(right * left)
    tot = p.sum(axis=0, keepdims=True)
    out = np.where(tot > 0, p / np.where(tot > 0, tot, 1.0), 0.0)
    return np.where(np.isnan(tot), np.nan, out)  # NaN: the left vector was not computed
