"""The solved operating point and the power-flow error."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from simcore.case import Case


class PowerFlowError(RuntimeError):
    """The power flow did not converge; the message names the worst bus and equation."""


@dataclass(frozen=True)
class PowerFlowResult:
    """Solved operating point; arrays in bus order of ``case.buses``, pu system base, radians.

    ``q_limit (n_gen,)``: +1 where a unit ended at ``q_max``, -1 at ``q_min``, else 0."""

    case: Case
    v: np.ndarray  # (n_bus,)
    theta: np.ndarray  # (n_bus,) rad
    gen_p: np.ndarray  # (n_gen,) pu system base
    gen_q: np.ndarray  # (n_gen,)
    iterations: int
    max_mismatch: float
    q_limit: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int8))

    def bus_frame(self) -> pd.DataFrame:
        return pd.DataFrame(
            {"bus": self.case.bus_numbers, "v": self.v, "theta_deg": np.rad2deg(self.theta)}
        )

    def generator_frame(self) -> pd.DataFrame:
        return pd.DataFrame(
            {"bus": [g.bus for g in self.case.generators], "p": self.gen_p, "q": self.gen_q}
        )
