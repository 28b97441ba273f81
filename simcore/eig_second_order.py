"""Eigenvalues of a state matrix with the position-velocity structure of undamped or uniformly
damped swing equations, from a problem of half the size.

Structure: after a permutation of its coordinates into positions ``P`` and velocities ``V``::

    A = [[0,  C    ],      C: (n_p, n_v),  G: (n_v, n_p),  alpha a scalar
         [G,  alpha I]]

(``A[P, P] = 0`` and ``A[V, V] = alpha I`` exactly). A grid of classical machines has it
whenever every unit has the same ``D / M`` (``D = 0`` included, as in many dynamic data files):
``delta' = Omega_b (omega - 1)`` involves no angle, and a speed's row involves only its own speed
through ``-D / M``, whatever the (eliminated) network and loads; with the angle reference
deflated the angle rows are ``Omega_b (omega_i - omega_r)`` and ``n_p = n_v - 1``.

The Schur complement on the ``V`` block gives the exact identity, for any ``C`` and ``G``::

    det(lambda I - A) = (lambda - alpha)^(n_v - n_p) det(lambda (lambda - alpha) I - C G)

(and ``lambda^(n_p - n_v) det(lambda (lambda - alpha) I - G C)`` with the blocks swapped), so
each eigenvalue ``mu`` of the smaller product gives the two roots of
``lambda^2 - alpha lambda - mu = 0`` and the size difference gives ``alpha`` (or 0) repeated.
The dense eig then costs an eighth of the full one. Anything else (a coordinate with another
diagonal, a position row that involves a position, a velocity row another velocity) returns
None: the caller takes the general dense eig.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph


def second_order_eigvals(A: np.ndarray) -> np.ndarray | None:
    """Every eigenvalue of the square ``A`` (1/s) where it has the structure of the module
    docstring, else None."""
    split = _positions_velocities(A)
    if split is None:
        return None
    P, V, alpha = split
    C, G = A[np.ix_(P, V)], A[np.ix_(V, P)]
    if P.size <= V.size:
        mu, extra, n_extra = np.linalg.eigvals(C @ G), alpha, V.size - P.size
    else:
        mu, extra, n_extra = np.linalg.eigvals(G @ C), 0.0, P.size - V.size
    first, second = _quadratic_roots(alpha, mu)
    return np.concatenate([first, second, np.full(n_extra, extra, dtype=complex)])


def _quadratic_roots(alpha: float, mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both roots of ``lambda^2 - alpha lambda - mu = 0`` per ``mu``, without cancellation: the
    larger from the quadratic formula, the other from the product ``-mu``."""
    s = np.sqrt(alpha * alpha + 4.0 * mu.astype(complex))
    plus, minus = 0.5 * (alpha + s), 0.5 * (alpha - s)
    big = np.where(np.abs(plus) >= np.abs(minus), plus, minus)
    with np.errstate(divide="ignore", invalid="ignore"):
        small = np.where(big != 0, -mu / big, 0.0)
    return big, small


def _positions_velocities(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """``(P, V, alpha)`` with ``A[P, P] = 0`` and ``A[V, V] = alpha I``, or None.

    With a non-zero ``alpha`` the diagonal decides (0: position, ``alpha``: velocity). With
    ``alpha = 0`` the split is a two-colouring of the graph of the off-diagonal entries (each
    connected part oriented so that its smaller colour holds the positions)."""
    n = A.shape[0]
    if n < 2 or not np.all(np.isfinite(A)):
        return None
    diag = np.diag(A)
    values = np.unique(diag)
    if values.size > 2 or (values.size == 2 and values[0] != 0.0 and values[1] != 0.0):
        return None
    alpha = float(values[values != 0.0][0]) if np.any(values != 0.0) else 0.0
    off = A != 0.0
    np.fill_diagonal(off, False)
    if alpha != 0.0:
        is_v = diag == alpha
    else:
        is_v = _two_colouring(off)
        if is_v is None:
            return None
    P, V = np.flatnonzero(~is_v), np.flatnonzero(is_v)
    if off[np.ix_(P, P)].any() or off[np.ix_(V, V)].any():
        return None
    return P, V, alpha


def _two_colouring(off: np.ndarray) -> np.ndarray | None:
    """A colour per vertex of the undirected graph of ``off`` with no edge inside a colour (True for
    the larger colour of each connected part), or None where the graph has an odd cycle.

    One breadth-first tree spans every part (a virtual vertex joined to a root of each); the
    colour is the parity of the depth, found by pointer doubling on the predecessors."""
    n = off.shape[0]
    rows, cols = np.nonzero(off)  # the searches below take the graph as undirected
    graph = sp.csr_matrix((np.ones(rows.size, dtype=bool), (rows, cols)), shape=(n, n))
    n_parts, part = csgraph.connected_components(graph, directed=False)
    roots = np.unique(part, return_index=True)[1]
    hub = np.full(roots.size, n)
    joined = sp.csr_matrix((np.ones(rows.size + 2 * roots.size, dtype=bool),
                            (np.concatenate([rows, hub, roots]),
                             np.concatenate([cols, roots, hub]))), shape=(n + 1, n + 1))
    _, pred = csgraph.breadth_first_order(joined, n, directed=False, return_predecessors=True)
    up = np.where(pred < 0, np.arange(n + 1), pred)
    parity = (up != np.arange(n + 1)).astype(np.int8)  # distance to up[i], modulo 2
    while np.any(up != up[up]):
        parity ^= parity[up]
        up = up[up]
    colour = parity[:n].astype(bool)
    if np.any(colour[rows] == colour[cols]):
        return None
    # per part, the larger colour holds the velocities (the smaller eig of C G or G C)
    count_true = np.bincount(part, weights=colour, minlength=n_parts)
    count_all = np.bincount(part, minlength=n_parts)
    flip = count_true < count_all - count_true
    return colour ^ flip[part]
