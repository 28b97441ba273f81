"""simcore.eigs_sparse's search on pencils with a known spectrum: what it guarantees (every
mode inside each covering disc, every mode beyond the outer radius, no mode inside an
eigenvalue-free disc), and that it finds a rightmost mode hidden high up the imaginary axis
among lightly damped ones, the fastest decay and the fastest oscillation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import simcore.eigs_sparse as es


def _pencil(eigs: list[complex], seed: int) -> tuple[es.Pencil, np.ndarray]:
    """A sparse, non-normal real ``J`` (``E = I``) with exactly the eigenvalues ``eigs`` (and
    their conjugates): one 2x2 (or 1x1) block per value, each ``S B S^-1`` with a random ``S``,
    and a strictly upper block coupling (block triangular: the spectrum stays exact)."""
    rng = np.random.default_rng(seed)
    blocks, sizes = [], []
    for lam in eigs:
        if lam.imag == 0:
            blocks.append(np.array([[lam.real]]))
        else:
            b = np.array([[lam.real, lam.imag], [-lam.imag, lam.real]])
            s = np.eye(2) + 0.8 * rng.standard_normal((2, 2))
            blocks.append(s @ b @ np.linalg.inv(s))
        sizes.append(blocks[-1].shape[0])
    J = sp.block_diag(blocks, format="lil")
    starts = np.cumsum([0, *sizes])
    for i in range(len(sizes) - 1):  # couple each block to the next one (upper triangular)
        J[starts[i], starts[i + 1]] = rng.standard_normal()
    n = int(starts[-1])
    pen = es.Pencil(J.tocsc(), sp.identity(n, format="csc"), np.zeros(n), deflate=False)
    return pen, np.linalg.eigvals(J.toarray())


def _spectrum(seed: int) -> list[complex]:
    """A bulk of well damped modes, lightly damped ones up to 2 kHz, fast real ones, and the
    rightmost pair (-0.1 + 1500j) hidden among the lightly damped."""
    rng = np.random.default_rng(seed)
    bulk = rng.uniform(-6, -1, 24) + 1j * rng.uniform(0, 20, 24)
    light = rng.uniform(-0.6, -0.3, 16) + 1j * rng.uniform(30, 2500, 16)
    fast = [-3e4, -1.2e4, -800.0, -5.0 + 2600j]
    return [*bulk, *light, *fast, -0.1 + 1500j]


def _quantities(lam: np.ndarray) -> np.ndarray:
    return np.array([lam.real.max(), (-lam.real).max(), np.abs(lam.imag).max()])


@pytest.mark.parametrize("seed", [1, 2])
def test_search_finds_the_hidden_rightmost_mode_and_the_extremes(seed):
    pen, ref = _pencil(_spectrum(seed), seed)
    modes = es.compute_modes(pen, vectors=False, dense_below=0)
    assert not modes.fallback, modes.fallback_reason
    assert modes.search.shifts > 0
    np.testing.assert_allclose(_quantities(modes.eigenvalues), _quantities(ref), rtol=1e-10)
    assert modes.eigenvalues[0] == pytest.approx(-0.1 + 1500j, rel=1e-12) or \
        modes.eigenvalues[0] == pytest.approx(-0.1 - 1500j, rel=1e-12)


def test_search_keeps_what_it_guarantees():
    """Every true eigenvalue inside a covering disc or beyond the outer radius is found; an
    eigenvalue-free disc from the resolvent norm holds none; every returned value is an
    eigenvalue."""
    pen, ref = _pencil(_spectrum(3), 3)
    modes = es.compute_modes(pen, vectors=False, dense_below=0)
    log = modes.search
    assert not modes.fallback and log.norm_discs > 0
    found = modes.eigenvalues

    def is_found(lam):
        return np.min(np.abs(found - lam)) <= 1e-8 * max(1.0, abs(lam))

    for lam in found:
        assert np.min(np.abs(ref - lam)) <= 1e-8 * max(1.0, abs(lam))
    for lam in ref[np.abs(ref) > log.outer_radius]:
        assert is_found(lam)
    for centre, radius in log.discs:
        for lam in ref[np.abs(ref - centre) < radius]:
            assert is_found(lam), (centre, radius, lam)
    # the discs and the outer radius leave no room for a mode beyond the extremes found
    re_max, neg_re_max, im_max = _quantities(found)
    beyond = (ref.real >= re_max) | (-ref.real >= neg_re_max) | (np.abs(ref.imag) >= im_max)
    assert all(is_found(lam) for lam in ref[beyond])


def test_norm_radius_is_free_of_eigenvalues():
    pen, ref = _pencil(_spectrum(4), 4)
    for p in (300 + 800j, -2000 + 100j, 40 + 5j):
        r = es._norm_radius(pen, pen.shift_lu(p), p)
        assert 0 < r <= np.min(np.abs(ref - p))


def test_search_falls_back_when_the_discs_run_out(monkeypatch):
    monkeypatch.setattr(es, "MAX_SHIFTS", 2)
    pen, ref = _pencil(_spectrum(5), 5)
    modes = es.compute_modes(pen, vectors=False, dense_below=0)
    assert modes.fallback and "covering not done after 2 discs" in modes.fallback_reason
    assert modes.eigenvalues.size == ref.size
    np.testing.assert_allclose(_quantities(modes.eigenvalues), _quantities(ref), rtol=1e-10)
