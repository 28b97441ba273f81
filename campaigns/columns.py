"""The names of a campaign's result columns: one home, no imports.

A leaf module so that the readers of results (analysis, views, the REST service) learn the
column names without importing the simulator (``campaigns.chunk`` pulls in simcore and numba).

A results table (one Parquet row per realisation) holds, in this order: ``index``, the draw
columns (sampled parameters, ``sign``, ...; see ``campaigns.sampling.draw``), the
:data:`SIMULATED_COLUMNS` (``simcore.run.RunResult.table`` per realisation, plus any further
per-bus columns it adds), then ``wall_time_s``.

The grid-code columns (:data:`GRID_CODE_COLUMNS`, the bands of the spec's ``grid_code``
section) give per check the worst value and a nullable boolean ``*_ok``; the power-balance
columns (:data:`POWER_BALANCE_COLUMNS`) the residual of the balance in % and whether it is
within 1 %. Both are reported, never part of the verdict; NaN / NA where not simulated.
"""

from __future__ import annotations

__all__ = [
    "GRID_CODE_COLUMNS",
    "INDEX_COLUMN",
    "INVALID_PARAMETERS",
    "POWER_BALANCE_COLUMNS",
    "RESULT_COLUMNS",
    "SIGN_COLUMN",
    "SIMULATED_COLUMNS",
    "WALL_TIME_COLUMN",
]

#: The realisation index (the same name as ``storage.parquet.INDEX_COLUMN``, the file key).
INDEX_COLUMN = "index"
#: The sign of the first load step (a draw column, not a parameter).
SIGN_COLUMN = "sign"
#: The chunk's wall time over its size, s per realisation.
WALL_TIME_COLUMN = "wall_time_s"

#: Grid-code checks (``campaigns.chunk.check_columns``): worst value and pass/fail per check.
GRID_CODE_COLUMNS = (
    "grid_code_frequency_ok",
    "grid_code_frequency_worst_hz",
    "grid_code_voltage_ok",
    "grid_code_voltage_worst_pu",
    "grid_code_voltage_worst_kv",
    "grid_code_rocof_ok",
    "grid_code_rocof_worst_hz_s",
    "grid_code_ok",
)
#: Power balance (``simcore.powerbalance``): residual in % and whether it is within 1 %.
POWER_BALANCE_COLUMNS = ("power_balance_residual_pct", "power_balance_ok")

#: ``RunResult.table()`` columns and the check columns (``campaigns.chunk.check_columns``),
#: in the order ``campaigns.chunk.run_chunk`` writes them.
SIMULATED_COLUMNS = (
    "cf_settled",
    "eig_stable",
    "eig_fast_ok",
    "sim_ok",
    "limits_ok",
    "simulated",
    "failure_reason",
    "stable",
    "paper_stable",
    "max_real_eig",
    "fastest_decay",
    "fastest_oscillation",
    "mu_t_rho",
    "mu_t_omega",
    "mu_s_omega",
    "mu_s_v",
    "mu_ts",
    "final_frequency",
    "frequency_nadir",
    "frequency_zenith",
    "max_rocof_hz_s",
    "min_voltage",
    "max_voltage",
    "coi_nadir_hz",
    "coi_final_hz",
    "coi_rocof_hz_s",
    *GRID_CODE_COLUMNS,
    *POWER_BALANCE_COLUMNS,
)

#: The fixed (non-parameter) columns of a results table.
RESULT_COLUMNS = (INDEX_COLUMN, SIGN_COLUMN, *SIMULATED_COLUMNS, WALL_TIME_COLUMN)

#: ``failure_reason`` of draws the simulator cannot take (``M`` not positive semi-definite):
#: ``run_chunk`` marks them without simulating them.
INVALID_PARAMETERS = "invalid_parameters"
