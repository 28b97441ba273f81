"""The positive-semidefinite test of a GSC inertia matrix ``M``: numpy only, so that the
campaign spec (and the REST process that validates it) checks ``M`` without loading the
simulator's compiled models. :mod:`simcore.models.gsc`, the spec and the chunk runner call it."""

from __future__ import annotations

import numpy as np

__all__ = ["M_PSD_RTOL", "m_is_psd"]

M_PSD_RTOL = 1e-12
"""Relative tolerance of the positive-semidefinite test of ``M`` (:func:`m_is_psd`)."""


def m_is_psd(M) -> np.ndarray:
    """Where ``M`` (shape ``(..., 2, 2)``) has a positive semi-definite symmetric part.

    The one test of ``M`` (the model, the campaign spec and the chunk runner all call it):
    only ``x^T M x`` matters, so a skew part is allowed. The symmetric part's smallest
    eigenvalue may be as low as ``-M_PSD_RTOL * max(1, max_ij |M_ij|)``, the largest entry
    *of that one matrix* (one converter of one realisation): rounding of a semi-definite
    matrix, not a negative inertia. (Before this function, the spec took the same scale,
    the chunk runner the largest entry of the realisation's converters and the model that of
    the whole batch; on matrices with entries of order 1 to 100 the three agree except for
    eigenvalues within about 1e-10 of zero, which no shipped preset or test draws.)
    The symmetric part is formed as ``0.5 M + 0.5 M^T`` (the same numbers as ``0.5 (M + M^T)``,
    without its overflow for entries near the largest float: there the old form made the
    eigenvalues NaN, which the spec and the model passed and the chunk runner marked invalid;
    now all three pass such a matrix where it is semi-definite, as ``[[1e308] * 2] * 2`` is).
    A NaN eigenvalue (non-finite input) counts as not semi-definite.
    Returns a bool array of shape ``M.shape[:-2]``.
    """
    M = np.asarray(M, dtype=float)
    sym = 0.5 * M + 0.5 * np.swapaxes(M, -1, -2)
    tol = M_PSD_RTOL * np.maximum(1.0, np.abs(M).max(axis=(-2, -1)))
    return np.linalg.eigvalsh(sym).min(axis=-1) >= -tol
