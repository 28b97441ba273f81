"""simcore.powerflow.jacobian: the assembled Jacobian against central finite differences of
the power-flow equations (P, Q and reactive-sharing rows, voltage-dependent loads, a tap with
a phase shift), for several limit states."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.case import Branch, Bus, Case, Generator, Load
from simcore.network import build_network
from simcore.powerflow.controls import structure
from simcore.powerflow.jacobian import Assembler
from simcore.powerflow.solve import _equations, _Problem


def _case() -> Case:
    """Slack 1; plants at 2 and 3 share bus 4 (rmpct 30 / 70), plant 5 holds its own bus; ZIP
    loads; a phase-shifting transformer 4-5."""
    gens = (Generator(1, 0.0, 1.02, 100.0),
            Generator(2, 0.3, 1.0, 100.0, q_min=-1.0, q_max=1.0, reg_bus=4, rmpct=30.0),
            Generator(3, 0.3, 1.0, 100.0, q_min=-1.0, q_max=1.0, reg_bus=4, rmpct=70.0),
            Generator(5, 0.2, 1.01, 100.0, q_min=-1.0, q_max=1.0))
    return Case(
        name="fd", base_mva=100.0, f_hz=60.0,
        buses=(Bus(1, "slack", vm=1.02), Bus(2, "pv"), Bus(3, "pv"), Bus(4, "pq"), Bus(5, "pv"),
               Bus(6, "pq")),
        loads=(Load(4, 0.8, 0.3, p_i=0.2, q_i=0.1, p_z=0.1, q_z=0.2), Load(6, 0.4, 0.1, p_z=0.1)),
        generators=gens,
        branches=(Branch(1, 4, 0.01, 0.3, b=0.02), Branch(2, 4, 0.01, 0.1),
                  Branch(3, 4, 0.01, 0.15), Branch(2, 3, 0.02, 0.4),
                  Branch(4, 5, 0.005, 0.08, ratio=1.03, shift_deg=4.0), Branch(5, 6, 0.02, 0.2),
                  Branch(1, 6, 0.03, 0.3)),
    )


@pytest.mark.parametrize("limit", [(0, 0, 0, 0), (0, 1, 0, 0), (0, 0, -1, 1), (0, 1, 1, 0)])
def test_jacobian_matches_finite_differences(limit):
    case = _case()
    prob = _Problem(case, build_network(case))
    st = structure(prob.kinds, prob.units, np.array(limit, dtype=np.int8))
    rng = np.random.default_rng(7)
    v = 1.0 + 0.05 * rng.standard_normal(case.n_bus)
    theta = 0.1 * rng.standard_normal(case.n_bus)
    n_th = st.theta_cols.size

    def f(x: np.ndarray) -> np.ndarray:
        vv, tt = v.copy(), theta.copy()
        tt[st.theta_cols] = x[:n_th]
        vv[st.v_cols] = x[n_th:]
        return _equations(st, prob.injections(vv, tt) - prob.spec(st, vv))

    x0 = np.concatenate([theta[st.theta_cols], v[st.v_cols]])
    asm = Assembler(prob.net, st)
    jac = asm.matrix(*prob.jacobian(v, theta)).toarray()
    assert jac.shape == (x0.size, x0.size)
    h = 1e-6
    fd = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(x0.size)])
    np.testing.assert_allclose(jac, fd, atol=1e-8, rtol=0)
    if st.share_bus.size:  # the sharing rows are there and not trivial
        assert np.any(jac[-st.share_bus.size:] != 0)


def test_structure_counts_equations_and_unknowns():
    case = _case()
    prob = _Problem(case, build_network(case))
    st = structure(prob.kinds, prob.units, np.zeros(4, dtype=np.int8))
    # bus 4 held by plants 2 and 3 (one sharing row), bus 5 by its own plant
    assert case.buses[st.share_bus[0]].number == 3 and case.buses[st.share_ref[0]].number == 2
    assert st.share_ratio[0] == pytest.approx(70.0 / 30.0)
    assert [case.buses[i].number for i in st.v_cols] == [2, 3, 6]
    assert [case.buses[i].number for i in st.q_rows] == [4, 6]
    assert st.n_unknowns == st.p_rows.size + st.q_rows.size + st.share_bus.size
    all_held = structure(prob.kinds, prob.units, np.array([0, 1, 1, 0], dtype=np.int8))
    assert all_held.share_bus.size == 0  # both plants at a limit: bus 4 is free again
    assert [case.buses[i].number for i in all_held.v_cols] == [2, 3, 4, 6]
    assert [case.buses[i].number for i in all_held.q_rows] == [2, 3, 4, 6]
