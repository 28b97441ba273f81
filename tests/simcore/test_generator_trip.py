"""Generator trips (``GeneratorTrip``, by ``BUS[:ID]``) of every generator model, and the static
generator (constant ``P + jQ``): decoupling, regular DAE, analytic droop and governor sharing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore import compiled
from simcore.build import GSCSpec, build_system
from simcore.build_machines import MachineSpec, machine_models, resolve_data
from simcore.buslist import bus_choices
from simcore.case import Generator
from simcore.events import (
    DeviceTrip,
    EventError,
    GeneratorTrip,
    LoadStep,
    find_generator,
    parse_generator,
)
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions, TrapezoidIntegrator
from simcore.powerflow import solve_power_flow
from simcore.run import Generators, Scenario, simulate
from tests.helpers import assert_jacobian_matches_fd, perturbed_state

S_B = 100.0


def fast_vsm() -> dict[str, np.ndarray]:
    """The VSM preset with ``M22 = 2``: settles within a few seconds."""
    mats = get_gsc_preset("vsm").matrices()
    mats["M"][1, 1] = 2.0
    return mats


@pytest.fixture(scope="module")
def lossless(case):
    return case.lossless()


@pytest.fixture(scope="module")
def twin(case):
    """wscc9 with a second generator at bus 2 (IDs "1" and "G2"), sharing its output."""
    g2 = case.generators[1]
    gens = (case.generators[0], dataclasses.replace(g2, p=1.0, machine_id="1"),
            dataclasses.replace(g2, p=0.63, mbase=100.0, machine_id="G2"), case.generators[2])
    return dataclasses.replace(case, name="twin", generators=gens)


# ------------------------------------------------------------------ naming the generator
def test_find_generator_by_bus_and_id(case, twin):
    assert find_generator(case, 3) == 2
    assert find_generator(case, 3, None) == 2
    assert find_generator(twin, 2, "G2") == 2
    assert find_generator(twin, 2, " 1 ") == 1
    with pytest.raises(EventError, match=r"^id: bus 2 has 2 generators \(IDs '1', 'G2'\)"):
        find_generator(twin, 2)
    with pytest.raises(EventError, match=r"^id: no generator with ID '7' at bus 2 \(IDs there: "
                                         r"'1', 'G2'\)"):
        find_generator(twin, 2, "7")
    with pytest.raises(EventError, match=r"^bus: bus 5 has no generator .*generator buses 1, 2, 3"):
        find_generator(case, 5)
    with pytest.raises(EventError, match=r"^bus: 42 is not a bus of case 'wscc9' \(buses 1, 2"):
        find_generator(case, 42)


def test_parse_generator():
    assert parse_generator("3") == (3, None)
    assert parse_generator(" 12:G2 ") == (12, "G2")
    for bad in ("x", "3:", ":1", ""):
        with pytest.raises(ValueError, match="BUS"):
            parse_generator(bad)


def test_bus_lists_in_messages_stay_short_on_large_grids():
    many = range(1, 10_001)
    text = bus_choices(many, near=20_000)
    assert text == "10000 buses, 1..10000; nearest to 20000: 9996, 9997, 9998, 9999, 10000"
    assert bus_choices(many, near=5000).endswith("nearest to 5000: 4998, 4999, 5000, 5001, 5002")
    assert bus_choices([3, 1, 2, 2]) == "buses 1, 2, 3"
    assert bus_choices([7, 9], what="generator buses") == "generator buses 7, 9"
    assert bus_choices(range(0, 400, 2)).startswith("200 buses, 0..398; first: 0, 2, 4")
    assert len(bus_choices(many, near=-3)) < 100


# ------------------------------------------------------------------ GSC converters
def test_gsc_trip_settles_at_the_droop_share(lossless):
    """Lossless grid, constant-power loads: the two remaining converters take up exactly the
    lost unit's power, so they settle at ``1 - dP / sum(D22 S_n / S_b)`` (remaining units)."""
    mats = fast_vsm()
    r = simulate(Scenario(lossless, GSCSpec(**mats), events=(GeneratorTrip(1.0, 3),),
                          integrator=IntegratorOptions(t_end=8.0)), record=False)
    assert not r.integration.failed[0] and r.verdict.stable[0]
    gsc = r.system.model("gsc")
    assert gsc.status[0].tolist() == [1.0, 1.0, 0.0]
    dP = r.power_flow.gen_p[2]
    assert dP == pytest.approx(0.85, abs=1e-9)
    s_n = np.array([g.mbase for g in lossless.generators]) / S_B
    expected = 1.0 - dP / np.sum(mats["D"][1, 1] * s_n[:2])
    omega = r.integration.z[0, gsc.x_idx[:, 3]]
    np.testing.assert_allclose(omega[:2], expected, rtol=0, atol=1e-9)
    # the centre of inertia counts the in-service converters only
    assert r.metrics["final_frequency"][0] == pytest.approx(expected, abs=1e-9)
    assert Generators.of(r.system).status[0].tolist() == [1.0, 1.0, 0.0]


def test_gsc_generator_trip_is_the_device_trip(case):
    """By bus, the converter trip is the existing DeviceTrip by position (same bits), in the
    compiled kernel and in numpy alike."""
    runs = {}
    for name, ev in (("generator", GeneratorTrip(1.0, 2)), ("device", DeviceTrip(1.0, 1))):
        for backend in ("numpy", "compiled") if compiled.available() else ("numpy",):
            r = simulate(Scenario(case, GSCSpec(**fast_vsm()), events=(ev,),
                                  integrator=IntegratorOptions(t_end=2.0, backend=backend)),
                         record=False)
            runs[name, backend] = r.integration.z[0]
    for backend in {b for _, b in runs}:
        np.testing.assert_array_equal(runs["generator", backend], runs["device", backend])
    if ("generator", "compiled") in runs:
        np.testing.assert_allclose(runs["generator", "compiled"], runs["generator", "numpy"],
                                   rtol=0, atol=1e-9)


# ------------------------------------------------------------------ synchronous machines
MACHINE_SPECS = {
    "classical": MachineSpec("classical", damping=2.0),
    "two-axis+dc1+tg1": MachineSpec("two-axis", exciter="dc1", governor="tg1", damping=1.0),
    "sixth+all": MachineSpec("sixth", exciter="dc1", governor="tg1", pss="pss2", damping=2.0),
}


# the unit tripped per spec: with the PSS the loss of unit 3 (85 MW) and no governor-free
# damping ends in a voltage collapse at 3.4 s (as does a load step of the same size), so there
# the trip is of unit 2 (163 MW), which the grid survives
TRIP_BUS = {"classical": 3, "two-axis+dc1+tg1": 3, "sixth+all": 2}


@pytest.mark.parametrize("name", sorted(MACHINE_SPECS))
def test_machine_trip_decouples_the_machine(case, pf, name):
    """After the trip the machine's stator current and electrical power are zero, nothing
    flows from its bus (buses 2 and 3 have no load), every variable stays finite and Newton
    converges."""
    bus = TRIP_BUS[name]
    r = simulate(Scenario(case, None, machines=MACHINE_SPECS[name],
                          events=(GeneratorTrip(1.0, bus),),
                          integrator=IntegratorOptions(t_end=4.0)), record=["v_5"])
    assert not r.integration.failed[0], r.integration.reason[0]
    z = r.integration.z[0]
    assert np.all(np.isfinite(z))
    sys_, lay = r.system, r.system.layout
    pos = bus - 1  # wscc9: generator k at bus k + 1
    m = next(m for m in machine_models(sys_) if pos in m.gen_positions)
    j = int(np.nonzero(m.gen_positions == pos)[0][0])
    assert m.status[0, j] == 0.0
    for algeb in ("id", "iq"):
        assert z[m.algeb_col(algeb)[j]] == pytest.approx(0.0, abs=1e-12)
    # the tripped unit left the bookkeeping: criteria, mu and the centre of inertia
    expected = [1.0, 1.0, 1.0]
    expected[pos] = 0.0
    assert Generators.of(sys_).status[0].tolist() == expected
    x, y = z[None, : lay.nx], z[None, lay.nx:]
    ctx = sys_.context(x, y, np.arange(1))
    ctx.g = np.zeros_like(y)
    sys_.network.residual(ctx)  # minus the power the network draws from each bus
    k = case.bus_index(bus)
    assert abs(ctx.g[0, k]) < 1e-10 and abs(ctx.g[0, lay.n_bus + k]) < 1e-10
    # the grid moved: the others made up the lost power
    assert abs(r.trajectory.column("v_5")[0][-1] - pf.v[case.bus_index(5)]) > 1e-3


@pytest.mark.parametrize("name", sorted(MACHINE_SPECS))
def test_tripped_machine_rows_jacobian_and_regular_step_matrix(case, pf, name):
    """With one machine tripped in some realisations (not others), the analytic Jacobian
    equals finite differences, and the trapezoidal step matrix ``T - h/2 J`` is regular."""
    B = 3
    system = build_system(case, None, B=B, pf=pf, machines=MACHINE_SPECS[name])
    for m in machine_models(system):
        m.status[1, 0] = 0.0  # the first machine of each model group, in realisation 1
        m.status[2, 1:] = 0.0  # all but the first in realisation 2 (none left: no grid)
    x, y = perturbed_state(system, np.random.default_rng(7), scale=0.02)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))
    J = system.jacobian_dense(x, y, np.arange(B))
    nx = system.layout.nx
    T = np.zeros_like(J)
    T[:, :nx, :nx] = system.mass_matrix()
    step = T - 0.005 * J
    assert np.all(np.isfinite(np.linalg.cond(step)))
    assert np.all(np.linalg.cond(step) < 1e12)


def test_machine_trip_newton_converges_at_the_event(case, pf):
    """The consistent re-initialisation at the trip (a Newton solve with the tripped rows)
    converges; the step after it too."""
    system = build_system(case, None, B=1, pf=pf, machines=MACHINE_SPECS["sixth+all"])
    integ = TrapezoidIntegrator(system, IntegratorOptions(t_end=1.2, backend="numpy"))
    res = integ.run([GeneratorTrip(1.0, 2)])
    assert not res.failed[0]
    assert res.stats.newton_iterations > 0
    z = res.z[0]
    assert np.all(np.isfinite(z))
    _, g = system.residual(z[None, : integ.nx], z[None, integ.nx:], np.arange(1))
    assert np.abs(g).max() < 1e-6  # the algebraic rows, the tripped ones included, hold


def test_governors_take_up_the_lost_infeed(case):
    """Classical machines with TG1 governors (no reheat lag: T4 = T5) on the lossless grid:
    after the trip the remaining two settle at ``1 - dP / sum(S_n (1/R + D))`` (machine
    bases), the governor droop plus the damping."""
    lossless = case.lossless()
    spec = MachineSpec("classical", governor="tg1", damping=10.0)
    data = resolve_data(case, spec)
    gov = tuple(dataclasses.replace(g, T4=1.0, T5=1.0) for g in data.governors)
    spec = dataclasses.replace(spec, data=dataclasses.replace(data, governors=gov))
    r = simulate(Scenario(lossless, None, machines=spec, events=(GeneratorTrip(1.0, 3),),
                          integrator=IntegratorOptions(t_end=20.0)), record=False)
    assert not r.integration.failed[0]
    dP = r.power_flow.gen_p[2]
    s_n = np.array([m.s_n_mva for m in data.machines[:2]]) / S_B
    R = np.array([g.R for g in gov[:2]])
    expected = 1.0 - dP / np.sum(s_n * (1.0 / R + 10.0))
    assert expected < 1.0 - 0.01  # a real drop
    assert r.metrics["final_frequency"][0] == pytest.approx(expected, abs=1e-6)


# ------------------------------------------------------------------ static generators
def test_static_generator_is_a_constant_injection(case, pf):
    system = build_system(case, GSCSpec(**fast_vsm()), B=2, pf=pf, static_generators=(2,))
    sg = system.model("static_gen")
    assert sg.gen_positions.tolist() == [2] and system.model("gsc").n == 2
    assert sg.injection(np.arange(1))[0, 0] == pytest.approx(pf.gen_p[2] + 1j * pf.gen_q[2])
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert np.abs(f).max() < 1e-12 and np.abs(g).max() < 1e-12
    x, y = perturbed_state(system, np.random.default_rng(3))
    assert_jacobian_matches_fd(system, x, y, np.arange(2))
    assert compiled.supports(system)  # the static injection is a compiled kernel too
    with pytest.raises(ValueError, match="static_generators"):
        build_system(case, GSCSpec(**fast_vsm()), pf=pf, static_generators=(3,))


@pytest.mark.parametrize("static", [(0,), (1,), (2,), (0, 2)])
def test_static_generators_beside_machines(case, pf, static):
    """Machines and static generators together start at an equilibrium: each machine is
    initialised from its own generator's power-flow output (and its own data record)."""
    spec = MachineSpec("two-axis", exciter="dc1", governor="tg1")
    system = build_system(case, None, B=1, pf=pf, machines=spec, static_generators=static)
    ms = machine_models(system)
    assert sorted(p for m in ms for p in m.gen_positions.tolist()) == sorted(
        set(range(3)) - set(static))
    f, g = system.residual(system.x0, system.y0, np.arange(1))
    assert np.abs(f).max() < 1e-12 and np.abs(g).max() < 1e-12
    for m in ms:
        for j, k in enumerate(m.gen_positions):
            assert m.data[j].bus == case.generators[k].bus


@pytest.mark.parametrize("event", ["step", "trip"])
def test_static_generator_takes_no_share(lossless, event):
    """The GSC converters alone take up a load step, or the trip of the static generator:
    ``1 - dP / sum(D22 S_n / S_b)`` over the two converters; the static output never moves."""
    mats = fast_vsm()
    ev = LoadStep(1.0, 5, 0.3, 0.1) if event == "step" else GeneratorTrip(1.0, 3)
    r = simulate(Scenario(lossless, GSCSpec(**mats), events=(ev,), static_generators=(2,),
                          integrator=IntegratorOptions(t_end=8.0)), record=False)
    assert not r.integration.failed[0]
    assert r.gen_buses == [1, 2]  # the criteria and metrics see the converters only
    dP = 0.3 if event == "step" else r.power_flow.gen_p[2]
    s_n = np.array([g.mbase for g in lossless.generators[:2]]) / S_B
    expected = 1.0 - dP / np.sum(mats["D"][1, 1] * s_n)
    gsc = r.system.model("gsc")
    omega = r.integration.z[0, gsc.x_idx[:, 3]]
    np.testing.assert_allclose(omega, expected, rtol=0, atol=1e-9)
    sg = r.system.model("static_gen")
    assert sg.status[0, 0] == (1.0 if event == "step" else 0.0)


def test_untrippable_and_unknown_generators(case):
    r = Scenario(case, GSCSpec(**fast_vsm()), infinite_buses=(1,),
                 events=(GeneratorTrip(0.5, 1),), integrator=IntegratorOptions(t_end=1.0))
    with pytest.raises(EventError, match=r"infinite_bus.*cannot trip"):
        simulate(r, record=False)
    r = dataclasses.replace(r, events=(GeneratorTrip(0.5, 4),))
    with pytest.raises(EventError, match="bus 4 has no generator"):
        simulate(r, record=False)


def test_trip_of_one_of_two_generators_at_a_bus(twin):
    """``BUS:ID`` picks one of the two units at bus 2; the other stays in service."""
    pf = solve_power_flow(twin)
    r = simulate(Scenario(twin, GSCSpec(**fast_vsm()), events=(GeneratorTrip(1.0, 2, "G2"),),
                          integrator=IntegratorOptions(t_end=2.0)), pf=pf, record=False)
    assert not r.integration.failed[0]
    assert r.system.model("gsc").status[0].tolist() == [1.0, 1.0, 0.0, 1.0]
    assert isinstance(twin.generators[2], Generator)
