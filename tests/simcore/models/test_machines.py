"""Synchronous machines and their controls: analytic Jacobians against central finite
differences, equilibrium at the power flow, limits, data checks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore.build import build_system
from simcore.build_machines import MachineSpec, machine_models, resolve_data
from simcore.case import Generator
from simcore.machines_data import (
    DynamicDataError,
    MachineData,
    builtin_dynamic_data,
    dynamic_data_from_dict,
)
from simcore.smallsignal import analyse
from tests.helpers import assert_jacobian_matches_fd, perturbed_state

B = 3
SPECS = {
    "classical": MachineSpec("classical", damping=1.5),
    "two-axis": MachineSpec("two-axis"),
    "two-axis+dc1": MachineSpec("two-axis", exciter="dc1", damping=0.5),
    "two-axis+sat": MachineSpec("two-axis", exciter="dc1", saturation=True),
    "sixth+all": MachineSpec("sixth", exciter="dc1", governor="tg1", pss="pss2", damping=2.0),
    "sixth+sat": MachineSpec("sixth", exciter="dc1", governor="tg1", saturation=True),
    "classical+tg1": MachineSpec("classical", governor="tg1"),
}


def _with_saturation(case, spec):
    data = resolve_data(case, spec)
    machines = tuple(dataclasses.replace(m, sat_a=0.02, sat_b=1.5) for m in data.machines)
    return dataclasses.replace(spec, data=dataclasses.replace(data, machines=machines))


@pytest.mark.parametrize("name", sorted(SPECS))
@pytest.mark.parametrize("load_model", ["p", "z"])
def test_jacobian_matches_finite_differences(case, pf, name, load_model):
    spec = SPECS[name]
    if spec.saturation:
        spec = _with_saturation(case, spec)
    system = build_system(case, None, B=B, pf=pf, load_model=load_model, machines=spec)
    rng = np.random.default_rng(len(name))
    x, y = perturbed_state(system, rng, scale=0.02)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


@pytest.mark.parametrize("name", sorted(SPECS))
def test_initial_point_is_an_equilibrium(case, pf, name):
    spec = SPECS[name]
    if spec.saturation:
        spec = _with_saturation(case, spec)
    system = build_system(case, None, B=2, pf=pf, machines=spec)
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert np.abs(f).max() < 1e-12
    assert np.abs(g).max() < 1e-12
    # the machines deliver the power flow's generation
    ms = machine_models(system)
    ctx = system.context(system.x0, system.y0, np.arange(2))
    assert ctx.v[0, :3] == pytest.approx(pf.v[:3])
    assert sum(m.n for m in ms) == 3


def test_perturbed_point_is_not_an_equilibrium(case, pf):
    system = build_system(case, None, pf=pf, machines=SPECS["sixth+all"])
    for m in system.models:
        for k in range(getattr(m, "x_idx", np.zeros((0, 0))).shape[1]):
            x = system.x0.copy()
            x[:, m.x_idx[1, k]] += 1e-3
            f, g = system.residual(x, system.y0, np.arange(1))
            assert max(np.abs(f).max(), np.abs(g).max()) > 1e-6, (m.name, k)


def test_jacobian_on_a_subset_of_the_batch(case, pf):
    system = build_system(case, None, B=4, pf=pf, machines=SPECS["sixth+all"])
    x, y = perturbed_state(system, np.random.default_rng(3), scale=0.02)
    sel = np.array([2, 0])
    assert_jacobian_matches_fd(system, x[sel], y[sel], sel)
    np.testing.assert_allclose(system.jacobian_dense(x[sel], y[sel], sel),
                               system.jacobian_dense(x, y, np.arange(4))[sel])


def test_two_machines_on_one_bus(case):
    """Devices sharing a bus: injections add, Jacobian blocks must not overwrite each other."""
    gens = list(case.generators)
    gens[1] = dataclasses.replace(gens[1], p=1.0)
    gens.append(Generator(bus=2, p=0.63, v_set=1.025, mbase=100.0))
    shared = dataclasses.replace(case, generators=tuple(gens))
    data = builtin_dynamic_data("wscc9")
    extra = dataclasses.replace(data.machines[1], gen_index=2, H=3.0)
    data = dataclasses.replace(
        data, machines=(*data.machines, extra),
        exciters=(*data.exciters, dataclasses.replace(data.exciters[1], gen_index=2)),
        pss=(*data.pss, dataclasses.replace(data.pss[1], gen_index=2)))
    spec = MachineSpec("two-axis", exciter="dc1", pss="pss2", data=data)
    system = build_system(shared, None, B=2, machines=spec)
    assert system.model("two_axis").labels == ["sm_1", "sm_2_1", "sm_3", "sm_2_2"]
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12
    x, y = perturbed_state(system, np.random.default_rng(4), scale=0.02)
    assert_jacobian_matches_fd(system, x, y, np.arange(2))


def test_exciter_jacobian_on_the_windup_limit(case, pf):
    """Beyond a limit and pushing further, vr is pulled back: both branches match FD."""
    system = build_system(case, None, B=2, pf=pf, machines=SPECS["two-axis+dc1"])
    exc = system.model("exciter_dc1")
    x, y = system.x0.copy(), system.y0.copy()
    vr = exc.col("vr")
    x[0, vr] = 5.5  # above vr_max = 5; the amplifier input stays positive below
    y[0, exc.y_idx[:, 0]] += 1.0  # a high reference pushes up
    x[1, vr] = -5.5
    y[1, exc.y_idx[:, 0]] -= 1.0
    f, _ = system.residual(x, y, np.arange(2))
    assert np.all(f[0, vr] < 0.0) and np.all(f[1, vr] > 0.0)  # anti-windup: pulled back
    assert_jacobian_matches_fd(system, x, y, np.arange(2))
    limits = analyse(system, np.concatenate([x, y], axis=1)).active_limits
    assert limits[0] == ["exc_1.vr_max", "exc_2.vr_max", "exc_3.vr_max"]
    assert limits[1] == ["exc_1.vr_min", "exc_2.vr_min", "exc_3.vr_min"]


def test_linearisation_ignores_the_limits(case, pf):
    """A limit binding at the operating point is reported; the linearisation is the
    unlimited one (the same eigenvalues as with the limit far away)."""
    data = builtin_dynamic_data("wscc9")
    low = dataclasses.replace(data, governors=tuple(
        dataclasses.replace(t, t_max=0.8) for t in data.governors))
    far = MachineSpec("two-axis", exciter="dc1", governor="tg1", damping=1.0)
    near = dataclasses.replace(far, data=low)
    ss_far = analyse(build_system(case, None, pf=pf, machines=far))
    ss_near = analyse(build_system(case, None, pf=pf, machines=near))
    assert ss_far.active_limits == [[]]
    assert ss_near.active_limits == [["gov_2.t_max", "gov_3.t_max"]]  # pm_0 = 1.63, 0.85
    np.testing.assert_allclose(np.sort_complex(ss_near.valid(0)),
                               np.sort_complex(ss_far.valid(0)), rtol=1e-9, atol=1e-9)


def test_zero_mode_removed_without_infinite_bus(case, pf):
    ss = analyse(build_system(case, None, pf=pf, machines=SPECS["classical"]))
    assert ss.zero_mode_removed[0]
    assert ss.valid(0).size == 5  # 6 states, the angle shift removed
    ss_ib = analyse(build_system(case, None, pf=pf, machines=SPECS["classical"],
                                 infinite_buses=(1,)))
    assert not ss_ib.zero_mode_removed[0]
    assert ss_ib.valid(0).size == 4  # machines 2 and 3 against the infinite bus


def test_damping_override_and_mass_matrix(case, pf):
    system = build_system(case, None, B=2, pf=pf, machines=SPECS["two-axis+dc1"])
    m = system.model("two_axis")
    np.testing.assert_array_equal(m.p["D"], 0.5)
    T = system.mass_matrix()[0]
    assert T[m.col("omega")[0], m.col("omega")[0]] == pytest.approx(2 * 23.64)
    assert T[m.col("e1q")[1], m.col("e1q")[1]] == pytest.approx(6.0)
    exc = system.model("exciter_dc1")
    assert T[exc.col("vm")[0], exc.col("vm")[0]] == 0.0  # Tr = 0: vm is algebraic


def test_classical_with_an_exciter_is_rejected(case, pf):
    with pytest.raises(DynamicDataError, match="exciter: dc1 needs field dynamics"):
        build_system(case, None, pf=pf, machines=MachineSpec("classical", exciter="dc1"))


def test_spec_errors_name_the_option():
    with pytest.raises(DynamicDataError, match=r"^model: 'fourth'"):
        MachineSpec("fourth")
    with pytest.raises(DynamicDataError, match=r"^pss: a PSS acts through an exciter"):
        MachineSpec("two-axis", pss="pss2")
    with pytest.raises(DynamicDataError, match=r"^damping: must be finite and >= 0"):
        MachineSpec("two-axis", damping=-1.0)


def test_missing_data_is_an_error(case, pf):
    no_exc = dataclasses.replace(builtin_dynamic_data("wscc9"), exciters=())
    with pytest.raises(DynamicDataError, match="no exciter record for the generator at bus 1"):
        build_system(case, None, pf=pf,
                     machines=MachineSpec("two-axis", exciter="dc1", data=no_exc))
    renamed = dataclasses.replace(case, name="other")
    with pytest.raises(DynamicDataError, match="case 'other': no dynamic data"):
        build_system(renamed, None, pf=pf, machines=MachineSpec("two-axis"))


def test_bad_records_name_the_field():
    with pytest.raises(DynamicDataError, match=r"machines\[0\]: unknown fields \['Hx'\]"):
        dynamic_data_from_dict({"machines": [{"bus": 1, "s_n_mva": 100, "H": 3, "Hx": 1}]},
                               "test.json")
    rec = MachineData(bus=4, s_n_mva=100.0, H=3.0, x1d=0.3, xd=0.2)
    with pytest.raises(DynamicDataError, match="machine at bus 4: xd must be >= x1d"):
        rec.check("two-axis", "machine at bus 4")
    with pytest.raises(DynamicDataError, match="H must be > 0"):
        dataclasses.replace(rec, H=0.0).check("classical", "machine at bus 4")
    with pytest.raises(DynamicDataError, match="H must be finite"):
        dataclasses.replace(rec, H=float("nan")).check("classical", "machine at bus 4")


def test_from_data_uses_each_records_kind(case, pf):
    data = builtin_dynamic_data("wscc9")
    kinds = ("classical", "two-axis", "sixth")
    mixed = dataclasses.replace(data, machines=tuple(
        dataclasses.replace(m, kind=k) for m, k in zip(data.machines, kinds, strict=True)))
    spec = MachineSpec("from-data", exciter="from-data", data=mixed)
    system = build_system(case, None, B=2, pf=pf, machines=spec)
    assert [m.name for m in machine_models(system)] == ["classical", "two_axis", "sixth_order"]
    assert system.model("exciter_dc1").labels == ["exc_2", "exc_3"]  # none on the classical
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12
    x, y = perturbed_state(system, np.random.default_rng(7), scale=0.02)
    assert_jacobian_matches_fd(system, x, y, np.arange(2))
