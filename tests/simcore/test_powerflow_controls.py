"""simcore.powerflow: reactive limits (both directions), remote regulation shared by rmpct,
zero-impedance branches, the relative tolerance and stagnation, options and error messages.

The small cases are checked against results computed here without the Newton solver: the
two-bus line's closed form (``scipy.optimize.brentq`` on the receiving-end voltage), the bus
balances of the network model, or the same grid written without the feature under test.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from simcore.case import Branch, Bus, Case, CaseError, Generator, Load, Shunt
from simcore.cases import load_case
from simcore.network import ZERO_IMPEDANCE_X, build_network, injections
from simcore.powerflow import PowerFlowError, PowerFlowOptions, solve_power_flow

X = 0.2  # pu, the two-bus line
NO_LIMITS = PowerFlowOptions(q_limits=False)


def _two_bus(q_min: float, q_max: float, load_q: float, q0: float = 0.0,
             b_shunt: float = 0.0) -> Case:
    """Slack bus 1 at 1 pu, a lossless line j0.2, bus 2 with a 1.0 + j``load_q`` load and a
    unit (P = 0.5, v_set = 1.0, ``q0`` its stored output) with limits ``[q_min, q_max]``."""
    return Case(
        name="two-bus", base_mva=100.0, f_hz=60.0,
        buses=(Bus(1, "slack", vm=1.0), Bus(2, "pv")),
        loads=(Load(2, 1.0, load_q),),
        shunts=(Shunt(2, 0.0, b_shunt),) if b_shunt else (),
        generators=(Generator(1, 0.0, 1.0, 100.0, name="G1"),
                    Generator(2, 0.5, 1.0, 100.0, q_min=q_min, q_max=q_max, q=q0, name="G2")),
        branches=(Branch(1, 2, 0.0, X),),
    )


def _two_bus_voltage(p2: float, q2: float, b_shunt: float = 0.0) -> tuple[float, float]:
    """Closed form of the two-bus line: bus 2 voltage and angle (rad) for a net injection
    ``p2 + j q2`` at bus 2 (the high-voltage root), ``v1 = 1``.

    ``p2 = v sin(d) / X``, ``q2 = (v^2 - v cos(d)) / X - b v^2`` with ``d = theta2``."""

    def residual(v: float) -> float:
        s = p2 * X / v
        return (v * v - v * math.sqrt(1.0 - s * s)) / X - b_shunt * v * v - q2

    v = brentq(residual, 0.6, 1.5, xtol=1e-15)
    return v, math.asin(p2 * X / v)


def test_a_unit_at_its_upper_limit_stops_holding_its_voltage():
    case = _two_bus(q_min=-1.0, q_max=0.3, load_q=0.6)
    free = solve_power_flow(case, NO_LIMITS)
    assert free.v[1] == 1.0 and free.gen_q[1] > 0.3  # without limits it needs more than 0.3
    pf = solve_power_flow(case)
    assert list(pf.q_limit) == [0, 1]
    assert pf.gen_q[1] == pytest.approx(0.3, abs=1e-12)
    v, theta = _two_bus_voltage(0.5 - 1.0, 0.3 - 0.6)
    assert pf.v[1] == pytest.approx(v, abs=1e-10) and pf.v[1] < 1.0
    assert pf.theta[1] == pytest.approx(theta, abs=1e-10)


def test_a_unit_at_its_lower_limit_stops_holding_its_voltage():
    case = _two_bus(q_min=-0.1, q_max=1.0, load_q=0.0, b_shunt=1.5)  # a big capacitor
    pf = solve_power_flow(case)
    assert list(pf.q_limit) == [0, -1]
    assert pf.gen_q[1] == pytest.approx(-0.1, abs=1e-12)
    v, _ = _two_bus_voltage(0.5 - 1.0, -0.1, b_shunt=1.5)
    assert pf.v[1] == pytest.approx(v, abs=1e-10) and pf.v[1] > 1.0


def test_a_unit_stored_at_a_limit_is_released_when_the_voltage_would_move_back():
    # stored output at q_max (a solved case's state), but the light load needs less
    case = _two_bus(q_min=-1.0, q_max=0.3, load_q=0.0, q0=0.3)
    pf = solve_power_flow(case)
    assert list(pf.q_limit) == [0, 0]
    assert pf.v[1] == pytest.approx(1.0, abs=1e-12)
    v_free, _ = _two_bus_voltage(0.5 - 1.0, pf.gen_q[1])
    assert v_free == pytest.approx(1.0, abs=1e-10)  # the closed form agrees on the Q it uses
    assert -1.0 < pf.gen_q[1] < 0.3
    # the same from the lower limit
    low = solve_power_flow(_two_bus(q_min=0.05, q_max=1.0, load_q=0.5, q0=0.05))
    assert list(low.q_limit) == [0, 0] and low.v[1] == pytest.approx(1.0, abs=1e-12)


def test_q_limits_off_keeps_every_voltage():
    pf = solve_power_flow(_two_bus(q_min=-1.0, q_max=0.3, load_q=0.6, q0=0.3), NO_LIMITS)
    assert list(pf.q_limit) == [0, 0] and pf.v[1] == 1.0


def _remote(rmpct: tuple[float, float], q_max: tuple[float, float] = (9.0, 9.0)) -> Case:
    """Slack 1; plants at buses 2 and 3 both regulate load bus 4 at 1.0 pu."""
    g2 = Generator(2, 0.3, 1.0, 100.0, q_min=-9.0, q_max=q_max[0], reg_bus=4, rmpct=rmpct[0])
    g3 = Generator(3, 0.3, 1.0, 100.0, q_min=-9.0, q_max=q_max[1], reg_bus=4, rmpct=rmpct[1])
    return Case(
        name="remote", base_mva=100.0, f_hz=60.0,
        buses=(Bus(1, "slack", vm=1.02), Bus(2, "pv"), Bus(3, "pv"), Bus(4, "pq")),
        loads=(Load(4, 1.2, 0.8),),
        generators=(Generator(1, 0.0, 1.02, 100.0), g2, g3),
        branches=(Branch(1, 4, 0.01, 0.3), Branch(2, 4, 0.01, 0.1), Branch(3, 4, 0.01, 0.15),
                  Branch(2, 3, 0.02, 0.4)),
    )


def _balance_error(case: Case, pf) -> float:
    """Largest bus-balance error of ``pf`` in the network model (generation less load)."""
    s = injections(build_network(case), pf.v, pf.theta)
    spec = np.zeros(case.n_bus, dtype=complex)
    for k, g in enumerate(case.generators):
        spec[case.bus_index(g.bus)] += complex(pf.gen_p[k], pf.gen_q[k])
    for ld in case.loads:
        spec[case.bus_index(ld.bus)] -= ld.demand(pf.v[case.bus_index(ld.bus)])
    return float(np.max(np.abs(s - spec)))


def test_two_plants_regulating_one_bus_share_by_rmpct():
    case = _remote((30.0, 70.0))
    pf = solve_power_flow(case)
    assert pf.v[case.bus_index(4)] == pytest.approx(1.0, abs=1e-12)  # the regulated bus
    assert pf.v[case.bus_index(2)] != pytest.approx(1.0, abs=1e-3)  # the plants' own are free
    assert pf.gen_q[2] / pf.gen_q[1] == pytest.approx(70.0 / 30.0, rel=1e-10)
    assert _balance_error(case, pf) < 1e-10
    other = solve_power_flow(_remote((50.0, 50.0)))
    assert other.gen_q[2] == pytest.approx(other.gen_q[1], rel=1e-10)
    assert other.v[3] == pytest.approx(1.0, abs=1e-12)


def test_a_remote_plant_at_its_limit_leaves_the_rest_to_the_other():
    shared = solve_power_flow(_remote((30.0, 70.0)))
    cap = 0.5 * shared.gen_q[2]
    case = _remote((30.0, 70.0), q_max=(9.0, cap))
    pf = solve_power_flow(case)
    assert list(pf.q_limit) == [0, 0, 1]
    assert pf.gen_q[2] == pytest.approx(cap, abs=1e-12)
    assert pf.v[case.bus_index(4)] == pytest.approx(1.0, abs=1e-12)  # plant 2 holds it
    assert pf.gen_q[1] > shared.gen_q[1]
    assert _balance_error(case, pf) < 1e-10
    both = solve_power_flow(_remote((30.0, 70.0), q_max=(0.1, 0.1)))
    assert list(both.q_limit) == [0, 1, 1]
    assert both.v[3] < 1.0  # nobody holds bus 4 any more


def test_units_of_one_plant_share_by_rmpct_each_within_its_limits():
    base = _two_bus(q_min=-1.0, q_max=9.0, load_q=0.9)
    g = base.generators[1]
    units = (replace(g, p=0.25, rmpct=100.0, q_max=9.0, machine_id="1"),
             replace(g, p=0.25, rmpct=100.0, q_max=0.1, machine_id="2"),
             replace(g, p=0.25, rmpct=200.0, q_max=9.0, machine_id="3"))
    case = replace(base, generators=(base.generators[0], *units))
    pf = solve_power_flow(case)
    assert list(pf.q_limit) == [0, 0, 1, 0]
    assert pf.gen_q[2] == pytest.approx(0.1, abs=1e-12)
    assert pf.gen_q[3] == pytest.approx(2.0 * pf.gen_q[1], rel=1e-12)
    assert pf.v[1] == pytest.approx(1.0, abs=1e-12)
    assert _balance_error(case, pf) < 1e-10


def _three_bus(jumper: bool) -> Case:
    """Slack 1 -- line -- bus 2, bus 3 hanging on bus 2 by a jumper (or merged into it)."""
    buses = (Bus(1, "slack", vm=1.0), Bus(2, "pq"), Bus(3, "pq"))
    loads = (Load(2, 0.4, 0.1), Load(3, 0.5, 0.2))
    branches = (Branch(1, 2, 0.02, 0.2, b=0.05), Branch(2, 3, 0.0, 0.0, b=0.02),
                Branch(1, 3, 0.03, 0.3))
    gens = (Generator(1, 0.0, 1.0, 100.0),)
    if jumper:
        return Case("jumper", 100.0, 60.0, buses, loads, (), gens, branches)
    merged = (Branch(1, 2, 0.02, 0.2, b=0.05), Branch(1, 2, 0.03, 0.3))
    return Case("merged", 100.0, 60.0, buses[:2], (Load(2, 0.9, 0.3),),
                (Shunt(2, 0.0, 0.02),), gens, merged)


def test_a_zero_impedance_branch_merges_its_buses():
    pf = solve_power_flow(_three_bus(jumper=True))
    ref = solve_power_flow(_three_bus(jumper=False))
    assert pf.v[1] == pf.v[2] and pf.theta[1] == pf.theta[2]
    assert pf.v[1] == pytest.approx(ref.v[1], abs=1e-12)
    assert pf.theta[1] == pytest.approx(ref.theta[1], abs=1e-12)
    assert pf.gen_p[0] == pytest.approx(ref.gen_p[0], abs=1e-12)
    assert pf.max_mismatch < 1e-12


def test_a_branch_in_parallel_with_a_jumper_becomes_its_shunt():
    case = _three_bus(jumper=True)
    extra = replace(case, branches=(*case.branches, Branch(2, 3, 0.01, 0.05, b=0.3)))
    pf = solve_power_flow(extra)
    ref = _three_bus(jumper=False)
    ref = replace(ref, shunts=(Shunt(2, 0.0, 0.02 + 0.3),))  # equal ends: only charging
    out = solve_power_flow(ref)
    assert pf.v[2] == pytest.approx(out.v[1], abs=1e-12)


def test_the_network_model_gives_a_jumper_the_threshold_reactance():
    net = build_network(_three_bus(jumper=True))
    y = net.dense()
    assert y[1, 2] == pytest.approx(-1.0 / (1j * ZERO_IMPEDANCE_X))
    assert np.all(np.isfinite(y))


def test_a_jumper_between_two_regulated_buses_keeps_one_set_point():
    case = _three_bus(jumper=True)
    case = replace(case, buses=(case.buses[0], Bus(2, "pv"), Bus(3, "pv")),
                   generators=(*case.generators, Generator(2, 0.2, 1.01, 50.0),
                               Generator(3, 0.2, 1.01, 50.0)))
    pf = solve_power_flow(case)
    assert pf.v[1] == pf.v[2] == pytest.approx(1.01, abs=1e-12)
    assert pf.gen_q[1] == pytest.approx(pf.gen_q[2], rel=1e-12)  # equal rmpct


def _stiff_wscc9(scale: float) -> Case:
    """WSCC 9-bus with every series impedance divided by ``scale``: flows (and round-off)
    scale up, an absolute 1e-12 becomes unreachable."""
    case = load_case("wscc9")
    return replace(case, branches=tuple(replace(br, r=br.r / scale, x=br.x / scale)
                                        for br in case.branches))


def test_the_relative_tolerance_accepts_round_off_at_high_flows():
    case = _stiff_wscc9(1e5)
    options = PowerFlowOptions(rel_tol=0.0, stall_tol=0.0, max_iter=12)
    with pytest.raises(PowerFlowError, match=r"(stagnated|did not converge).*balance at bus \d+"):
        solve_power_flow(case, options)
    pf = solve_power_flow(case)
    assert pf.max_mismatch > 1e-12  # above the absolute tolerance: round-off
    assert pf.max_mismatch < 1e-14 * 1e5 * 200  # but at the round-off level of the flows
    assert _balance_error(case, pf) < 1e-8


def test_stagnation_above_the_stall_tolerance_raises_naming_the_equation():
    case = _stiff_wscc9(1e5)
    options = PowerFlowOptions(rel_tol=0.0, stall_tol=1e-15)
    with pytest.raises(PowerFlowError, match=r"stagnated at iteration \d+: no progress in 3 "
                       r"iterations, max mismatch .* pu \((P|Q) balance at bus \d+\)"):
        solve_power_flow(case, options)
    accepted = solve_power_flow(case, PowerFlowOptions(rel_tol=0.0, stall_tol=1e-6))
    assert accepted.max_mismatch < 1e-6


def test_wscc9_stops_where_and_as_before_bitwise():
    """Values of the power flow before reactive limits and the relative tolerance existed
    (float.hex of ``v``, ``theta``, ``gen_q``; 4 iterations)."""
    pf = solve_power_flow(load_case("wscc9"))
    assert pf.iterations == 4
    assert pf.max_mismatch.hex() == "0x1.2b0eea05f0922p-46"
    assert [x.hex() for x in pf.v] == [
        "0x1.0a3d70a3d70a4p+0", "0x1.0666666666666p+0", "0x1.0666666666666p+0",
        "0x1.069a116fe1a50p+0", "0x1.fdc353ec69644p-1", "0x1.033d5053cf306p+0",
        "0x1.0698d253a3655p+0", "0x1.0410e189418f4p+0", "0x1.08484869e4f29p+0"]
    assert [x.hex() for x in pf.theta] == [
        "0x0.0p+0", "0x1.4bb52bcf32f15p-3", "0x1.4d7a1901cc6e9p-4", "-0x1.3cf3539dcdcc0p-5",
        "-0x1.1d2789ecac82dp-4", "-0x1.079b6b66b4a9cp-4", "0x1.09eaa2eb74688p-4",
        "0x1.a015b48bd9c27p-7", "0x1.19322644bc01fp-5"]
    assert [x.hex() for x in pf.gen_p] == [
        "0x1.6ecd51d5b2de4p-1", "0x1.a147ae147ae14p+0", "0x1.b333333333333p-1"]
    assert [x.hex() for x in pf.gen_q] == [
        "0x1.14f3440aa8a1ap-2", "0x1.1088af6a9d590p-4", "-0x1.bcd04d90a28d4p-4"]


def test_an_island_gives_a_singular_jacobian_error_naming_a_bus():
    case = _two_bus(q_min=-1.0, q_max=1.0, load_q=0.1)
    island = replace(case, buses=(*case.buses, Bus(9, "pq")), loads=(*case.loads, Load(9, 0.1,
                                                                                        0.0)))
    with pytest.raises(PowerFlowError, match=r"singular Jacobian at iteration 0 .*balance at "
                       r"bus \d+"):
        solve_power_flow(island)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [({"tol": -1.0}, r"PowerFlowOptions\.tol: must be a finite number >= 0"),
     ({"rel_tol": math.nan}, r"PowerFlowOptions\.rel_tol"),
     ({"max_iter": 0}, r"PowerFlowOptions\.max_iter: must be an integer >= 1"),
     ({"stall_iters": 2.5}, r"PowerFlowOptions\.stall_iters"),
     ({"q_limits": "yes"}, r"PowerFlowOptions\.q_limits: must be True or False")],
)
def test_bad_options_name_the_field(kwargs, pattern):
    with pytest.raises(ValueError, match=pattern):
        PowerFlowOptions(**kwargs)


def test_a_unit_regulating_two_buses_at_one_plant_is_refused():
    case = _remote((30.0, 70.0))
    g = case.generators[1]
    with pytest.raises(CaseError, match=r"generators\[3\]\.reg_bus: regulates bus 2, but "
                       r"generators\[1\] at the same bus 2 regulates bus 4"):
        replace(case, generators=(*case.generators, replace(g, reg_bus=0)))
