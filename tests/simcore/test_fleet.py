"""Mixed fleets: which unit becomes what (simcore.fleet, build_system), ratings, the paper's
control set scaled by rating, imports and the largest infeed (simcore.events), and a small
mixed run (one machine, one GSC converter, one static injection) that settles."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from simcore.build import GSCSpec, build_system
from simcore.build_machines import MachineSpec, control_notes, machine_positions
from simcore.cases import load_case
from simcore.controls_paper import PAPER_EXCITER, PAPER_GOVERNOR, paper_governor
from simcore.events import (
    EventError,
    ImportTrip,
    LoadStep,
    add_import,
    largest_infeeds,
    trip_of,
)
from simcore.fleet import FleetError, FleetSpec, assign_units, parse_replace
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions
from simcore.machines_data import DynamicDataError, MachineData
from simcore.powerflow import solve_power_flow
from simcore.run import Scenario, simulate

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def wscc9():
    return load_case("wscc9")


@pytest.fixture(scope="module")
def gsc():
    m = get_gsc_preset("vsm").matrices()
    return GSCSpec(m["M"], m["D"], m["K"])


def _kinds(system) -> dict[str, list[int]]:
    return {m.name: list(m.gen_positions) for m in system.models
            if getattr(m, "gen_positions", None) is not None}


def test_parse_replace_choices_and_lists():
    assert parse_replace("synchronous") == "synchronous"
    assert parse_replace(" 2, 3:1 ") == ((2, None), (3, "1"))
    for bad, what in (("", "expected all"), ("2,,3", "expected all"), ("x", "'x'"),
                      ("2:", "empty ID")):
        with pytest.raises(FleetError, match="^replace: .*" + what):
            parse_replace(bad)
    with pytest.raises(FleetError, match="renewables: 'wind'"):
        FleetSpec("all", "wind")


def test_assignment_per_unit(wscc9, gsc):
    """all / none / synchronous / a list: which units became what, each converter rated as
    the unit it replaces; the static units (imports) stay static whatever replace says."""
    cases = {
        FleetSpec("all"): {"gsc": [0, 1, 2]},
        FleetSpec("synchronous"): {"gsc": [0, 1, 2]},  # every wscc9 unit has a record
        FleetSpec("none"): {"two_axis": [0, 1, 2]},
        FleetSpec(((2, None), (3, None))): {"gsc": [1, 2], "two_axis": [0]},
    }
    for fleet, want in cases.items():
        system = build_system(wscc9, gsc, fleet=fleet)
        assert _kinds(system) == want, fleet
        if system.has_model("gsc"):
            g = system.model("gsc")
            mbase = [wscc9.generators[k].mbase for k in g.gen_positions]
            assert np.allclose(g.scale * wscc9.base_mva, mbase)
    system = build_system(wscc9, gsc, fleet=FleetSpec(((2, None),)), static_generators=(2,))
    assert _kinds(system) == {"gsc": [1], "two_axis": [0], "static_gen": [2]}
    # the default keeps today's behaviour, bit for bit
    a, b = build_system(wscc9, gsc), build_system(wscc9, gsc, fleet=FleetSpec("all"))
    assert np.array_equal(a.x0, b.x0) and np.array_equal(a.y0, b.y0)


def test_renewables_without_machine_record_follow_the_option(wscc9):
    """A unit without a machine record is a renewable: constant-power -> static, gfl -> the
    grid-following model (assign_units is pure: has_machine says which units have records)."""
    fleet = FleetSpec("synchronous")
    assert assign_units(wscc9, fleet, {0, 2}) == ("gsc", "static", "gsc")
    assert assign_units(wscc9, FleetSpec("none", "gfl"), {0}) == ("machine", "gfl", "gfl")
    assert assign_units(wscc9, FleetSpec("none"), {0}, static={0}) == ("static",) * 3


def test_gfl_renewables_are_grid_following_converters_at_equilibrium(wscc9, gsc):
    """``renewables = "gfl"``: the unit without a machine record becomes a grid-following
    converter (simcore.build_gfl), rated as the unit, and the start is an equilibrium."""
    system = build_system(wscc9, gsc, fleet=FleetSpec(((1, None),), "gfl"),
                          machines=MachineSpec(model="two-axis", controls="paper",
                                               data=_data_without(wscc9, bus=3)))
    gfl = system.model("gfl")
    assert gfl.n == 1 and list(gfl.gen_positions) == [2]
    f, g = system.residual(system.x0, system.y0, np.arange(1))
    assert np.abs(f).max() < 1e-9 and np.abs(g).max() < 1e-9


def _data_without(case, bus: int):
    from simcore.machines_data import builtin_dynamic_data

    data = builtin_dynamic_data(case.name)
    return dataclasses.replace(data, machines=tuple(m for m in data.machines if m.bus != bus))


def test_replace_list_errors_name_the_unit_sized_for_large_grids(wscc9, gsc):
    with pytest.raises(FleetError, match=r"^replace: 4: bus: bus 4 has no generator .*"
                                         r"generator buses 1, 2, 3"):
        build_system(wscc9, gsc, fleet=FleetSpec(((4, None),)))
    with pytest.raises(FleetError, match="replace: 2 names the same generator as 2"):
        build_system(wscc9, gsc, fleet=FleetSpec(((2, None), (2, None))))
    big = load_case("activsg2000")
    with pytest.raises(FleetError) as err:
        build_system(big, gsc, fleet=FleetSpec(((99999, None),)))
    text = str(err.value)
    assert text.startswith("replace: 99999: bus: 99999 is not a bus") and "2000 buses" in text
    assert len(text) < 300


def test_paper_controls_scaled_by_rating(wscc9, gsc):
    """Every machine gets DC1 + PSS2 + TG1; the governor's droop and limits are per unit of
    the unit's rating: S_r / R MW per pu speed and 1.1 S_r MW at most, whatever the record's
    base (the built-in wscc9 records are on 100 MVA)."""
    system = build_system(wscc9, gsc, fleet=FleetSpec("none"))
    names = [m.name for m in system.models]
    assert {"exciter_dc1", "governor_tg1", "pss2"} <= set(names)
    gov, exc = system.model("governor_tg1"), system.model("exciter_dc1")
    rating = np.array([g.mbase for g in wscc9.generators])  # 247.5, 192, 128 MVA
    s_n = 100.0  # the records' base
    assert np.allclose(gov.p["R"][0], PAPER_GOVERNOR.R * s_n / rating)
    assert np.allclose(s_n / gov.p["R"][0], rating / PAPER_GOVERNOR.R)  # MW per pu speed
    assert np.allclose(gov.p["t_max"][0] * s_n, 1.1 * rating)
    assert np.allclose(exc.p["Ka"][0], 20.0) and np.allclose(exc.p["Te"][0], 0.314)
    rec = MachineData(bus=7, s_n_mva=500.0, H=3.0)
    g = paper_governor(rec, 500.0)
    assert (g.R, g.t_max, g.bus) == (PAPER_GOVERNOR.R, PAPER_GOVERNOR.t_max, 7)
    # a unit above its rating (ACTIVSg2000 has some) keeps headroom over its output
    assert paper_governor(rec, 200.0, output_mw=400.0).t_max == pytest.approx(1.1 * 400 / 500)
    assert paper_governor(rec, 200.0, output_mw=100.0).t_max == pytest.approx(1.1 * 200 / 500)
    with pytest.raises(DynamicDataError, match="exciter: not with controls 'paper'"):
        MachineSpec(controls="paper", exciter="dc1")
    with pytest.raises(DynamicDataError, match="controls: 'dyr'"):
        MachineSpec(controls="dyr")


def test_from_dyr_controls_name_what_the_paper_set_replaced():
    case = load_case("activsg2000")
    spec = MachineSpec(model="from-data", controls="from-data")
    ks = sorted(machine_positions(case, spec))
    assert len(ks) == 334  # GENROU 314 + GENSAL 20
    notes = control_notes(case, spec, ks)
    # ESDC1A (10) maps to DC1, IEEEST (333) to PSS2, no TGOV1: every governor is the paper's
    assert notes[0] == ("controls from-data: the paper's DC1 exciter on 324 of 334 machines, "
                        "the paper's TG1 governor on 334 of 334 machines, the paper's PSS2 on "
                        f"{334 - sum(1 for r in case.dynamics.records if r.model == 'IEEEST')}"
                        " of 334 machines")
    assert "replaced with the paper's set" in notes[1]
    for model in ("ESST4B (278)", "GGOV1 (367)", "HYGOV (25)", "IEEEG1 (43)", "EXPIC1 (61)"):
        assert model in notes[1]


def test_import_is_part_of_the_operating_point(wscc9):
    base = solve_power_flow(wscc9)
    case, k = add_import(wscc9, 7, 50.0)
    pf = solve_power_flow(case)
    assert k == len(case.generators) - 1 and case.generators[k].machine_id == "IMP"
    assert pf.gen_p[k] * case.base_mva == pytest.approx(50.0, abs=1e-9)
    assert pf.gen_q[k] == pytest.approx(0.0, abs=1e-12)
    # the slack gives up what the import brings, less the change of the losses (3 MW here)
    less = (base.gen_p[0] - pf.gen_p[0]) * case.base_mva
    assert 40.0 < less < 50.0
    assert np.allclose(pf.gen_p[1:3], base.gen_p[1:3])  # the PV units keep their schedule
    for bus, mw, field in ((1, 50.0, "bus: 1 is the slack"), (99, 50.0, "bus: 99 is not"),
                           (7, -5.0, "mw: must be")):
        with pytest.raises(EventError, match=field):
            add_import(wscc9, bus, mw)
    case2, k2 = add_import(case, 7, 20.0)
    assert case2.generators[k2].machine_id == "IMP2"


def test_largest_infeed_choice(wscc9):
    pf = solve_power_flow(wscc9)
    assert largest_infeeds(wscc9, pf.gen_p) == [int(np.argmax(pf.gen_p))] == [1]  # G2, 163 MW
    assert largest_infeeds(wscc9, pf.gen_p, 2) == [1, 2]
    assert largest_infeeds(wscc9, pf.gen_p, 1, exclude=[1]) == [2]
    with pytest.raises(EventError, match="n: 4 units asked for"):
        largest_infeeds(wscc9, pf.gen_p, 4)
    assert trip_of(wscc9, 1, 1.0).bus == 2


def test_import_trip_in_a_run_loses_the_injection(wscc9, gsc):
    case, k = add_import(wscc9, 7, 30.0)
    trip = ImportTrip(time=0.5, bus=7, id="IMP", mw=30.0)
    result = simulate(Scenario(case, gsc, events=(trip,), static_generators=(k,),
                               integrator=IntegratorOptions(t_end=2.0, dt=0.02)))
    sg = result.system.model("static_gen")
    assert sg.status[0, 0] == 0.0  # disconnected
    assert result.metrics["final_frequency"][0] < 1.0 - 1e-4  # the converters made up for it


def test_mixed_fleet_run_settles(wscc9, gsc):
    """WSCC 9: G1 a two-axis machine with the paper's controls, G2 a GSC converter, G3 a
    static injection; a small load step; stable and settled (rates of change decay)."""
    result = simulate(Scenario(wscc9, gsc, events=(LoadStep(1.0, 5, 0.1, 0.05),),
                               integrator=IntegratorOptions(t_end=30.0, dt=0.02),
                               fleet=FleetSpec(((2, None),)), static_generators=(2,)),
                      record=["gsc_2.omega", "sm_1.omega", "v_5"])
    assert _kinds(result.system) == {"gsc": [1], "two_axis": [0], "static_gen": [2]}
    v = result.verdict
    assert bool(v.eig_stable[0]) and bool(v.sim_ok[0]) and bool(v.limits_ok[0])
    assert result.gen_buses == [2, 1]  # converters first
    traj = result.trajectory
    t = traj.t
    for name in ("gsc_2.omega", "sm_1.omega"):
        w = traj.column(name)[0]
        late = w[t > 25.0]
        assert np.ptp(late) < 2e-4, name  # settled to a new steady state
        assert abs(w[-1] - w[np.searchsorted(t, 1.0)]) > 1e-4, name  # the step moved it
    # the two units agree on the final frequency (one grid)
    assert abs(traj.column("gsc_2.omega")[0, -1] - traj.column("sm_1.omega")[0, -1]) < 1e-5


def test_from_dyr_controls_use_the_records_simcore_has_and_the_paper_set_elsewhere(gsc):
    """tests/data/wscc9.dyr: G1 GENCLS (+ IEEEX1, TGOV1) becomes a converter; G2 GENROU with
    ESDC1A; G3 GENSAL with IEEEST and HYGOV (not a simcore model). from-dyr: G2 keeps its
    exciter, G3 its stabiliser; everything else is the paper's set."""
    case = load_case(DATA / "wscc9_v33.raw", dyr=DATA / "wscc9.dyr")
    spec = MachineSpec(model="from-data", controls="from-data")
    system = build_system(case, gsc, fleet=FleetSpec(((1, None),)), machines=spec)
    assert _kinds(system)["gsc"] == [0] and _kinds(system)["sixth_order"] == [1, 2]
    exc, pss, gov = (system.model(n) for n in ("exciter_dc1", "pss2", "governor_tg1"))
    assert exc.labels == ["exc_2", "exc_3"] and pss.labels == ["pss_2", "pss_3"]
    assert exc.p["Ae"][0, 0] != PAPER_EXCITER.Ae  # G2: its own ESDC1A (saturation refitted)
    assert exc.p["Ae"][0, 1] == PAPER_EXCITER.Ae  # G3: the paper's DC1
    assert pss.p["T1"][0, 0] == 0.5 and pss.p["T1"][0, 1] == 0.3  # paper / own IEEEST
    assert np.allclose(gov.p["R"][0], PAPER_GOVERNOR.R)  # records on their own MBASE
    notes = control_notes(case, spec, [1, 2])
    assert "the paper's DC1 exciter on 1 of 2" in notes[0]
    assert "the paper's TG1 governor on 2 of 2" in notes[0]
    assert "HYGOV (1)" in notes[1]
