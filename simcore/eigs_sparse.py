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
   the ``d`` part of ``(J~ - p E~)^{-1} [S_d u; 0]`` (one sparse LU of the whole pencil at ``p``).

Modes (ARPACK through ``scipy.sparse.linalg.eigs``):

- candidates: ``'LM'`` (largest ``|lambda|``: the spectral radius ``rho``) and ``'LI'`` (largest
  imaginary part) on ``A``, shift-invert at ``0`` (the ``K_RIGHT`` modes nearest the origin);
- **Cayley certificates**: for a line just inside the extreme level found (largest real part,
  largest ``-Re``, largest ``Im``), ``mu = (lambda - p') / (lambda - p)`` with ``p``, ``p'``
  mirror images across the line at distance ``s`` sends the far side to ``|mu| > 1`` and the
  rest inside the unit disc; ARPACK ``'LM'`` on ``C = (A - p)^{-1} (A - p')`` returns the ``k``
  largest ``|mu|``. Candidates with ``|mu| > 1 - CERT_MARGIN`` are polished (inverse iteration,
  Rayleigh quotient) and added; when none is new and the ``k``-th ``|mu|`` is below
  ``1 - CERT_MARGIN`` every mode beyond the line is in the set, else ``k`` is widened and the
  check repeats. The rightmost check runs at two scales (local, and half the spectral radius).

Every ARPACK call is checked: a run that does not converge within its restart budget (after
widening ``ncv``), or checks that do not settle in ``MAX_ROUNDS``, make this realisation fall
back to the dense eigenvalues of ``A`` formed with the sparse LU (``SparseModes.fallback``):
the verdict never rests on an unconverged run. What is guaranteed: every returned eigenvalue is
an eigenvalue of ``A`` (polished Ritz value of an exact transform); that the extremes are the
extremes rests on ARPACK's convergence to the largest ``|mu|`` of the Cayley operators (fixed
random start vector: reproducible). Wide spectra (``|lambda|`` over many decades, the rightmost
modes among clusters near the imaginary axis) make the checks converge slowly: such
realisations fall back (docs/model.md gives the measured rates).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.sparse.csgraph import connected_components

from simcore.dae import Block

SINGULAR_TOL = 1e-12  # as the dense path: s > tol * max(1, |T|) is differential
ZERO_MODE_TOL = 1e-8  # |J n| / max(1, |J|) above this: the angle shift is not a null vector
K_RIGHT = 12  # modes nearest the origin (rightmost candidates)
K_FAST = 4  # modes per ARPACK run on A ('LM', 'LI')
MAX_ROUNDS = 6  # certificate rounds before the dense fallback
MAX_RESTARTS = 40  # ARPACK restarts per call
CERT_RESTARTS = 20  # per certificate call (then k is widened, within the budget)
CERT_TOL = 1e-6  # ARPACK tolerance of the certificates (candidates are then polished)
CERT_MARGIN = 1e-5  # |mu| > 1 - margin counts as beyond the line (conservative)
SEED = 20261217
VECTOR_MODES = 12  # sparse: participation of this many rightmost modes (one LU each)
BUDGET_FACTOR = 0.1  # search budget in units of nd^3 / nnz(LU) sparse solves
BUDGET_MIN = 2000  # sparse solves the search may always spend
DENSE_VECTORS = 400  # dense eig with all vectors up to this size of A
DENSE_BELOW = 30  # reduced size up to which the dense eig of A is cheaper than ARPACK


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
    fallback: bool  # True: the certificates failed, all modes from a dense eig of A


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
        self._lu_aa = sla.splu(self.J_aa) if self.J_aa.shape[0] else None
        self.solves = 0  # sparse solves so far
        self.budget = np.inf  # solves allowed (compute_modes sets it)

    def _count(self) -> None:
        self.solves += 1
        if self.solves > self.budget:
            raise BudgetError(f"budget of {self.budget:.0f} sparse solves spent")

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
        """``A`` formed densely from the sparse LU: the fallback only."""
        if self._lu_aa is None:
            return (self.J_dd.toarray()) / self.s_d[:, None]
        X = self._lu_aa.solve(self.J_ad.toarray())
        return (self.J_dd.toarray() - self.J_da @ X) / self.s_d[:, None]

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
    """ARPACK did not converge even after widening the subspace."""


class BudgetError(EigenSolveError):
    """The search spent more sparse solves than the dense eig of ``A`` would cost."""


def _arpack(op: sla.LinearOperator, k: int, which: str, v0: np.ndarray, ncv_min: int = 0,
            tol: float = 0.0, restarts: int = 0):
    """Converged eigenpairs of ``op``; on non-convergence ``ncv`` is doubled (twice), then
    :class:`EigenSolveError`. Restarts are capped (a slow ARPACK run means a poor transform:
    the caller falls back rather than wait)."""
    n = op.shape[0]
    k = min(k, n - 2)
    ncv = min(n - 1, max(2 * k + 1, ncv_min, 20))
    for _ in range(1 if restarts else 3):
        try:
            return sla.eigs(op, k=k, which=which, v0=v0, ncv=ncv, tol=tol,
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
                tol = 1e-7 * max(1.0, abs(val))
                if self.lam.size and np.min(np.abs(self.lam - val)) <= tol:
                    continue
                self.lam = np.append(self.lam, val)
                self.vec = np.column_stack([self.vec, v])
                new += 1
        return new


def _level(lam: np.ndarray, u: complex) -> np.ndarray:
    """Signed distance along the direction ``u`` (1: right, -1: left, 1j: up)."""
    return (np.conj(u) * lam).real


def _certify(pen: Pencil, found: _Found, u: complex, v0: np.ndarray, scale: float) -> bool:
    """Cayley half-plane check in direction ``u``: every mode beyond a line just inside the
    extreme found level is in ``found`` (new ones are added). True when certified."""
    extra = 6
    for _ in range(MAX_ROUNDS):
        levels = _level(found.lam, u)
        top = float(levels.max())
        delta = 0.05 * abs(top) + 1e-6 * scale
        c = (top - delta) * u
        k = int(np.sum(levels > top - delta)) + extra
        if k >= pen.nd - 2:
            return False
        p = c + scale * u
        res = pen.resolvent(pen.shift_lu(p), p)
        gain = 2 * scale * u
        dtype = float if np.isreal(p) else complex
        p = p.real if dtype is float else p
        op = sla.LinearOperator((pen.nd, pen.nd), matvec=lambda x, r=res, g=gain: x + g * r(x),
                                dtype=dtype)
        try:
            mu, vec = _arpack(op, k, "LM", v0.astype(dtype), ncv_min=2 * k + 20, tol=CERT_TOL,
                              restarts=CERT_RESTARTS)
        except BudgetError:
            raise
        except EigenSolveError:  # a cluster around the k-th |mu|: ask for more
            extra *= 2
            continue
        beyond = np.abs(mu) > 1.0 - CERT_MARGIN
        lam_c = p + gain / (mu[beyond] - 1.0)
        known = found.lam.copy()
        found.add(*_polish(pen, lam_c, vec[:, beyond]))
        added = found.lam[known.size :]
        # new modes beyond the line move it (next round); modes found inside do not matter
        if not np.any(_level(added, u) > top - delta):
            if np.abs(mu).min() < 1.0 - CERT_MARGIN:
                return True
            extra *= 2
    return False


def _scales(found: _Found, rho: float, disk: float) -> list[float]:
    """Cayley scales of the rightmost check: local (the distance of the rightmost found modes,
    at least the radius of the disk around 0 already known: a smaller scale would see nothing
    new) and global (half the spectral radius: modes far up the imaginary axis)."""
    right = found.lam[np.argsort(-found.lam.real)[:6]]
    local = float(np.median(np.abs(right - right.real.max()))) + 0.05 * abs(right.real.max())
    return [max(local, disk, 1e-6 * rho), rho / 2]


def _polish(pen: Pencil, lam: np.ndarray, vec: np.ndarray):
    """Inverse iteration (two steps, LU next to each value) and a Rayleigh quotient: eigenpairs
    of ``A`` to machine precision from approximate ones; one of each conjugate pair."""
    out_l, out_v = [], []
    for j in range(lam.size):
        if lam[j].imag < 0 and np.any(np.abs(lam - np.conj(lam[j])) <= 1e-6 * abs(lam[j])):
            continue
        p = lam[j] + 1e-9 * max(1.0, abs(lam[j]))
        p = p.real if abs(p.imag) <= 1e-12 * max(1.0, abs(p)) else p
        res = pen.resolvent(pen.shift_lu(p), p)
        x = vec[:, j].astype(complex)
        for _ in range(2):
            x = res(x)
            x /= np.linalg.norm(x)
        out_v.append(x)
        out_l.append(_rayleigh(pen, x[:, None])[0])
    if not out_l:
        return np.zeros(0, dtype=complex), np.zeros((pen.nd, 0), dtype=complex)
    return np.array(out_l), np.column_stack(out_v)


def _rayleigh(pen: Pencil, vec: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``A`` from (converged) eigenvectors: ``v^H A v / v^H v``."""
    out = np.empty(vec.shape[1], dtype=complex)
    for j in range(vec.shape[1]):
        v = vec[:, j]
        Av = pen.a_matvec(v.real) + 1j * pen.a_matvec(v.imag)
        out[j] = np.vdot(v, Av) / np.vdot(v, v)
    return out


def compute_modes(pen: Pencil, k_right: int = K_RIGHT, k_fast: int = K_FAST,
                  vectors: bool = True) -> SparseModes:
    """The rightmost and fastest modes of ``pen`` (module docstring), certified; the dense
    eigenvalues of ``A`` where ``A`` is small or a certificate fails."""
    nd = pen.nd
    if nd <= DENSE_BELOW:
        return _dense_modes(pen, vectors, fallback=False)
    v0 = np.random.default_rng(SEED).standard_normal(nd)
    found = _Found(nd)
    try:
        p0 = 0.0
        try:
            lu0 = pen.shift_lu(p0)
        except RuntimeError:  # an exact zero eigenvalue: shift a little to the right
            p0 = 1e-6 * max(1.0, float(np.abs(pen.K).max()))
            lu0 = pen.shift_lu(p0)
        pen.budget = _budget(pen, lu0)
        aop = pen.a_operator()
        for which in ("LM", "LI"):
            lam, vec = _arpack(aop, k_fast, which, v0)
            found.add(lam, vec)
        rho = float(np.max(np.abs(found.lam)))  # spectral radius: |lambda| <= rho for all
        si = sla.LinearOperator((nd, nd), matvec=pen.resolvent(lu0, p0), dtype=float)
        nu, vec = _arpack(si, k_right, "LM", v0)
        near = p0 + 1.0 / nu
        found.add(near, vec)
        disk = float(np.max(np.abs(near)))  # every mode within this distance of 0 is known
        ok = all(_certify(pen, found, 1.0, v0, s) for s in _scales(found, rho, disk))
        ok = ok and _certify(pen, found, -1.0, v0, rho) and _certify(pen, found, 1j, v0, rho)
    except (EigenSolveError, RuntimeError):  # ARPACK, or a shift that is an eigenvalue (LU)
        ok = False
    pen.budget = np.inf
    if not ok:
        return _dense_modes(pen, vectors, fallback=True)
    order = np.argsort(-found.lam.real, kind="stable")
    lam, vec = found.lam[order], found.vec[:, order]
    try:
        right, left = _vectors(pen, lam, vec) if vectors else (None, None)
    except RuntimeError:  # an LU next to an eigenvalue is exactly singular: no participation
        right = left = None
    return SparseModes(lam, right, left, pen.removed, nd, False)


def _budget(pen: Pencil, lu) -> float:
    """Sparse solves the search may spend before the dense eig of ``A`` is cheaper: measured,
    that eig costs about ``0.12 .. 0.4 nd^3 / nnz(LU)`` solves (case300 to ACTIVSg2000); the
    search gets ``BUDGET_FACTOR`` times that, at least ``BUDGET_MIN``."""
    nnz = lu.L.nnz + lu.U.nnz
    return max(BUDGET_MIN, BUDGET_FACTOR * pen.nd**3 / nnz)


def _dense_modes(pen: Pencil, vectors: bool, fallback: bool) -> SparseModes:
    """Every mode from the dense eig of ``A``; vectors of all of them where ``A`` is small
    (``DENSE_VECTORS``), else of the ``VECTOR_MODES`` rightmost by inverse iteration."""
    A = pen.dense_a()
    if vectors and pen.nd <= DENSE_VECTORS:
        lam, R = np.linalg.eig(A)
        L = np.linalg.inv(R).T
    else:
        lam, R, L = np.linalg.eigvals(A), None, None
    order = np.argsort(-lam.real, kind="stable")
    lam = lam[order]
    right = left = None
    if vectors and R is not None:
        right, left = pen.state_vectors(R[:, order], L[:, order], lam)
    elif vectors:
        right, left = _vectors(pen, lam, None)
    return SparseModes(lam, right, left, pen.removed, pen.nd, fallback)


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
