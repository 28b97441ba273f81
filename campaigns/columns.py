"""The names of a campaign's result columns: one home, no imports.

A leaf module so that the readers of results (analysis, views, the REST service) learn the
column names without importing the simulator (``campaigns.chunk`` pulls in simcore and numba).

A results table (one Parquet row per realisation) holds, in this order: ``index``, the draw
columns (sampled parameters, ``sign``, ...; see ``campaigns.sampling.draw``), the
:data:`SIMULATED_COLUMNS` (``simcore.run.RunResult.table`` per realisation, plus any further
per-bus columns it adds), then ``wall_time_s``.
"""

from __future__ import annotations

__all__ = [
    "INDEX_COLUMN",
    "INVALID_PARAMETERS",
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

#: ``RunResult.table()`` columns, in the order ``campaigns.chunk.run_chunk`` writes them.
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
)

#: The fixed (non-parameter) columns of a results table.
RESULT_COLUMNS = (INDEX_COLUMN, SIGN_COLUMN, *SIMULATED_COLUMNS, WALL_TIME_COLUMN)

#: ``failure_reason`` of draws the simulator cannot take (``M`` not positive semi-definite):
#: ``run_chunk`` marks them without simulating them.
INVALID_PARAMETERS = "invalid_parameters"
