"""Settings of the power flow (:func:`simcore.powerflow.solve_power_flow`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class PowerFlowOptions:
    """How the Newton-Raphson power flow runs and when it stops; powers in pu system base.

    Convergence: the largest equation mismatch falls below ``tol`` (absolute), or below
    ``rel_tol`` times the flow scale ``max_i v_i sum_j |Y_ij| v_j`` (what round-off in the
    injections is proportional to). When the mismatch stops falling (``stall_iters``
    iterations in a row without halving it) the power flow stops: converged if the mismatch
    is below ``stall_tol``, else it raises. ``max_iter`` counts every Newton iteration,
    those after reactive-limit switching included.

    ``q_limits``: generators hold their voltage only within ``[q_min, q_max]``; a unit at a
    limit is held there (PV -> PQ) and released when the voltage would move the other way.
    """

    q_limits: bool = True
    tol: float = 1e-12
    rel_tol: float = 1e-14
    stall_tol: float = 1e-9
    stall_iters: int = 3
    max_iter: int = 50
    q_check_tol: float = 0.1
    """Reactive limits are checked once the mismatch is below this (and at convergence)."""
    max_switch_rounds: int = 30

    def __post_init__(self) -> None:
        for name in ("tol", "rel_tol", "stall_tol", "q_check_tol"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or value < 0:
                raise ValueError(f"PowerFlowOptions.{name}: must be a finite number >= 0, "
                                 f"got {value!r}")
        for name in ("stall_iters", "max_iter", "max_switch_rounds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"PowerFlowOptions.{name}: must be an integer >= 1, "
                                 f"got {value!r}")
        if not isinstance(self.q_limits, bool):
            raise ValueError(f"PowerFlowOptions.q_limits: must be True or False, "
                             f"got {self.q_limits!r}")

    def as_dict(self) -> dict:
        return asdict(self)
