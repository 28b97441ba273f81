"""Per-unit bases and conversions: the only place where device and system bases meet.

Conventions (see docs/model.md):
- system base ``S_b`` in MVA, nominal frequency ``f_n`` in Hz, ``Omega_b = 2 pi f_n`` in rad/s;
- a device works on its own rating ``S_n`` (MVA) and ``V_n`` (kV, its bus's base kV);
- voltages in pu are the same on both bases (``V_n`` is the bus base);
- powers scale by ``S_n / S_b``.
"""

from __future__ import annotations

import math

import numpy as np


def omega_base(f_n_hz: float) -> float:
    """Electrical base angular speed in rad/s."""
    return 2.0 * math.pi * f_n_hz


def impedance_base_ohm(v_n_kv: float | np.ndarray, s_n_mva: float | np.ndarray) -> np.ndarray:
    """Impedance base ``V_n^2 / S_n`` in ohm."""
    return np.asarray(v_n_kv, dtype=float) ** 2 / np.asarray(s_n_mva, dtype=float)


def inductance_to_reactance_pu(
    l_mH: float, v_n_kv: np.ndarray, s_n_mva: np.ndarray, f_n_hz: float
) -> np.ndarray:
    """Reactance of an inductance at nominal frequency, pu on the device base."""
    return omega_base(f_n_hz) * l_mH * 1e-3 / impedance_base_ohm(v_n_kv, s_n_mva)


def resistance_to_pu(r_ohm: float, v_n_kv: np.ndarray, s_n_mva: np.ndarray) -> np.ndarray:
    """Resistance in pu on the device base."""
    return r_ohm / impedance_base_ohm(v_n_kv, s_n_mva)


def capacitance_to_susceptance_pu(
    c_uF: float, v_n_kv: np.ndarray, s_n_mva: np.ndarray, f_n_hz: float
) -> np.ndarray:
    """Susceptance of a capacitance at nominal frequency, pu on the device base."""
    return omega_base(f_n_hz) * c_uF * 1e-6 * impedance_base_ohm(v_n_kv, s_n_mva)


def device_to_system_power(s_device: np.ndarray, s_n_mva: np.ndarray, s_b_mva: float) -> np.ndarray:
    """Power from pu on the device base (``S_n``) to pu on the system base (``S_b``)."""
    return s_device * (np.asarray(s_n_mva, dtype=float) / s_b_mva)


def system_to_device_power(s_system: np.ndarray, s_n_mva: np.ndarray, s_b_mva: float) -> np.ndarray:
    """Power from pu on the system base to pu on the device base."""
    return s_system * (s_b_mva / np.asarray(s_n_mva, dtype=float))
