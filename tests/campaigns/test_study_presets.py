"""The large-grid presets: the WSCC presets' parameters on ACTIVSg2000 with the study's fleet
and event, valid specs for the campaign path (a run is in bench/bench_study_campaign.py)."""

from __future__ import annotations

import pytest

from campaigns.spec import LargestInfeedTripSpec, spec_from_preset


@pytest.mark.parametrize("name", ["vsm", "vsm_coupled", "dvsm"])
def test_activsg2000_presets_sample_the_wscc_parameters(name):
    big, small = spec_from_preset(f"activsg2000_{name}"), spec_from_preset(name)
    assert big.name == f"activsg2000_{name}"
    assert big.grid.case == "activsg2000" and big.grid.replace == "synchronous"
    assert big.grid.renewables == "constant-power"
    assert big.parameters == small.parameters and big.ties == small.ties
    # the same converters, with the filter in pu of each rating (the paper's physical one on WSCC)
    assert big.gsc.model_copy(update={"filter": None}) == small.gsc
    assert small.gsc.filter is None and big.gsc.filter.per_unit
    assert big.contingency == [LargestInfeedTripSpec(type="largest_infeed_trip", n=1, time=1.0)]
    assert big.simulation == small.simulation and big.criteria == small.criteria
    assert big.n_realisations == 200 and big.chunk_size <= 4
