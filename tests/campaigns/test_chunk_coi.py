"""campaigns.chunk: the CoI, grid-code and power-balance result columns, through Parquet."""

from __future__ import annotations

import numpy as np
import pandas as pd

from campaigns.chunk import RESULT_COLUMNS, prepare, run_chunk
from campaigns.spec import spec_from_preset
from storage import parquet

NEW = ("coi_nadir_hz", "coi_final_hz", "coi_rocof_hz_s")


def test_new_columns_are_consistent_and_survive_parquet(tmp_path):
    spec = spec_from_preset("vsm", n_realisations=16, simulation={"t_end": 3.0})
    table = run_chunk(spec, prepare(spec), np.arange(16))
    assert set(NEW) <= set(RESULT_COLUMNS) and set(NEW) <= set(table.columns)
    done = table["simulated"].to_numpy(dtype=bool)
    assert done.any()
    sim = table[done]
    np.testing.assert_allclose(sim["coi_final_hz"], 60.0 * sim["final_frequency"], rtol=1e-14)
    assert (sim["coi_nadir_hz"] <= sim["coi_final_hz"] + 1e-9).all()
    assert (sim["coi_rocof_hz_s"] > 0).all()
    assert table.loc[~done, list(NEW)].isna().all().all()
    parquet.write_chunk(tmp_path, "c1", 0, table)
    back = parquet.read_results(tmp_path, "c1", columns=list(NEW))
    pd.testing.assert_frame_equal(back.reset_index(drop=True),
                                  table[list(NEW)].reset_index(drop=True), check_dtype=False)
