"""simcore.psd.m_is_psd: the one positive-semidefinite test of M (model, spec, chunk
runner), its per-matrix tolerance, and the verdicts of the three tests it replaced."""

from __future__ import annotations

import numpy as np
import pytest

from campaigns.sampling import draw, parameter_arrays
from campaigns.spec import CampaignSpec, spec_from_preset
from simcore.gsc_presets import GSC_PRESETS
from simcore.models.gsc import GSCParams, ModelError
from simcore.psd import M_PSD_RTOL, m_is_psd


def _with_min_eig(lam: float, scale: float = 1.0) -> np.ndarray:
    """A symmetric 2x2 matrix with eigenvalues ``scale`` and ``lam`` (rotated by 30 deg)."""
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    R = np.array([[c, -s], [s, c]])
    return R @ np.diag([scale, lam]) @ R.T


def test_shape_and_symmetric_part():
    M = np.zeros((3, 4, 2, 2))
    M[..., 0, 0] = 1.0
    M[1, 2] = [[1.0, 3.0], [-3.0, 1.0]]  # skew part allowed
    M[2, 3] = [[1.0, 2.0], [2.0, 1.0]]  # indefinite through the coupling
    ok = m_is_psd(M)
    assert ok.shape == (3, 4)
    assert ok.sum() == 11 and not ok[2, 3]
    assert m_is_psd(np.eye(2)).shape == () and bool(m_is_psd(np.eye(2)))


@pytest.mark.parametrize("scale", [1.0, 1e3])
def test_tolerance_is_relative_to_the_matrix_itself(scale):
    tol = M_PSD_RTOL * max(1.0, scale)
    assert m_is_psd(_with_min_eig(-0.5 * tol, scale))
    assert not m_is_psd(_with_min_eig(-2.0 * tol, scale))


def test_a_large_neighbour_does_not_widen_the_tolerance():
    """The batch-wide scale the model used to take would have passed the small matrix."""
    M = np.stack([_with_min_eig(-1e-9), 1e6 * np.eye(2)])[None]  # (1, 2, 2, 2)
    np.testing.assert_array_equal(m_is_psd(M), [[False, True]])
    with pytest.raises(ModelError, match=r"^M: must be positive semi-definite"):
        GSCParams.broadcast(M, 0.0, 0.0, False, 1, 2)


def test_entries_near_the_largest_float_do_not_overflow():
    """``[[v, v], [v, v]]`` has eigenvalues 0 and 2v: semi-definite for any finite v."""
    big = np.full((2, 2), 1e308)
    assert m_is_psd(big)
    assert not m_is_psd(np.array([[1e308, 0.0], [0.0, -1e308]]))
    assert not m_is_psd(np.full((2, 2), np.nan))


def test_symmetric_part_is_formed_exactly_as_before():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(200, 3, 2, 2)) * 10.0 ** rng.integers(-6, 6, size=(200, 3, 1, 1))
    T = np.swapaxes(M, -1, -2)
    np.testing.assert_array_equal(0.5 * M + 0.5 * T, 0.5 * (M + T))


def _old_spec(m):
    return np.linalg.eigvalsh(0.5 * (m + m.T)).min() >= -1e-12 * max(1.0, np.abs(m).max())


def _old_chunk(M):
    sym = 0.5 * (M + np.swapaxes(M, -1, -2))
    tol = 1e-12 * np.maximum(1.0, np.abs(M).max(axis=(1, 2, 3)))
    return np.all(np.linalg.eigvalsh(sym).min(axis=-1) >= -tol[:, None], axis=1)


def _old_model(M):
    sym = 0.5 * (M + np.swapaxes(M, -1, -2))
    return not np.any(np.linalg.eigvalsh(sym) < -1e-12 * np.maximum(1.0, np.abs(M).max()))


def test_presets_pass_every_version():
    for p in GSC_PRESETS.values():
        M = p.matrices()["M"]
        assert m_is_psd(M) and _old_spec(M) and _old_model(M[None, None])


OFF_DIAGONAL = {"name": "m12", "gsc": {"preset": "vsm_extended"},
                "parameters": [{"name": "M12", "distribution": "uniform", "low": -2.0,
                                "high": 2.0}], "n_realisations": 4000, "seed": 0}


@pytest.mark.parametrize("spec", ["vsm", "vsm_extended", "vsm_coupled", "dvsm", "m12"])
def test_verdicts_equal_the_old_tests_on_shipped_and_tested_draws(spec):
    """Realisation by realisation, the chunk runner's verdict is the old one; where the whole
    chunk passes, the model's old batch test passes too."""
    s = (CampaignSpec.model_validate(OFF_DIAGONAL) if spec == "m12"
         else spec_from_preset(spec, n_realisations=4000))
    draws = draw(s, range(s.n_realisations))
    M = parameter_arrays(s, draws, 3, (1, 2, 3))[0]
    new = m_is_psd(M).all(axis=1)
    np.testing.assert_array_equal(new, _old_chunk(M))
    assert _old_model(M[new])
    assert new.all() == (spec != "m12")
