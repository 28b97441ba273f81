"""The result column names have one home (campaigns.columns), light enough for any reader."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from campaigns import analysis, chunk, columns
from storage import parquet

ROOT = Path(__file__).resolve().parents[2]


def test_one_home_for_the_names():
    assert analysis.RESULT_COLUMNS is columns.RESULT_COLUMNS
    assert chunk.RESULT_COLUMNS is columns.SIMULATED_COLUMNS
    assert analysis.INVALID_PARAMETERS is chunk.INVALID_PARAMETERS is columns.INVALID_PARAMETERS
    assert ("index", "sign", *columns.SIMULATED_COLUMNS, "wall_time_s") == columns.RESULT_COLUMNS
    assert len(set(columns.RESULT_COLUMNS)) == len(columns.RESULT_COLUMNS)
    # the Parquet layer keys rows by the same column (storage cannot import campaigns)
    assert columns.INDEX_COLUMN == parquet.INDEX_COLUMN


def test_readers_of_results_do_not_import_the_simulator():
    """analysis and the column names load without simcore (and numba)."""
    code = ("import sys; import campaigns.analysis, campaigns.columns, campaigns.jsonsafe; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('simcore', 'numba')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.stdout.strip() == "[]", out.stdout
