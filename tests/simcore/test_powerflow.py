"""simcore.powerflow: WSCC 9-bus reference solution, failure reporting, variants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore.case import Load
from simcore.cases import load_case
from simcore.network import build_network, injections
from simcore.powerflow import PowerFlowError, solve_power_flow


@pytest.fixture(scope="module")
def wscc9():
    return load_case("wscc9")


@pytest.fixture(scope="module")
def pf(wscc9):
    return solve_power_flow(wscc9)


def _bus(case, pf, number):
    i = case.bus_index(number)
    return pf.v[i], np.rad2deg(pf.theta[i])


def test_wscc9_reference_solution(wscc9, pf):
    # Anderson-Fouad / Sauer-Pai WSCC 9-bus power flow
    assert _bus(wscc9, pf, 5)[0] == pytest.approx(0.99563, abs=1e-4)
    assert _bus(wscc9, pf, 2)[1] == pytest.approx(9.2800, abs=1e-4)
    assert _bus(wscc9, pf, 3)[1] == pytest.approx(4.6648, abs=1e-4)
    assert _bus(wscc9, pf, 1) == pytest.approx((1.04, 0.0))
    gens = {g.bus: k for k, g in enumerate(wscc9.generators)}
    assert pf.gen_p[gens[1]] == pytest.approx(0.71641, abs=1e-4)
    assert pf.gen_q[gens[1]] == pytest.approx(0.27046, abs=1e-4)
    assert pf.gen_q[gens[2]] == pytest.approx(0.06654, abs=1e-4)
    assert pf.gen_q[gens[3]] == pytest.approx(-0.10860, abs=1e-4)
    assert pf.gen_p[gens[2]] == pytest.approx(1.63)
    assert pf.gen_p[gens[3]] == pytest.approx(0.85)


def test_solution_satisfies_the_bus_balances(wscc9, pf):
    s = injections(build_network(wscc9), pf.v, pf.theta)
    spec = np.zeros(wscc9.n_bus, dtype=complex)
    for k, g in enumerate(wscc9.generators):
        spec[wscc9.bus_index(g.bus)] += pf.gen_p[k] + 1j * pf.gen_q[k]
    for ld in wscc9.loads:
        spec[wscc9.bus_index(ld.bus)] -= complex(ld.p, ld.q)
    np.testing.assert_allclose(s, spec, atol=1e-10)
    assert pf.max_mismatch < 1e-12
    assert pf.iterations <= 6


def test_frames_keep_bus_numbers(wscc9, pf):
    frame = pf.bus_frame()
    assert list(frame["bus"]) == wscc9.bus_numbers
    assert frame.loc[frame["bus"] == 2, "theta_deg"].item() == pytest.approx(9.2800, abs=1e-4)
    assert list(pf.generator_frame()["bus"]) == [1, 2, 3]


def test_non_convergence_names_a_bus(wscc9):
    heavy = dataclasses.replace(
        wscc9, loads=tuple(Load(ld.bus, 20 * ld.p, 20 * ld.q) for ld in wscc9.loads)
    )
    with pytest.raises(PowerFlowError, match=r"(P|Q) balance at bus \d+") as info:
        solve_power_flow(heavy)
    assert "wscc9" in str(info.value)


def test_lossless_variant_converges(wscc9):
    lossless = wscc9.lossless()
    assert all(br.r == 0.0 for br in lossless.branches)
    pf = solve_power_flow(lossless)
    assert pf.max_mismatch < 1e-12
    # no losses: the slack supplies exactly the load not covered by the PV generators
    total_load = sum(ld.p for ld in wscc9.loads)
    assert pf.gen_p.sum() == pytest.approx(total_load, abs=1e-10)
    assert pf.gen_p[0] == pytest.approx(total_load - 1.63 - 0.85, abs=1e-10)


def test_branch_outage_changes_the_solution(wscc9, pf):
    out = solve_power_flow(wscc9.without_branch(5))  # line 5-7
    assert out.max_mismatch < 1e-12
    assert not np.allclose(out.theta, pf.theta)
