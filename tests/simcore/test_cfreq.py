"""simcore.cfreq: interval complex frequency of synthetic trajectories."""

from __future__ import annotations

import numpy as np

from simcore.cfreq import interval_complex_frequency, interval_to_nodes
from simcore.units import omega_base

OMEGA_B = omega_base(60.0)


def test_exponential_magnitude_and_linear_angle_give_exact_interval_values():
    """``v = v0 exp(a t)``, ``theta = theta0 + Omega_b c t``: ``rho = a``, ``omega = 1 + c`` on
    every interval, also for uneven steps; the zero-width interval (an event) has no value."""
    t = np.array([0.0, 0.01, 0.03, 0.03, 0.032, 0.1, 0.5, 1.7])
    a = np.array([[-0.7, 0.0, 2.5], [1e-3, -3.0, 0.4]])  # (B, k)
    c = np.array([[0.01, -0.2, 0.0], [-1e-4, 0.05, 0.3]])
    v0 = np.array([1.02, 0.97, 1.1])
    th0 = np.array([0.3, -1.0, 250.0])
    v = v0 * np.exp(a[:, None, :] * t[None, :, None])
    theta = th0 + OMEGA_B * c[:, None, :] * t[None, :, None]
    h, rho, omega = interval_complex_frequency(t, v, theta, OMEGA_B)
    np.testing.assert_array_equal(h, np.diff(t))
    assert rho.shape == omega.shape == (2, t.size - 1, 3)
    ok = h > 0
    assert not ok[2] and ok.sum() == t.size - 2
    assert np.all(np.isnan(rho[:, ~ok])) and np.all(np.isnan(omega[:, ~ok]))
    np.testing.assert_allclose(
        rho[:, ok], np.broadcast_to(a[:, None, :], rho[:, ok].shape), rtol=0, atol=1e-11
    )
    np.testing.assert_allclose(
        omega[:, ok], np.broadcast_to(1 + c[:, None, :], omega[:, ok].shape), rtol=0, atol=1e-12
    )


def test_interval_values_are_the_mean_derivative():
    """For a curved trajectory the interval value is the secant slope (what the trapezoidal
    rule implies), not the slope at either end."""
    t = np.array([0.0, 0.5, 1.5])
    lnv = np.sin(t)
    theta = OMEGA_B * t**2
    h, rho, omega = interval_complex_frequency(
        t, np.exp(lnv)[None, :, None], theta[None, :, None], OMEGA_B
    )
    np.testing.assert_allclose(rho[0, :, 0], np.diff(np.sin(t)) / h, rtol=1e-13)
    np.testing.assert_allclose(omega[0, :, 0], 1 + (t[1:] + t[:-1]), rtol=1e-13)


def test_interval_to_nodes_averages_neighbours_and_skips_events():
    vals = np.array([1.0, 3.0, np.nan, 5.0, 9.0])[None, :, None]
    h = np.array([0.1, 0.1, 0.0, 0.1, 0.1])
    nodes = interval_to_nodes(vals, h)
    np.testing.assert_allclose(nodes[0, :, 0], [1.0, 2.0, 3.0, 5.0, 7.0, 9.0])
