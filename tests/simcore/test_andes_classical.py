"""Peer comparison with ANDES (``validation/andes_classical.py``): classical machines on
ANDES's wscc9 and ieee14 grids, a sustained constant-power load step, 10 s. The references
are ANDES's trajectories stored by the script; this test needs no ANDES."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from simcore.cases import case_from_dict
from validation.andes_classical import (
    STEPS,
    case_dict,
    case_path,
    max_deviation,
    reference_path,
    simcore_run,
)


@pytest.mark.parametrize("name", sorted(STEPS))
def test_classical_machines_match_andes(name):
    """The issue asks < 1e-3 pu on bus voltages and machine speeds; we get about 6e-6 pu
    (voltages) and 5e-7 pu (speeds), so the bound here is 1e-4."""
    ref = json.loads(reference_path(name).read_text())
    assert tuple(ref["step"].values()) == STEPS[name]
    case = case_from_dict(json.loads(case_path(name).read_text()), source=name)
    ours = simcore_run(case, name)
    ref = {"t": ref["t"], "v": {int(b): np.array(s) for b, s in ref["v"].items()},
           "omega": {int(b): np.array(s) for b, s in ref["omega"].items()}}
    dev = max_deviation(ours, ref)
    assert dev["v"] < 1e-4, dev
    assert dev["omega"] < 1e-4, dev
    # the run does move: the step changes voltages and speeds well beyond that
    assert max(np.ptp(s) for s in ref["v"].values()) > 1e-2
    assert max(np.ptp(s) for s in ref["omega"].values()) > 1e-4


@pytest.mark.parametrize("name", sorted(STEPS))
def test_stored_case_is_what_the_raw_reader_reads(name):
    """The stored grid is our RAW reader's reading of ANDES's file (where ANDES is installed)."""
    pytest.importorskip("andes")
    from simcore.cases.psse_raw import read_raw
    from validation.andes_raw_check import andes_case_path

    case = read_raw(andes_case_path(name))
    assert case_dict(case) == json.loads(case_path(name).read_text())
    stored = case_from_dict(json.loads(case_path(name).read_text()), source=name)
    assert replace(stored, name=case.name) == case
