"""simcore.models.loads: ZIP shapes, their Jacobian, load steps, coefficient checks."""

from __future__ import annotations

import numpy as np
import pytest

from simcore.build import build_system
from simcore.models.gsc import ModelError
from simcore.models.loads import ZIPCoefficients
from tests.helpers import assert_jacobian_matches_fd, perturbed_state, random_gsc_spec

B = 3


MIXED = ZIPCoefficients(p=(0.2, 0.3, 0.5), q=(0.6, 0.1, 0.3))


@pytest.mark.parametrize("load_model", ["p", "i", "z", MIXED], ids=["p", "i", "z", "zip"])
@pytest.mark.parametrize("singular_M", [False, True])
def test_jacobian_matches_finite_differences(case, pf, load_model, singular_M):
    rng = np.random.default_rng(40)
    spec = random_gsc_spec(rng, B, singular_M=singular_M)
    system = build_system(case, spec, B=B, pf=pf, load_model=load_model)
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


@pytest.mark.parametrize("load_model", ["p", "i", "z", MIXED], ids=["p", "i", "z", "zip"])
def test_initial_point_is_an_equilibrium(case, pf, load_model):
    rng = np.random.default_rng(41)
    system = build_system(case, random_gsc_spec(rng, 4), B=4, pf=pf, load_model=load_model)
    f, g = system.residual(system.x0, system.y0, np.arange(4))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12


@pytest.mark.parametrize(
    ("load_model", "factor"), [("p", 1.0), ("i", 0.9), ("z", 0.81), (MIXED, None)]
)
def test_demand_follows_the_voltage(case, pf, load_model, factor):
    rng = np.random.default_rng(42)
    system = build_system(case, random_gsc_spec(rng, 1), pf=pf, load_model=load_model)
    loads = system.model("zip_load")
    p0 = np.array([ld.p for ld in case.loads])
    q0 = np.array([ld.q for ld in case.loads])
    v = pf.v[None, :].copy()
    s, _ = loads.demand(v)
    np.testing.assert_allclose(s[0], p0 + 1j * q0, rtol=1e-14)  # power-flow demand at v_0
    s, _ = loads.demand(0.9 * v)
    if factor is None:
        fp = 0.2 * 0.81 + 0.3 * 0.9 + 0.5
        fq = 0.6 * 0.81 + 0.1 * 0.9 + 0.3
        np.testing.assert_allclose(s[0], p0 * fp + 1j * q0 * fq, rtol=1e-14)
    else:
        np.testing.assert_allclose(s[0], factor * (p0 + 1j * q0), rtol=1e-14)


def test_load_step_enters_the_balances(case, pf):
    rng = np.random.default_rng(43)
    system = build_system(case, random_gsc_spec(rng, 2), B=2, pf=pf)
    loads = system.model("zip_load")
    i5 = case.bus_index(5)
    loads.add_extra(i5, np.array([0.0, 0.2 + 0.05j]))  # realisation 1 only
    with pytest.raises(ValueError):
        loads.extra[0, i5] = 1.0  # read-only: a write would bypass the cached demand
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert np.abs(f).max() < 1e-12  # a load step acts on the network only
    n = case.n_bus
    assert np.abs(g[0]).max() < 1e-12
    assert g[1, i5] == pytest.approx(-0.2, abs=1e-12)
    assert g[1, n + i5] == pytest.approx(-0.05, abs=1e-12)
    g[1, [i5, n + i5]] = 0.0
    assert np.abs(g[1]).max() < 1e-12
    x, y = perturbed_state(system, rng)
    assert_jacobian_matches_fd(system, x, y, np.arange(2))


def test_loads_do_not_fix_the_angle(case, pf):
    system = build_system(case, random_gsc_spec(np.random.default_rng(0), 2), B=2, pf=pf)
    assert not system.model("zip_load").angle_stiff().any()


def test_unknown_load_model():
    with pytest.raises(ModelError, match="load_model: 'x'"):
        ZIPCoefficients.named("x")


def test_shares_must_sum_to_one():
    with pytest.raises(ModelError, match=r"zip\.q"):
        ZIPCoefficients(p=(0.0, 0.0, 1.0), q=(0.5, 0.0, 0.0))
    with pytest.raises(ModelError, match=r"zip\.p"):
        ZIPCoefficients(p=(0.5, 0.5))


def _first_fit_groups(bus_pos):
    """The reference: each device in the first group that does not hold its bus yet."""
    groups: list[list[int]] = []
    for k, bus in enumerate(bus_pos):
        for group in groups:
            if all(bus_pos[j] != bus for j in group):
                group.append(k)
                break
        else:
            groups.append([k])
    return groups


@pytest.mark.parametrize("seed", range(5))
def test_bus_groups_equal_first_fit(seed):
    """The linear-time grouping of devices by bus (one Jacobian block per group, no bus twice
    in a block) gives the first-fit groups, in order."""
    from simcore.models.gsc import _groups_with_unique_buses

    rng = np.random.default_rng(seed)
    bus_pos = rng.integers(0, 30, size=200)
    got = [g.tolist() for g in _groups_with_unique_buses(bus_pos)]
    assert got == _first_fit_groups(bus_pos.tolist())
    for g in got:
        assert len(set(bus_pos[g].tolist())) == len(g)
