"""Campaign presets: a converter preset (:mod:`simcore.gsc_presets`) and the parameters the
paper samples for it (log-uniform over [0.01, 100], Sec. IV-A).

The matrices, ties and name handling are simcore's (:mod:`simcore.gsc_presets`); they are
imported here for the campaign modules that read presets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.gsc_presets import (
    GSC_PRESETS,
    PARAMETER_NAMES,
    GSCPreset,
    PresetError,
    parse_parameter,
    set_parameter,
)

__all__ = ["PARAMETER_NAMES", "PRESETS", "Preset", "PresetError", "get_preset",
           "parse_parameter", "set_parameter"]


@dataclass(frozen=True)
class Preset:
    """A campaign preset: the converter preset ``gsc`` plus the entries a campaign samples."""

    gsc: GSCPreset
    sampled: tuple[str, ...]  # the parameters the paper varies for this configuration

    @property
    def name(self) -> str:
        return self.gsc.name

    @property
    def description(self) -> str:
        return self.gsc.description

    @property
    def M(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self.gsc.M

    @property
    def D(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self.gsc.D

    @property
    def K(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self.gsc.K

    @property
    def dual(self) -> bool:
        return self.gsc.dual

    @property
    def ties(self) -> tuple[tuple[str, str], ...]:
        """``(follower, leader)``: follower = leader (the converter preset's ties)."""
        return self.gsc.ties

    def matrices(self) -> dict[str, np.ndarray]:
        return self.gsc.matrices()


_SAMPLED = {
    "vsm": ("M22", "D22", "D11", "K11"),
    "vsm_extended": ("M11", "K22"),
    "vsm_coupled": ("D12",),
    "dvsm": ("M11", "M22", "D11", "D22", "K11", "K22"),
}
PRESETS: dict[str, Preset] = {name: Preset(GSC_PRESETS[name], sampled)
                              for name, sampled in _SAMPLED.items()}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise PresetError(f"preset: {name!r} is not one of {sorted(PRESETS)}") from None
