"""simcore.powerflow on public utility-scale cases, against solutions computed elsewhere.

- ACTIVSg2000 (built in: PSS/E RAW + DYR): the solution stored in the RAW file (bus VM, VA)
  and each machine's stored QG.
- MATPOWER ``case300.m`` and ``GBnetwork.m`` (shipped by ANDES): ANDES 2.0's power flow of the
  same files, stored in ``tests/data/andes_matpower_pf.json`` by
  ``validation/andes_matpower_pf.py`` (reactive limits off on both sides, ANDES's default).
- ACTIVSg10k (``/work/shared/cases``, not vendored): the solution stored in the file.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from simcore.case import Case
from simcore.cases import builtin_case_path, builtin_cases, load_case
from simcore.cases.matpower import read_matpower
from simcore.powerflow import PowerFlowOptions, solve_power_flow

DATA = Path(__file__).resolve().parents[1] / "data"
ACTIVSG10K = Path("/work/shared/cases/activsg10k/case_ACTIVSg10k.m")


def _stored_deviation(case: Case, pf) -> tuple[float, float]:
    """Max |dV| (pu) and |d theta| (deg) from the case's stored bus solution, angles aligned
    at the (first) slack bus."""
    vm = np.array([b.vm for b in case.buses])
    va = np.array([b.va_deg for b in case.buses])
    ref = next(i for i, b in enumerate(case.buses) if b.kind == "slack")
    theta = np.rad2deg(pf.theta)
    return (float(np.max(np.abs(pf.v - vm))),
            float(np.max(np.abs((theta - theta[ref]) - (va - va[ref])))))


@pytest.fixture(scope="module")
def activsg2000():
    return load_case("activsg2000")


def test_activsg2000_is_built_in_with_its_dyr_file(activsg2000):
    assert "activsg2000" in builtin_cases()
    path = builtin_case_path("activsg2000")
    assert path.is_file() and "shared" not in path.parts
    assert activsg2000.n_bus == 2000 and len(activsg2000.generators) == 432
    assert activsg2000.dynamics is not None
    assert activsg2000.dynamics.file.endswith("ACTIVSg2000.dyr")


def test_activsg2000_reproduces_the_stored_solution(activsg2000):
    pf = solve_power_flow(activsg2000)
    dv, dtheta = _stored_deviation(activsg2000, pf)
    assert dv < 1e-3 and dtheta < 0.05, (dv, dtheta)
    assert pf.max_mismatch < 1e-10
    # each machine's Q, shared by RMPCT within its plant and held at its own limits
    q_stored = np.array([g.q for g in activsg2000.generators])
    assert np.max(np.abs(pf.gen_q - q_stored)) < 1e-3
    assert np.count_nonzero(pf.q_limit) > 100  # the stored case has many units at a limit


def test_activsg2000_without_q_limits_misses_the_stored_solution(activsg2000):
    pf = solve_power_flow(activsg2000, PowerFlowOptions(q_limits=False))
    dv, _ = _stored_deviation(activsg2000, pf)
    assert dv > 1e-2  # the limits are what makes the difference


def _andes_file(rel: str) -> Path:
    andes = pytest.importorskip("andes")
    path = Path(andes.__file__).parent / "cases" / rel
    if not path.is_file():
        pytest.skip(f"{path} not shipped by this ANDES")
    return path


@pytest.mark.parametrize(("name", "rel"), [("case300", "matpower/case300.m"),
                                           ("GBnetwork", "GBnetwork/GBnetwork.m")])
def test_matpower_cases_match_andes_without_q_limits(name, rel):
    """ANDES adds 1e-8 pu to every branch r and x: 1e-6 as read, 1e-9 with that added."""
    case = read_matpower(_andes_file(rel))
    ref = json.loads((DATA / "andes_matpower_pf.json").read_text())[name]
    pos = [case.bus_index(b) for b in ref["bus"]]
    eps = replace(case, branches=tuple(replace(br, r=br.r + 1e-8, x=br.x + 1e-8)
                                       for br in case.branches))
    for variant, tol in ((case, 1e-6), (eps, 1e-9)):
        pf = solve_power_flow(variant, PowerFlowOptions(q_limits=False))
        assert pf.max_mismatch < 1e-8
        assert np.max(np.abs(pf.v[pos] - ref["v"])) < tol
        assert np.max(np.abs(np.deg2rad(np.rad2deg(pf.theta[pos]) - ref["theta_deg"]))) < \
            tol * 10


@pytest.mark.parametrize("rel", ["matpower/case300.m", "GBnetwork/GBnetwork.m"])
def test_matpower_cases_solve_with_q_limits(rel):
    case = read_matpower(_andes_file(rel))
    pf = solve_power_flow(case)
    assert pf.max_mismatch < 1e-8
    q_min = np.array([g.q_min for g in case.generators])
    q_max = np.array([g.q_max for g in case.generators])
    regulating = np.array([case.buses[case.bus_index(g.bus)].kind == "pv"
                           for g in case.generators])
    assert np.all(pf.gen_q[regulating] <= q_max[regulating] + 1e-8)
    assert np.all(pf.gen_q[regulating] >= q_min[regulating] - 1e-8)


@pytest.mark.skipif(not ACTIVSG10K.is_file(), reason=f"{ACTIVSG10K} not present")
def test_activsg10k_reproduces_the_stored_solution():
    case = read_matpower(ACTIVSG10K)
    pf = solve_power_flow(case)
    dv, dtheta = _stored_deviation(case, pf)
    assert dv < 1e-3, (dv, dtheta)
    assert pf.max_mismatch < 1e-8
