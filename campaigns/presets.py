"""GSC presets: the paper's configurations (Sec. IV-A), as base matrices on the device base.

The numbers are our defaults (the paper gives ranges, not a base point); each preset also names
the parameters the paper samples for it (log-uniform over [0.01, 100]).

- ``vsm``: virtual inertia ``M22`` = 2H (H = 5 s), frequency damping ``D22`` = 20 (5 % droop),
  voltage droop ``K11`` = 20 (5 %) with time constant ``D11 / K11`` = 0.05 s;
- ``vsm_extended``: VSM plus an inertia on ``ln e`` (``M11``) and integral frequency control
  (``K22``);
- ``vsm_coupled``: VSM plus symmetric damping couplings ``D12 = D21``;
- ``dvsm``: the dual ordering (active power drives the magnitude), which needs angle stiffness;
  a point found stable by a Monte Carlo run of this model (about 0.5 % of random draws are).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PARAMETER_NAMES = tuple(f"{m}{i}{j}" for m in "MDK" for i in (1, 2) for j in (1, 2))


class PresetError(ValueError):
    """Unknown preset or parameter name."""


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    M: tuple[tuple[float, float], tuple[float, float]]
    D: tuple[tuple[float, float], tuple[float, float]]
    K: tuple[tuple[float, float], tuple[float, float]]
    dual: bool
    sampled: tuple[str, ...]  # the parameters the paper varies for this configuration
    ties: tuple[tuple[str, str], ...] = ()  # (follower, leader): follower = leader

    def matrices(self) -> dict[str, np.ndarray]:
        return {"M": np.array(self.M, float), "D": np.array(self.D, float),
                "K": np.array(self.K, float)}


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset("vsm", "Virtual synchronous machine: M22, D22 (frequency), D11, K11 (voltage)",
               M=((0.0, 0.0), (0.0, 10.0)), D=((1.0, 0.0), (0.0, 20.0)),
               K=((20.0, 0.0), (0.0, 0.0)), dual=False,
               sampled=("M22", "D22", "D11", "K11")),
        Preset("vsm_extended", "VSM with inertia on ln e (M11) and integral frequency control "
               "(K22)", M=((0.01, 0.0), (0.0, 10.0)), D=((1.0, 0.0), (0.0, 20.0)),
               K=((20.0, 0.0), (0.0, 0.1)), dual=False, sampled=("M11", "K22")),
        Preset("vsm_coupled", "VSM with symmetric damping couplings D12 = D21",
               M=((0.0, 0.0), (0.0, 10.0)), D=((1.0, 0.1), (0.1, 20.0)),
               K=((20.0, 0.0), (0.0, 0.0)), dual=False, sampled=("D12",),
               ties=(("D21", "D12"),)),
        Preset("dvsm", "Dual VSM: p drives ln e, q drives the angle; needs K22 > 0",
               M=((0.03, 0.0), (0.0, 0.08)), D=((1.8, 0.0), (0.0, 0.36)),
               K=((15.0, 0.0), (0.0, 2.6)), dual=True,
               sampled=("M11", "M22", "D11", "D22", "K11", "K22")),
    )
}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise PresetError(f"preset: {name!r} is not one of {sorted(PRESETS)}") from None


def parse_parameter(name: str) -> tuple[str, int, int]:
    """``"D12"`` -> ``("D", 0, 1)``; raises :class:`PresetError` for anything else."""
    if name not in PARAMETER_NAMES:
        raise PresetError(f"parameter: {name!r} is not one of {', '.join(PARAMETER_NAMES)}")
    return name[0], int(name[1]) - 1, int(name[2]) - 1


def set_parameter(mats: dict[str, np.ndarray], name: str, value) -> None:
    """Set entry ``name`` (e.g. ``"M22"``) of the matrices in ``mats`` (shape ``(..., 2, 2)``)."""
    m, i, j = parse_parameter(name)
    mats[m][..., i, j] = value
