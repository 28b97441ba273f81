"""Batched small-signal analysis at an operating point.

Reduction (descriptor system ``T x' = fx x + fy y``, ``0 = gx x + gy y``): with the SVD
``T = U S V^T`` and ``xi = V^T x``, rows and coordinates split into differential (``d``,
non-zero singular value) and algebraic (``a``) parts. Writing ``w = (xi_a, y)``::

    S_d xi_d' = F_dd xi_d + [F_da  Fy_d] w,      0 = C xi_d + E w
    A = S_d^{-1} (F_dd - [F_da  Fy_d] E^{-1} C)

with ``F = U^T fx V``, ``Fy = U^T fy``, ``C = [U_a^T fx V_d; gx V_d]``,
``E = [[U_a^T fx V_a, U_a^T fy], [gx V_a, gy]]``. This eliminates the algebraic variables and
the rows that a singular ``M`` makes algebraic; nothing divides by an entry of ``M``.

Structural zero mode: where nothing fixes the angle reference (no ``K12``/``K22``, no infinite
bus) a uniform shift of every angle is an equilibrium; its vector ``n`` is known exactly. It is
removed by deflation with that vector: a Householder reflector ``H`` maps ``n`` to ``e_1``,
``H A H`` has a zero first column, and the eigenvalues of its trailing block are the others.
Where the reference is fixed, nothing is removed.

Two methods (``analyse(method=...)``): ``"dense"`` (above: every mode, the state matrix, all
participation factors) and ``"sparse"`` (``simcore.eigs_sparse``: the sparse pencil; the dense
eig of the reduced ``A`` up to ``eigs_sparse.DENSE_BELOW`` coordinates, above it a search for the
modes criteria 2 and 3 need, the rightmost and the fastest, with a covering of the regions
beyond them; no state matrix).
``"auto"`` picks sparse from ``SPARSE_CROSSOVER`` variables on (measured, docs/model.md).
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from simcore import eigs_sparse as es
from simcore.system import DynamicSystem

SINGULAR_TOL = 1e-12
SPARSE_CROSSOVER = 2000  # N = nx + ny from which "auto" uses the sparse method (measured)
METHODS = ("auto", "dense", "sparse")
ZERO_MODE_TOL = 1e-8  # |A n| / |A| above this: the uniform angle shift is not a null vector


@dataclass(frozen=True)
class SmallSignalResult:
    """Eigen-analysis of ``B`` realisations; modes padded with NaN to a common length."""

    eigenvalues: np.ndarray  # (B, n_modes) complex, 1/s
    # (B, n_states, n_modes) in [0, 1], columns sum to 1 (NaN: not computed)
    participation: np.ndarray
    # (B, n_modes, n_modes) reduced A (after deflation), NaN-padded; None (sparse method)
    state_matrix: np.ndarray | None
    state_names: list[str]
    zero_mode_removed: np.ndarray  # (B,) bool
    n_modes: np.ndarray  # (B,) valid (computed) modes per realisation
    # per realisation, the limits binding at the operating point (e.g. "exc_1.vr_max"); the
    # linearisation ignores every limit (it is taken with the limits inactive)
    active_limits: list[list[str]] = field(default_factory=list)
    method: str = "dense"  # "dense": every mode; "sparse": the rightmost and fastest only
    n_modes_total: np.ndarray | None = None  # (B,) modes of the system (= n_modes for dense)
    # (B,) bool, sparse only: the search failed and all modes came from a dense eig of A
    fallback: np.ndarray | None = None
    # (B,) sparse only: why each realisation fell back ("" where it did not)
    fallback_reason: list[str] | None = None
    # (B,) sparse only: what the search did (simcore.eigs_sparse.SearchLog; None: dense eig of A)
    search: list | None = None

    @property
    def damping_ratio(self) -> np.ndarray:
        lam = self.eigenvalues
        with np.errstate(invalid="ignore", divide="ignore"):
            return -lam.real / np.abs(lam)

    @property
    def frequency_hz(self) -> np.ndarray:
        return np.abs(self.eigenvalues.imag) / (2 * np.pi)

    @property
    def max_real(self) -> np.ndarray:
        """``(B,)`` largest real part (the stability margin), -inf with no modes."""
        re = np.where(np.isnan(self.eigenvalues.real), -np.inf, self.eigenvalues.real)
        return re.max(axis=1) if re.shape[1] else np.full(re.shape[0], -np.inf)

    def valid(self, b: int) -> np.ndarray:
        return self.eigenvalues[b, : self.n_modes[b]]

    def to_frame(self, b: int = 0) -> pd.DataFrame:
        """Mode table of realisation ``b``: eigenvalue, damping, frequency, main states."""
        lam = self.valid(b)
        part = self.participation[b, :, : lam.size]
        rows = []
        for k, val in enumerate(lam):
            top = np.argsort(part[:, k])[::-1][:3]
            rows.append({
                "re": val.real, "im": val.imag,
                "damping_ratio": self.damping_ratio[b, k],
                "frequency_hz": self.frequency_hz[b, k],
                "dominant_states": ", ".join(
                    f"{self.state_names[i]} ({part[i, k]:.2f})" for i in top if part[i, k] > 0.05
                ),
            })
        return pd.DataFrame(rows)


def analyse(system: DynamicSystem, z: np.ndarray | None = None, method: str = "auto",
            vectors: bool = True) -> SmallSignalResult:
    """Linearise ``system`` at ``z`` (default: its initial point) and return its modes: all of
    them (``method="dense"``), or the rightmost and fastest (``"sparse"``); ``"auto"``: sparse
    from ``SPARSE_CROSSOVER`` variables. ``vectors=False`` skips the sparse method's
    participation factors (NaN)."""
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    if method == "sparse" or (method == "auto" and system.layout.n >= SPARSE_CROSSOVER):
        return _analyse_sparse(system, z, vectors)
    lay = system.layout
    nx, B = lay.nx, system.B
    if z is None:
        z = np.concatenate([system.x0, system.y0], axis=1)
    sel = np.arange(B)
    with limits_inactive(system):
        J = system.jacobian_dense(z[:, :nx], z[:, nx:], sel)
    T = system.mass_matrix()
    scale = np.maximum(1.0, np.abs(T).max(axis=(1, 2)))
    U, s, Vt = np.linalg.svd(T)
    diff = s > SINGULAR_TOL * scale[:, None]
    want_deflate = ~system.angle_stiff()
    null_full = system.angle_vector()
    eig = np.full((B, nx), np.nan + 0j)
    part = np.zeros((B, nx, nx))
    amat = np.full((B, nx, nx), np.nan)
    removed = np.zeros(B, dtype=bool)
    n_modes = np.zeros(B, dtype=int)
    # realisations sharing a rank pattern and a deflation choice are reduced together
    keys = np.concatenate([diff, want_deflate[:, None]], axis=1)
    for key in np.unique(keys, axis=0):
        grp = np.nonzero(np.all(keys == key, axis=1))[0]
        d = np.nonzero(key[:nx])[0]
        a = np.nonzero(~key[:nx])[0]
        A, Vd = _reduce(J[grp], U[grp], s[grp], Vt[grp], d, a, nx)
        n_xi = np.einsum("bij,j->bi", np.swapaxes(Vd, 1, 2), null_full[:nx])  # V_d^T n
        lam, pf, rem, Ared = _modes(A, Vd, n_xi, bool(key[nx]))
        m = lam.shape[1]
        eig[grp, :m] = lam
        part[grp, :, :m] = pf
        amat[grp, :m, :m] = Ared
        removed[grp] = rem
        n_modes[grp] = m
    width = int(n_modes.max()) if B else 0
    return SmallSignalResult(eig[:, :width], part[:, :, :width], amat[:, :width, :width],
                             list(lay.state_names), removed, n_modes,
                             active_limits(system, z), "dense", n_modes.copy())


def _analyse_sparse(system: DynamicSystem, z: np.ndarray | None, vectors: bool
                    ) -> SmallSignalResult:
    """``smallsignal.analyse`` with the sparse method: one pencil per realisation (the batch is
    looped: ``B`` is small for large grids), limits inactive as the dense path."""
    lay = system.layout
    nx, N, B = lay.nx, lay.n, system.B
    if z is None:
        z = np.concatenate([system.x0, system.y0], axis=1)
    with limits_inactive(system):
        blocks = system.jacobian_blocks(z[:, :nx], z[:, nx:], np.arange(B))
    mass = [blk for m in system.models for blk in m.mass_blocks(B)]
    deflate = ~system.angle_stiff()
    n_vec = system.angle_vector()
    modes = []
    for b in range(B):
        pen = es.Pencil(es.to_csc(blocks, b, N), es.to_csc(mass, b, nx), n_vec, bool(deflate[b]))
        modes.append(es.compute_modes(pen, vectors=vectors))
    width = max((m.eigenvalues.size for m in modes), default=0)
    eig = np.full((B, width), np.nan + 0j)
    part = np.full((B, nx, width), np.nan)
    for b, m in enumerate(modes):
        k = m.eigenvalues.size
        eig[b, :k] = m.eigenvalues
        if m.right is not None:
            part[b, :, :k] = es.participation(m.right, m.left)
    return SmallSignalResult(
        eig, part, None, list(lay.state_names),
        np.array([m.zero_mode_removed for m in modes], dtype=bool),
        np.array([m.eigenvalues.size for m in modes], dtype=int),
        active_limits(system, z), "sparse",
        np.array([m.n_total for m in modes], dtype=int),
        np.array([m.fallback for m in modes], dtype=bool),
        [m.fallback_reason for m in modes], [m.search for m in modes],
    )


@contextmanager
def limits_inactive(system: DynamicSystem):
    """Models with limits (``limits_active``, e.g. exciters) linearise without them inside."""
    limited = [m for m in system.models if hasattr(m, "limits_active")]
    saved = [m.limits_active for m in limited]
    for m in limited:
        m.limits_active = False
    try:
        yield
    finally:
        for m, flag in zip(limited, saved, strict=True):
            m.limits_active = flag


def active_limits(system: DynamicSystem, z: np.ndarray) -> list[list[str]]:
    """Per realisation, the names of the limits binding at ``z (B, N)``."""
    nx = system.layout.nx
    out: list[list[str]] = [[] for _ in range(z.shape[0])]
    for m in system.models:
        if hasattr(m, "active_limits"):
            for name, mask in m.active_limits(z[:, :nx], z[:, nx:]).items():
                for b in np.nonzero(mask)[0]:
                    out[b].append(name)
    return out


def _reduce(J, U, s, Vt, d, a, nx):
    """State matrix on the differential coordinates ``xi_d`` and the basis ``V_d``."""
    V = np.swapaxes(Vt, 1, 2)
    Ut = np.swapaxes(U, 1, 2)
    fx, fy = J[:, :nx, :nx], J[:, :nx, nx:]
    gx, gy = J[:, nx:, :nx], J[:, nx:, nx:]
    F = Ut @ fx @ V
    Fy = Ut @ fy
    GxV = gx @ V
    C = np.concatenate([F[:, a][:, :, d], GxV[:, :, d]], axis=1)
    E = np.concatenate(
        [np.concatenate([F[:, a][:, :, a], Fy[:, a]], axis=2),
         np.concatenate([GxV[:, :, a], gy], axis=2)],
        axis=1,
    )
    top = np.concatenate([F[:, d][:, :, a], Fy[:, d]], axis=2)
    A = F[:, d][:, :, d] - top @ np.linalg.solve(E, C)
    A = A / s[:, d][:, :, None]
    return A, V[:, :, d]


def _modes(A, Vd, n_xi, deflate):
    b, n, _ = A.shape
    removed = np.zeros(b, dtype=bool)
    if deflate and n > 0:
        norm = np.linalg.norm(n_xi, axis=1, keepdims=True)
        nh = n_xi / norm
        resid = np.linalg.norm(np.einsum("bij,bj->bi", A, nh), axis=1)
        ok = resid <= ZERO_MODE_TOL * np.maximum(1.0, np.abs(A).max(axis=(1, 2)))
        removed = ok.copy()
    if not np.any(removed):
        lam, R = np.linalg.eig(A)
        return lam, _participation(R, Vd), removed, A
    if not np.all(removed):  # mixed group: split
        lam = np.full((b, n), np.nan + 0j)
        pf = np.zeros((b, Vd.shape[1], n))
        Aout = np.full((b, n, n), np.nan)
        for mask, flag in ((removed, True), (~removed, False)):
            if np.any(mask):
                l_, p_, _, a_ = _modes(A[mask], Vd[mask], n_xi[mask], flag)
                m = l_.shape[1]
                lam[mask, :m] = l_
                pf[mask, :, :m] = p_
                Aout[np.ix_(np.nonzero(mask)[0], np.arange(m), np.arange(m))] = a_
        return lam, pf, removed, Aout
    # Householder H = I - 2 u u^T / (u^T u), u = nh + sign(nh_0) e_0, maps nh to -sign e_0
    u = nh.copy()
    sgn = np.where(nh[:, 0] >= 0, 1.0, -1.0)
    u[:, 0] += sgn
    H = np.eye(n)[None] - 2 * u[:, :, None] * u[:, None, :] / np.sum(u * u, axis=1)[:, None, None]
    Ah = H @ A @ H
    lam, R22 = np.linalg.eig(Ah[:, 1:, 1:])
    # right vectors of H A H: first entry from its first row; back to xi with H
    with np.errstate(divide="ignore", invalid="ignore"):
        first = np.einsum("bj,bjk->bk", Ah[:, 0, 1:], R22) / lam[:, None, :].squeeze(1)
    first = np.where(np.isfinite(first), first, 0.0)
    R = H @ np.concatenate([first[:, None, :], R22], axis=1)
    return lam, _participation(R, Vd), removed, Ah[:, 1:, 1:]


def _participation(R: np.ndarray, Vd: np.ndarray) -> np.ndarray:
    """``p_ki = |r_ki l_ik|`` normalised per mode, on the original states via ``V_d``.

    Left vectors ``L`` satisfy ``L R = I``. Exact for diagonal ``M`` (``V_d`` is a signed
    selection of states); otherwise each state gets the share carried by its coordinates."""
    n = R.shape[1]
    if n == 0:
        return np.zeros((R.shape[0], Vd.shape[1], 0))
    try:
        L = np.linalg.pinv(R)
    except np.linalg.LinAlgError:
        return np.zeros((R.shape[0], Vd.shape[1], R.shape[2]))
    rx = Vd.astype(complex) @ R  # (b, nx, m) right vectors on states
    lx = L @ np.swapaxes(Vd, 1, 2)  # (b, m, nx) left vectors on states
    p = np.abs(rx * np.swapaxes(lx, 1, 2))
    tot = p.sum(axis=1, keepdims=True)
    return np.where(tot > 0, p / np.where(tot > 0, tot, 1.0), 0.0)
