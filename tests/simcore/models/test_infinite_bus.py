"""simcore.models.infinite_bus: a bus held at its power-flow voltage."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore.build import build_system
from simcore.case import CaseError
from tests.helpers import assert_jacobian_matches_fd, perturbed_state, random_gsc_spec

B = 3


def _system(case, pf, seed, B=B, **kw):
    rng = np.random.default_rng(seed)
    spec = random_gsc_spec(rng, B, n=2, **kw)
    return build_system(case, spec, B=B, pf=pf, infinite_buses=(1,)), rng


def test_layout(case, pf):
    system, _ = _system(case, pf, 0)
    lay = system.layout
    assert lay.extra_algeb_names == ["inf_1.p", "inf_1.q"]
    assert [s.split(".")[0] for s in lay.state_names[::4]] == ["gsc_2", "gsc_3"]
    assert lay.ny == 2 * case.n_bus + 2
    # the initial injections are the slack generation
    np.testing.assert_allclose(system.y0[:, -2:], [[pf.gen_p[0], pf.gen_q[0]]] * B)


@pytest.mark.parametrize("load_model", ["p", "z"])
@pytest.mark.parametrize("singular_M", [False, True])
def test_jacobian_matches_finite_differences(case, pf, load_model, singular_M):
    rng = np.random.default_rng(50)
    spec = random_gsc_spec(rng, B, n=2, singular_M=singular_M)
    system = build_system(case, spec, B=B, pf=pf, infinite_buses=(1,), load_model=load_model)
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


@pytest.mark.parametrize("dual", [False, True])
def test_initial_point_is_an_equilibrium(case, pf, dual):
    system, _ = _system(case, pf, 51, B=4, dual=dual)
    f, g = system.residual(system.x0, system.y0, np.arange(4))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12


def test_holds_voltage_and_angle(case, pf):
    system, rng = _system(case, pf, 52)
    x, y = perturbed_state(system, rng)
    _, g = system.residual(x, y, np.arange(B))
    i1 = case.bus_index(1)
    np.testing.assert_allclose(g[:, -2], y[:, case.n_bus + i1] - pf.v[i1])
    np.testing.assert_allclose(g[:, -1], y[:, i1] - pf.theta[i1])


def test_fixes_the_angle_reference(case, pf):
    """Without converter angle stiffness (``K12 = K22 = 0``) the infinite bus alone fixes it."""
    spec = random_gsc_spec(np.random.default_rng(1), 2, n=2)
    K = spec.K.copy()
    K[..., :, 1] = 0.0
    system = build_system(case, dataclasses.replace(spec, K=K), B=2, pf=pf, infinite_buses=(1,))
    assert not system.model("gsc").angle_stiff().any()
    assert system.angle_stiff().all()


def test_unknown_bus(case, pf):
    with pytest.raises(CaseError, match="bus 42"):
        build_system(
            case, random_gsc_spec(np.random.default_rng(0), 1), pf=pf, infinite_buses=(42,)
        )
