"""Grid-code checks of a run: frequency band, voltage band and RoCoF over a window.

Reported for every run, never part of the verdict (the paper's criteria are in
simcore.criteria). The defaults are the paper's bands on its 50 Hz, 220 kV grid, scaled:

- frequency: the centre-of-inertia frequency (simcore.coi) after the disturbance stays in
  ``[48, 52]`` Hz on 50 Hz, i.e. ``[0.96, 1.04] f_n`` unless given in Hz;
- voltage: every bus voltage after the disturbance stays in ``[200, 245]`` kV on a 220 kV
  nominal; a band ``[lo, hi]`` kV on a nominal ``U`` kV applies to each bus as
  ``[lo / U, hi / U]`` times the bus's own nominal (its ``base_kv``);
- RoCoF: ``|f(t) - f(t - W)| / W`` of the CoI frequency over windows ``W`` ending after the
  disturbance stays <= 1 Hz/s with ``W = 0.5 s`` (the Irish operators' measure).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PAPER_F_HZ = (48.0, 52.0)  # on 50 Hz
PAPER_NOMINAL_HZ = 50.0
PAPER_V_KV = (200.0, 245.0)  # on 220 kV
PAPER_NOMINAL_KV = 220.0


class GridCodeError(ValueError):
    """Invalid grid-code band; the message names the field."""


@dataclass(frozen=True)
class GridCode:
    """The bands. ``frequency_hz`` ``None``: the paper's band scaled to the grid's ``f_n``."""

    frequency_hz: tuple[float, float] | None = None
    voltage_kv: tuple[float, float] = PAPER_V_KV
    voltage_nominal_kv: float = PAPER_NOMINAL_KV
    rocof_hz_s: float = 1.0
    rocof_window_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("frequency_hz", "voltage_kv"):
            band = getattr(self, name)
            if band is None:
                continue
            if len(band) != 2 or not all(math.isfinite(x) and x > 0 for x in band):
                raise GridCodeError(f"{name}: expected two finite numbers > 0, got {band!r}")
            if not band[0] < band[1]:
                raise GridCodeError(f"{name}: lower bound {band[0]} must be below the upper "
                                    f"bound {band[1]}")
        for name in ("voltage_nominal_kv", "rocof_hz_s", "rocof_window_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise GridCodeError(f"{name}: must be a finite number > 0, got {value!r}")

    def frequency_band(self, f_n: float) -> tuple[float, float]:
        """Hz."""
        if self.frequency_hz is not None:
            return (float(self.frequency_hz[0]), float(self.frequency_hz[1]))
        return (PAPER_F_HZ[0] / PAPER_NOMINAL_HZ * f_n, PAPER_F_HZ[1] / PAPER_NOMINAL_HZ * f_n)

    def voltage_band_pu(self) -> tuple[float, float]:
        """pu of each bus's nominal."""
        lo, hi = self.voltage_kv
        return (lo / self.voltage_nominal_kv, hi / self.voltage_nominal_kv)


def band_check(lo_value, lo_time, hi_value, hi_time, band) -> dict[str, np.ndarray]:
    """Per realisation: ``ok`` (both extremes inside ``band``), ``worst`` (the extreme with the
    smaller margin to its bound, negative margin = violation) and its ``time``."""
    a, b = band
    margin_lo, margin_hi = lo_value - a, b - hi_value
    low_worse = margin_lo <= margin_hi
    with np.errstate(invalid="ignore"):
        ok = (lo_value >= a) & (hi_value <= b)
    return {
        "ok": ok,
        "worst": np.where(low_worse, lo_value, hi_value),
        "time": np.where(low_worse, lo_time, hi_time),
        "low_worse": low_worse,
    }


def grid_code_results(code: GridCode, f_n: float, coi: dict[str, np.ndarray], volts,
                      base_kv: np.ndarray,
                      bus_numbers: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """``{"frequency", "voltage", "rocof"}``, each a dict of ``(B,)`` arrays (see
    :func:`band_check`; voltages in kV of the worst bus's nominal, with its number).

    ``volts``: the bus-voltage extremes after the disturbance, as
    :class:`simcore.metrics.MetricsAccumulator` keeps them (``v_min``, ``v_min_t``,
    ``v_min_bus``, and the same for ``v_max``; pu, s, bus positions)."""
    band_f = code.frequency_band(f_n)
    fr = band_check(coi["nadir_hz"], coi["nadir_time_s"], coi["zenith_hz"],
                    coi["zenith_time_s"], band_f)
    band_v = code.voltage_band_pu()
    vr = band_check(volts.v_min, volts.v_min_t, volts.v_max, volts.v_max_t, band_v)
    bus = np.where(vr["low_worse"], volts.v_min_bus, volts.v_max_bus)
    kv = base_kv[bus]
    with np.errstate(invalid="ignore"):
        rocof_ok = coi["rocof_hz_s"] <= code.rocof_hz_s
    return {
        "frequency": {"ok": fr["ok"], "worst_hz": fr["worst"], "time_s": fr["time"],
                      "min_hz": coi["nadir_hz"], "max_hz": coi["zenith_hz"]},
        "voltage": {"ok": vr["ok"], "worst_pu": vr["worst"], "worst_kv": vr["worst"] * kv,
                    "nominal_kv": kv, "bus": bus_numbers[bus], "time_s": vr["time"],
                    "min_pu": volts.v_min, "max_pu": volts.v_max},
        "rocof": {"ok": rocof_ok, "worst_hz_s": coi["rocof_hz_s"],
                  "time_s": coi["rocof_time_s"]},
    }
