"""Peer comparison with ANDES (``validation/andes_trip.py``): the trip of a classical machine
(ieee14, the unit at bus 8) at t = 1 s, no governors, 10 s. One test against ANDES's stored
trajectories (no ANDES needed), one running ANDES itself (skipped where it is missing)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simcore.cases import case_from_dict
from validation.andes_classical import case_path
from validation.andes_trip import TRIPS, max_deviation, reference_path, simcore_run


def _stored(name: str) -> dict:
    ref = json.loads(reference_path(name).read_text())
    assert ref["trip_bus"] == TRIPS[name]
    return {"t": ref["t"], "v": {int(b): np.array(s) for b, s in ref["v"].items()},
            "omega": {int(b): np.array(s) for b, s in ref["omega"].items()}}


@pytest.mark.parametrize("name", sorted(TRIPS))
def test_classical_trip_matches_stored_andes_run(name):
    """The issue asks < 1e-3 pu; we get about 7e-7 pu (voltages and speeds), bound 1e-4."""
    ref = _stored(name)
    case = case_from_dict(json.loads(case_path(name).read_text()), source=name)
    ours = simcore_run(case, name)
    dev = max_deviation(ours, ref)
    assert dev["v"] < 1e-4, dev
    assert dev["omega"] < 1e-4, dev
    assert TRIPS[name] not in ref["omega"]  # the tripped unit's speed is not compared
    # the run does move: the lost infeed pulls every speed down well beyond that
    assert max(np.ptp(s) for s in ref["omega"].values()) > 1e-2
    assert max(np.ptp(s) for s in ref["v"].values()) > 1e-3


@pytest.mark.parametrize("name", sorted(TRIPS))
def test_classical_trip_matches_andes_live(name):
    """ANDES itself on the same case and event, over 4 s (the first 3 s after the trip: the
    stored test covers the whole 10 s and the script the rest): within 1e-3 pu."""
    pytest.importorskip("andes")
    from simcore.cases.psse_raw import read_raw
    from validation.andes_raw_check import andes_case_path
    from validation.andes_trip import andes_run

    raw = andes_case_path(name)
    ref = andes_run(raw, name, t_end=4.0)
    assert ref["t"][-1] == pytest.approx(4.0)
    dev = max_deviation(simcore_run(read_raw(raw), name, t_end=4.0), ref)
    assert dev["v"] < 1e-3 and dev["omega"] < 1e-3, dev
    assert max(np.ptp(s) for s in ref["omega"].values()) > 1e-3  # it moves
