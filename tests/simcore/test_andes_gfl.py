"""Peer comparison with ANDES (``validation/andes_gfl.py``): one REGC_A + REEC_A plant at bus 3
of ANDES's ieee14 grid (constant Q; local voltage control), classical machines elsewhere, a
sustained constant-power load step, 10 s. The references are ANDES's trajectories stored by
the script (this test needs no ANDES); the live check runs ANDES where it is installed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from simcore.cases import case_from_dict
from validation.andes_classical import STEPS, case_path
from validation.andes_gfl import (
    NAME,
    PLANT_BUS,
    SCENARIOS,
    max_deviation,
    reference_path,
    simcore_run,
)

# the issue asks < 1e-3 pu; measured (stored 0.1 s samples): |dv| <= 1.9e-6, |dP| <= 1.2e-7,
# |dQ| <= 1.4e-5 pu
BOUND = {"v": 1e-5, "p": 1e-5, "q": 5e-5}


def _reference(mode: str) -> dict:
    ref = json.loads(reference_path(mode).read_text())
    assert ref["mode"] == mode and ref["plant_bus"] == PLANT_BUS
    assert tuple(ref["step"].values()) == STEPS[NAME]
    return {"t": ref["t"], "v": {int(b): np.array(s) for b, s in ref["v"].items()},
            "p": np.array(ref["p"]), "q": np.array(ref["q"])}


@pytest.mark.parametrize("mode", sorted(SCENARIOS))
def test_gfl_plant_matches_andes(mode):
    ref = _reference(mode)
    case = case_from_dict(json.loads(case_path(NAME).read_text()), source=NAME)
    dev = max_deviation(simcore_run(case, mode), ref)
    assert all(dev[k] < BOUND[k] for k in BOUND), dev
    # the run does move: the plant's power and the voltages change well beyond the bounds
    assert np.ptp(ref["p"]) > 1e-4
    assert max(np.ptp(s) for s in ref["v"].values()) > 1e-2
    if mode == "v":
        assert np.ptp(ref["q"]) > 1e-2  # the voltage controller answers the step


def test_live_against_andes():
    """ANDES itself (4 s, voltage control), where it is installed."""
    pytest.importorskip("andes")
    from simcore.cases.psse_raw import read_raw
    from validation.andes_gfl import andes_run
    from validation.andes_raw_check import andes_case_path

    raw = andes_case_path(NAME)
    case = read_raw(raw)
    v0 = next(g.v_set for g in case.generators if g.bus == PLANT_BUS)
    ref = andes_run(raw, "v", v0, t_end=4.0)
    dev = max_deviation(simcore_run(case, "v", t_end=4.0), ref)
    assert all(dev[k] < BOUND[k] for k in BOUND), dev
