"""Newton-Raphson power flow (polar, sparse) with generator reactive limits, remote voltage
regulation shared by ``rmpct``, and zero-impedance branches merged.

:func:`solve_power_flow` is the entry point; :class:`PowerFlowOptions` its settings.
"""

from simcore.powerflow.options import PowerFlowOptions
from simcore.powerflow.result import PowerFlowError, PowerFlowResult
from simcore.powerflow.solve import solve_power_flow

__all__ = ["PowerFlowError", "PowerFlowOptions", "PowerFlowResult", "solve_power_flow"]
