"""simcore.case.Case.arrays (the per-element arrays the power flow and the network read), the
column-wise validation that makes them, and the vectorised branch admittances (bit for bit
equal to the element-by-element formulas they replace)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

from simcore.case import Branch, Bus, Case, CaseError, Generator, Load, Shunt
from simcore.cases import load_case
from simcore.network import branch_admittances, build_network, reciprocal
from simcore.powerflow import PowerFlowOptions, solve_power_flow
from simcore.powerflow.controls import Units


def _case() -> Case:
    return Case(
        name="arrays", base_mva=100.0, f_hz=50.0,
        buses=(Bus(30, "slack", vm=1.02), Bus(10, "pv", va_deg=-2.0), Bus(20, "pq"),
               Bus(40, "pq", vm=0.98)),
        loads=(Load(20, 0.5, 0.1, p_i=0.1, q_z=0.05), Load(40, 0.3, 0.2)),
        shunts=(Shunt(20, 0.0, 0.1), Shunt(40, 0.01, -0.2), Shunt(20, 0.0, 0.05)),
        generators=(Generator(30, 0.0, 1.02, 100.0), Generator(10, 0.4, 1.01, 50.0, q_min=-0.3,
                                                               q_max=0.3, reg_bus=20, q=0.1)),
        branches=(Branch(30, 20, 0.01, 0.1, b=0.02), Branch(10, 20, 0.0, 0.2, ratio=1.05,
                                                           shift_deg=3.0),
                  Branch(20, 40, 0.02, 0.3, in_service=False), Branch(30, 40, 0.01, 0.15)),
    )


def test_arrays_hold_the_elements_by_bus_position():
    case = _case()
    a = case.arrays
    assert a.from_pos.tolist() == [case.bus_index(b.from_bus) for b in case.branches]
    assert a.to_pos.tolist() == [case.bus_index(b.to_bus) for b in case.branches]
    assert a.branch.tolist() == [[b.r, b.x, b.b, b.tap, b.shift_deg] for b in case.branches]
    assert a.in_service.tolist() == [True, True, False, True]
    assert a.shunt_pos.tolist() == [2, 3, 2]
    assert a.shunt_y.tolist() == [complex(s.g, s.b) for s in case.shunts]
    assert a.load_pos.tolist() == [2, 3]
    assert a.load[0].tolist() == [0.5, 0.1, 0.1, 0.0, 0.0, 0.05]
    assert a.gen_pos.tolist() == [0, 1] and a.gen_reg_pos.tolist() == [0, 2]
    assert a.gen[1].tolist() == [0.4, 0.1, -0.3, 0.3, 100.0, 50.0, 1.01]
    assert a.bus_kind.tolist() == ["slack", "pv", "pq", "pq"]
    assert a.bus_vm.tolist() == [1.02, 1.0, 1.0, 0.98]
    assert a.bus_va_deg.tolist() == [0.0, -2.0, 0.0, 0.0]
    assert case.arrays is a  # made once
    with pytest.raises(ValueError):
        a.branch[0, 0] = 1.0  # read-only: a cached array cannot be changed behind the case


def test_a_changed_case_gets_its_own_arrays():
    """Outages, replaced branches and the lossless copy are new cases: never the cache of the
    case they came from."""
    case = _case()
    before = case.arrays.branch.copy()
    net = build_network(case)
    out = case.without_branch(0)
    assert out.arrays is not case.arrays
    assert out.arrays.in_service.tolist() == [False, True, False, True]
    assert case.arrays.in_service.tolist() == [True, True, False, True]
    assert not np.array_equal(build_network(out).values, net.values)
    np.testing.assert_array_equal(build_network(case).values, net.values)
    bigger = replace(case, branches=tuple(replace(b, x=2 * b.x) for b in case.branches))
    np.testing.assert_array_equal(bigger.arrays.branch[:, 1], 2 * before[:, 1])
    np.testing.assert_array_equal(case.arrays.branch, before)
    assert case.lossless().arrays.branch[:, 0].tolist() == [0.0] * 4
    moved = replace(case, loads=(Load(40, 0.5, 0.1),))
    assert moved.arrays.load_pos.tolist() == [3]


def test_validation_reports_the_first_bad_item_as_before():
    """The column-wise check falls back to the item-by-item one: the error names the first
    bad item (then field) of the group, whatever field the columns meet first."""
    case = _case()
    loads = (Load(20, 0.5, 0.1), Load(40, 0.3, float("nan")), Load(20, float("inf"), 0.1))
    with pytest.raises(CaseError, match=r"loads\[1\]\.q: must be a finite number"):
        replace(case, loads=loads)
    with pytest.raises(CaseError, match=r"branches\[1\]\.r: must be a finite number"):
        replace(case, branches=(case.branches[0], replace(case.branches[1], r=True)))
    with pytest.raises(CaseError, match=r"shunts\[0\]\.bus: must be an integer bus number"):
        replace(case, shunts=(Shunt(20.0, 0.0, 0.1),))


def test_numpy_scalars_take_the_item_by_item_path_to_the_same_arrays():
    case = _case()
    npy = replace(case, branches=tuple(replace(b, r=np.float64(b.r), x=np.float64(3 * b.x))
                                       for b in case.branches))
    np.testing.assert_array_equal(npy.arrays.branch[:, 0], case.arrays.branch[:, 0])
    np.testing.assert_array_equal(npy.arrays.branch[:, 1], 3 * case.arrays.branch[:, 1])
    np.testing.assert_array_equal(npy.arrays.from_pos, case.arrays.from_pos)
    with pytest.raises(CaseError, match=r"branches\[0\]\.x: must be a finite number"):
        replace(case, branches=(replace(case.branches[0], x=np.float32(0.1)),))


def test_the_last_unit_regulating_a_bus_sets_its_voltage():
    case = _case()
    gens = (*case.generators, Generator(10, 0.1, 1.04, 50.0, reg_bus=20))
    units = Units.of(replace(case, generators=gens))
    assert units.v_set[2] == 1.04 and units.v_set[0] == 1.02
    assert np.isnan(units.v_set[[1, 3]]).all()
    assert units.reg.tolist() == [0, 2, 2]


def test_reciprocal_rounds_as_python_complex_division():
    rng = np.random.default_rng(3)
    z = (rng.standard_normal(4000) * 10.0 ** rng.integers(-8, 8, 4000)
         + 1j * rng.standard_normal(4000) * 10.0 ** rng.integers(-8, 8, 4000))
    z = np.concatenate([z, [1e-4j, 2.0, -3.0 + 0j, 1 + 1j, -1 - 1j, 1e-300 + 1e-300j]])
    got = reciprocal(z)
    want = np.array([1.0 / w for w in z.tolist()])
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    assert not np.array_equal((1.0 / z).view(np.uint64), want.view(np.uint64))  # numpy's differs


def _admittances_by_element(case: Case, status: np.ndarray) -> tuple:
    """The element-by-element formulas (as simcore had them before ``Case.arrays``)."""
    z = np.array([complex(br.r, br.x) for br in case.branches])
    z[z == 0] = 1e-4j
    ys = np.array([1.0 / w for w in z.tolist()])
    bc = np.array([br.b for br in case.branches])
    tap = np.array([br.tap * np.exp(1j * np.deg2rad(br.shift_deg)) for br in case.branches])
    on = status.astype(float)
    ytt = on * (ys + 0.5j * bc)
    return (np.array([case.bus_index(br.from_bus) for br in case.branches]),
            np.array([case.bus_index(br.to_bus) for br in case.branches]),
            ytt / (tap * np.conj(tap)), -on * ys / np.conj(tap), -on * ys / tap, ytt)


@pytest.mark.parametrize("name", ["wscc9", "activsg2000"])
def test_branch_admittances_equal_the_element_formulas_bit_for_bit(name):
    case = load_case(name)
    brs = list(case.branches)
    brs[5] = replace(brs[5], r=0.0, x=0.0, ratio=0.0, shift_deg=0.0)  # a jumper
    case = replace(case, branches=tuple(brs))
    status = np.array([br.in_service for br in case.branches])
    status[::3] = False
    for override in (None, status):
        got = branch_admittances(case, override)
        want = _admittances_by_element(case, status if override is not None else
                                       np.array([br.in_service for br in case.branches]))
        for g, w in zip(got, want, strict=True):
            assert g.dtype == w.dtype and np.array_equal(g, w)


def test_the_merge_check_sees_only_in_service_jumpers():
    case = _case()
    jumper = replace(case.branches[3], r=0.0, x=0.0)
    kept = (*case.branches[:2], replace(case.branches[2], in_service=True))
    off = replace(case, branches=(*kept, replace(jumper, in_service=False)))
    on = replace(case, branches=(*kept, jumper))
    pf_off = solve_power_flow(off, PowerFlowOptions(q_limits=False))
    pf_on = solve_power_flow(on, PowerFlowOptions(q_limits=False))
    assert pf_on.v[0] == pytest.approx(pf_on.v[3], abs=1e-12)  # one bus: one voltage
    assert abs(pf_off.v[0] - pf_off.v[3]) > 1e-3


def test_the_direct_csr_form_equals_the_coo_form():
    """``Network.sparse`` builds the CSR arrays straight from a row-by-row pattern (as
    build_network makes it) and goes through COO for any other order: the same matrix."""
    from simcore.network import Network

    net = build_network(load_case("wscc9"))
    direct = net.sparse()
    coo = sp.csr_matrix((net.values, (net.rows, net.cols)), shape=(net.n_bus,) * 2)
    assert np.array_equal(direct.indptr, coo.indptr)
    assert np.array_equal(direct.indices, coo.indices)
    assert np.array_equal(direct.data, coo.data)
    perm = np.random.default_rng(0).permutation(net.rows.size)
    shuffled = Network(net.n_bus, net.rows[perm], net.cols[perm], net.values[perm])
    assert np.array_equal(shuffled.sparse().toarray(), direct.toarray())
    np.testing.assert_array_equal(net.sparse(np.abs(net.values)).toarray(), np.abs(net.dense()))


def test_arrays_survive_pickling_and_a_case_without_its_columns():
    import pickle

    case = _case()
    back = pickle.loads(pickle.dumps(case))
    assert back == case
    np.testing.assert_array_equal(back.arrays.branch, case.arrays.branch)
    old = pickle.loads(pickle.dumps(_case()))
    del old.__dict__["_columns"]  # as a case pickled before the columns existed
    np.testing.assert_array_equal(old.arrays.gen, case.arrays.gen)
