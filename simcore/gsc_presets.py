"""GSC converter presets: the paper's configurations (Sec. IV-A) as base matrices, pu device base.

The numbers are our defaults (the paper gives ranges, not a base point); the equations they
parametrise are :mod:`simcore.models.gsc`.

- ``vsm``: virtual inertia ``M22`` = 2H (H = 5 s), frequency damping ``D22`` = 20 (5 % droop),
  voltage droop ``K11`` = 20 (5 %) with time constant ``D11 / K11`` = 0.05 s;
- ``vsm_extended``: VSM plus an inertia on ``ln e`` (``M11``) and integral frequency control
  (``K22``);
- ``vsm_coupled``: VSM plus symmetric damping couplings ``D12 = D21`` (a tie: setting ``D12``
  sets ``D21``);
- ``dvsm``: the dual ordering (active power drives the magnitude), which needs angle stiffness;
  a point found stable by a Monte Carlo run of this model (about 0.5 % of random draws are).

Which parameters a campaign samples for each is decided above simcore, by the campaign
layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PARAMETER_NAMES = tuple(f"{m}{i}{j}" for m in "MDK" for i in (1, 2) for j in (1, 2))
"""Names of the matrix entries, ``M11`` ... ``K22`` (row, column 1-based)."""


class PresetError(ValueError):
    """Unknown preset or parameter name."""


@dataclass(frozen=True)
class GSCPreset:
    """A converter configuration: base matrices ``M, D, K`` (pu device base) and the ordering."""

    name: str
    description: str
    M: tuple[tuple[float, float], tuple[float, float]]
    D: tuple[tuple[float, float], tuple[float, float]]
    K: tuple[tuple[float, float], tuple[float, float]]
    dual: bool
    ties: tuple[tuple[str, str], ...] = ()
    """``(follower, leader)`` pairs: the configuration keeps ``follower = leader``."""

    def matrices(self) -> dict[str, np.ndarray]:
        """``{"M", "D", "K"}`` -> fresh ``(2, 2)`` float arrays."""
        return {"M": np.array(self.M, float), "D": np.array(self.D, float),
                "K": np.array(self.K, float)}


GSC_PRESETS: dict[str, GSCPreset] = {
    p.name: p
    for p in (
        GSCPreset("vsm", "Virtual synchronous machine: M22, D22 (frequency), D11, K11 (voltage)",
                  M=((0.0, 0.0), (0.0, 10.0)), D=((1.0, 0.0), (0.0, 20.0)),
                  K=((20.0, 0.0), (0.0, 0.0)), dual=False),
        GSCPreset("vsm_extended", "VSM with inertia on ln e (M11) and integral frequency "
                  "control (K22)", M=((0.01, 0.0), (0.0, 10.0)), D=((1.0, 0.0), (0.0, 20.0)),
                  K=((20.0, 0.0), (0.0, 0.1)), dual=False),
        GSCPreset("vsm_coupled", "VSM with symmetric damping couplings D12 = D21",
                  M=((0.0, 0.0), (0.0, 10.0)), D=((1.0, 0.1), (0.1, 20.0)),
                  K=((20.0, 0.0), (0.0, 0.0)), dual=False, ties=(("D21", "D12"),)),
        GSCPreset("dvsm", "Dual VSM: p drives ln e, q drives the angle; needs K22 > 0",
                  M=((0.03, 0.0), (0.0, 0.08)), D=((1.8, 0.0), (0.0, 0.36)),
                  K=((15.0, 0.0), (0.0, 2.6)), dual=True),
    )
}


def get_gsc_preset(name: str) -> GSCPreset:
    """The converter preset ``name``; raises :class:`PresetError` naming the known ones."""
    try:
        return GSC_PRESETS[name]
    except KeyError:
        raise PresetError(f"preset: {name!r} is not one of {sorted(GSC_PRESETS)}") from None


def parse_parameter(name: str) -> tuple[str, int, int]:
    """``"D12"`` -> ``("D", 0, 1)``; raises :class:`PresetError` for anything else."""
    if name not in PARAMETER_NAMES:
        raise PresetError(f"parameter: {name!r} is not one of {', '.join(PARAMETER_NAMES)}")
    return name[0], int(name[1]) - 1, int(name[2]) - 1


def set_parameter(mats: dict[str, np.ndarray], name: str, value) -> None:
    """Set entry ``name`` (e.g. ``"M22"``) of the matrices in ``mats`` (shape ``(..., 2, 2)``)."""
    m, i, j = parse_parameter(name)
    mats[m][..., i, j] = value
