"""The classical ACTIVSg2000 of the ANDES side by side (validation/activsg2000_classical.py)."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.cases import builtin_case_files, load_case
from simcore.cases.psse_dyr import read_dyr
from simcore.powerflow import PowerFlowOptions, solve_power_flow
from validation.activsg2000_classical import (
    RENEWABLE_H,
    RENEWABLE_XD,
    largest_generator,
    machine_constants,
    solved_voltages,
    write_classical_case,
)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    raw, dyr = builtin_case_files("activsg2000")
    voltages = solved_voltages(raw)
    raw_c, dyr_c = write_classical_case(raw, dyr, tmp_path_factory.mktemp("gencls"), voltages)
    return raw, dyr, raw_c, dyr_c, voltages


def test_every_in_service_unit_gets_gencls_with_its_record(written):
    raw, dyr, raw_c, dyr_c, _ = written
    original = load_case(raw, dyr=dyr)
    constants = machine_constants(dyr)
    case = load_case(raw_c)
    records = {(r.bus, r.machine_id): r for r in read_dyr(dyr_c).records}
    assert {r.model for r in records.values()} == {"GENCLS"}
    assert len(records) == len(case.generators) == len(original.generators)
    for gen in case.generators:
        h, d, xd = constants.get((gen.bus, gen.machine_id), (RENEWABLE_H, 0.0, RENEWABLE_XD))
        assert records[(gen.bus, gen.machine_id)].params == pytest.approx((h, d), abs=1e-6)
        assert gen.x_source == pytest.approx(xd, abs=1e-5)
        assert gen.r_source == 0.0
    # the 109 wind and solar units have no machine record; 98 of them are in service
    assert sum((g.bus, g.machine_id) not in constants for g in case.generators) == 98


def test_plain_power_flow_of_the_written_case_is_the_limited_one(written):
    """With the solved voltages as set-points, a power flow without reactive limits or remote
    regulation (ANDES's) lands on the operating point with them."""
    raw, _, raw_c, _, voltages = written
    pf = solve_power_flow(load_case(raw_c), PowerFlowOptions(q_limits=False))
    case = load_case(raw_c)
    v = np.array([voltages[b] for b in case.bus_numbers])
    assert np.max(np.abs(pf.v - v)) < 1e-8
    limited = solve_power_flow(load_case(raw))
    assert np.max(np.abs(pf.theta - limited.theta)) < 1e-8


def test_largest_generator_is_the_nuclear_unit(written):
    bus, mid, mw = largest_generator(written[2])
    assert (bus, mid) == (7099, "1") and mw == pytest.approx(1350.519)
