"""The sparse path: CSC assembly equal to the dense Jacobian entry for entry, the sparse
iteration matrix, whole runs sparse vs dense (WSCC 9 with GSC and with machines, MATPOWER
case300), the sparse network arithmetic, solver selection and validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simcore import klu
from simcore.build import GSCSpec, build_system
from simcore.build_machines import MachineSpec
from simcore.cases import load_case
from simcore.dae import EvalContext
from simcore.events import BranchOutage, DeviceTrip, LoadStep
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import SPARSE_ABOVE, IntegratorOptions, TrapezoidIntegrator
from simcore.linsolve import SparseLUSolver
from simcore.models.loads import ZIPCoefficients
from simcore.network import injections
from simcore.powerflow import solve_power_flow
from simcore.run import Scenario, simulate
from simcore.sparse import IterationPattern

CASE300 = Path(__file__).parents[1] / "data" / "case300.m"


@pytest.fixture(scope="module")
def case300():
    return load_case(CASE300)


def vsm(B: int, n: int, seed: int = 3) -> GSCSpec:
    """VSM preset with random damping and stiffness couplings (diagonal M), per realisation."""
    rng = np.random.default_rng(seed)
    mats = {k: np.broadcast_to(v, (B, n, 2, 2)).copy()
            for k, v in get_gsc_preset("vsm").matrices().items()}
    mats["M"][..., 1, 1] *= rng.uniform(0.3, 1.0, (B, n))
    mats["D"][..., 0, 1] = rng.uniform(-0.1, 0.1, (B, n))
    mats["D"][..., 1, 0] = rng.uniform(-0.1, 0.1, (B, n))
    mats["K"][..., 1, 0] = rng.uniform(-0.5, 0.5, (B, n))
    return GSCSpec(**mats)


def perturbed(system, scale: float = 1e-2, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = system.x0 + scale * rng.standard_normal(system.x0.shape)
    y = system.y0 + scale * rng.standard_normal(system.y0.shape)
    return x, y


ZIP = ZIPCoefficients((0.3, 0.3, 0.4), (0.5, 0.2, 0.3))


def systems(case, case300):
    machines = MachineSpec("sixth", exciter="dc1", governor="tg1", pss="pss2", damping=1.0)
    return {
        "wscc9_gsc_zip": build_system(case, vsm(3, 3), B=3, load_model=ZIP),
        "wscc9_machines": build_system(case, None, B=2, machines=machines, load_model=ZIP),
        "case300_gsc": build_system(case300, vsm(2, len(case300.generators)), B=2),
    }


# ------------------------------------------------------------------ assembly
@pytest.mark.parametrize("name", ["wscc9_gsc_zip", "wscc9_machines", "case300_gsc"])
def test_sparse_jacobian_equals_the_dense_one_entry_for_entry(case, case300, name):
    system = systems(case, case300)[name]
    x, y = perturbed(system)
    sel = np.arange(system.B)
    J = system.jacobian_sparse(x, y, sel)
    dense = system.jacobian_dense(x, y, sel)
    np.testing.assert_array_equal(J.pattern.dense(J.data), dense)
    # every non-zero of the dense matrix has a slot; the CSC structure is canonical
    assert np.count_nonzero(dense[0]) <= J.pattern.nnz
    A = J.matrix(0)
    assert A.has_canonical_format
    np.testing.assert_array_equal(A.toarray(), dense[0])
    # a second evaluation (other point, subset) reuses the pattern
    x2, y2 = perturbed(system, seed=1)
    J2 = system.jacobian_sparse(x2[1:], y2[1:], sel[1:])
    assert J2.pattern is J.pattern
    np.testing.assert_array_equal(J2.pattern.dense(J2.data),
                                  system.jacobian_dense(x2[1:], y2[1:], sel[1:]))


def test_sparse_iteration_matrix_equals_the_dense_one(case, case300):
    system = systems(case, case300)["case300_gsc"]
    x, y = perturbed(system)
    sel = np.arange(system.B)
    nx, h = system.layout.nx, 0.01
    T = system.mass_diagonal()
    np.testing.assert_array_equal(T, np.diagonal(system.mass_matrix(), axis1=1, axis2=2))
    neg_cf = -np.where(T == 0.0, 1.0, 0.5 * h)
    J = system.jacobian_sparse(x, y, sel)
    data = IterationPattern(J.pattern, nx).assemble(J.data.copy(), neg_cf, T)
    A = system.jacobian_dense(x, y, sel)
    A[:, :nx, :] *= neg_cf[:, :, None]
    A[:, :nx, :nx] += system.mass_matrix()
    np.testing.assert_array_equal(J.pattern.dense(data), A)


def test_pattern_and_symbolic_analysis_survive_an_outage_and_a_trip(case300):
    """Outages keep the network's pattern and trips the devices': the same JacobianPattern
    (and so one KLU symbolic analysis) before and after, with the new values."""
    system = build_system(case300, vsm(1, len(case300.generators)), B=1)
    sel = np.arange(1)
    before = system.jacobian_sparse(system.x0, system.y0, sel)
    solver = SparseLUSolver("klu")
    solver.factorize(before.pattern, before.data)
    symbolic = solver._klu
    BranchOutage(0.1, 10).apply(system)
    DeviceTrip(0.1, 5).apply(system)
    after = system.jacobian_sparse(system.x0, system.y0, sel)
    assert after.pattern is before.pattern
    assert not np.array_equal(after.data, before.data)
    np.testing.assert_array_equal(after.pattern.dense(after.data),
                                  system.jacobian_dense(system.x0, system.y0, sel))
    solver.factorize(after.pattern, after.data)
    assert solver._klu is symbolic


def test_mass_diagonal_is_none_for_a_coupled_M(case):
    mats = get_gsc_preset("vsm").matrices()
    mats["M"][0, 0], mats["M"][0, 1], mats["M"][1, 0] = 0.05, 0.1, 0.1
    system = build_system(case, GSCSpec(**mats))
    assert system.mass_diagonal() is None


def test_sparse_network_arithmetic_matches_the_injections(case300):
    """The network kernel (a loop over Y's stored entries, simcore.network) equals the complex
    injections of simcore.network.injections (a separate formula, scipy's sparse product) to
    round-off; only the P and Q rows change."""
    system = build_system(case300, vsm(2, len(case300.generators)), B=2)
    x, y = perturbed(system)
    g0 = np.random.default_rng(5).standard_normal(y.shape)
    ctx = EvalContext(x=x, y=y, sel=np.arange(2), layout=system.layout, g=g0.copy())
    system.network.residual(ctx)
    n = case300.n_bus
    S = injections(system.network.network, y[:, n : 2 * n], y[:, :n])
    np.testing.assert_allclose(ctx.g[:, :n] - g0[:, :n], -S.real, rtol=0, atol=1e-11)
    np.testing.assert_allclose(ctx.g[:, n : 2 * n] - g0[:, n : 2 * n], -S.imag, rtol=0,
                               atol=1e-11)
    np.testing.assert_array_equal(ctx.g[:, 2 * n :], g0[:, 2 * n :])


# ------------------------------------------------------------------ solver
def test_sparse_solver_solves_and_marks_singular_matrices(case300):
    system = build_system(case300, vsm(1, len(case300.generators)), B=1)
    x, y = perturbed(system)
    J = system.jacobian_sparse(x, y, np.arange(1))
    T = system.mass_diagonal()
    IterationPattern(J.pattern, system.layout.nx).assemble(
        J.data, -np.where(T == 0.0, 1.0, 0.005), T)  # the iteration matrix, h = 0.01 s
    data = np.concatenate([J.data, np.zeros_like(J.data), np.full_like(J.data, np.nan)])
    rhs = np.random.default_rng(0).standard_normal((3, system.layout.n))
    for backend in ("klu", "superlu"):
        solver = SparseLUSolver(backend)
        factors = solver.factorize(J.pattern, data)
        out = solver.solve(factors, rhs)
        A = J.matrix(0)
        np.testing.assert_allclose(out[0], np.linalg.solve(A.toarray(), rhs[0]), rtol=1e-9, atol=0)
        assert factors[1] is None and factors[2] is None
        assert np.isnan(out[1:]).all()


def test_solver_falls_back_to_superlu_without_kvxopt(monkeypatch):
    monkeypatch.setattr(klu, "_klu", None)
    assert SparseLUSolver().backend == "superlu"
    with pytest.raises(ValueError, match="backend: 'klu' needs kvxopt"):
        SparseLUSolver("klu")
    with pytest.raises(ValueError, match="backend: 'umfpack'"):
        SparseLUSolver("umfpack")


# ------------------------------------------------------------------ whole runs
EVENTS_GSC = (LoadStep(0.5, 5, 0.5, 0.5), BranchOutage(1.0, 4), DeviceTrip(1.5, 1))


def _run(case, spec, solver, events, t_end=3.0, B=3, backend="numpy", machines=None, **kw):
    sc = Scenario(case, spec, B=B, events=events, machines=machines,
                  integrator=IntegratorOptions(t_end=t_end, linear_solver=solver,
                                               backend=backend, **kw))
    return simulate(sc)


def _same(a, b, atol=1e-9):
    np.testing.assert_array_equal(a.integration.failed, b.integration.failed)
    np.testing.assert_array_equal(a.integration.reason, b.integration.reason)
    np.testing.assert_array_equal(a.verdict.stable, b.verdict.stable)
    np.testing.assert_array_equal(a.trajectory.t, b.trajectory.t)
    ok = ~a.integration.failed
    np.testing.assert_allclose(a.trajectory.values[ok], b.trajectory.values[ok], rtol=0,
                               atol=atol)


@pytest.mark.parametrize("backend", ["numpy", "compiled"])
def test_wscc9_gsc_sparse_run_equals_dense(case, backend):
    """Load step, branch outage, converter trip; a realisation with a huge step fails (masked)
    on both paths at the same time."""
    B = 3
    spec = vsm(B, 3)
    events = (LoadStep(0.5, 5, 0.5, 0.5, sign=np.array([1.0, -1.0, 40.0])), *EVENTS_GSC[1:])
    sparse = _run(case, spec, "sparse", events, B=B)
    assert sparse.integration.failed.tolist() == [False, False, True]
    dense = _run(case, spec, "dense", events, B=B, backend=backend)
    _same(sparse, dense)
    np.testing.assert_array_equal(sparse.integration.fail_time, dense.integration.fail_time)


@pytest.mark.parametrize("model", ["classical", "two-axis"])
def test_wscc9_machines_sparse_run_equals_dense(case, model):
    exciter = "none" if model == "classical" else "dc1"
    machines = MachineSpec(model, exciter=exciter, damping=2.0)
    events = (LoadStep(0.5, 5, 0.5, 0.5), BranchOutage(1.0, 8))
    sparse = _run(case, None, "sparse", events, B=1, machines=machines)
    dense = _run(case, None, "dense", events, B=1, machines=machines)
    assert not sparse.integration.failed.any()
    _same(sparse, dense)


def test_case300_sparse_run_equals_dense(case300):
    """The larger grid through build_system + TrapezoidIntegrator (no dense eigenvalues):
    load step, branch outage and converter trip, sparse vs dense (both with the stall rule
    above SPARSE_ABOVE variables)."""
    B = 1  # the dense path inverts 876 x 876 matrices: keep the test short
    spec = vsm(B, len(case300.generators))
    bus = case300.loads[0].bus
    events = [LoadStep(0.1, bus, 0.5, 0.5), BranchOutage(0.2, 10), DeviceTrip(0.3, 5)]
    out = {}
    for solver in ("sparse", "dense"):
        system = build_system(case300, spec, B=B)
        assert system.layout.n > SPARSE_ABOVE
        integ = TrapezoidIntegrator(system, IntegratorOptions(t_end=0.5, linear_solver=solver))
        assert integ.sparse == (solver == "sparse")
        out[solver] = integ.run(events)
    a, b = out["sparse"], out["dense"]
    assert not a.failed.any() and not b.failed.any()
    z0 = np.concatenate([system.x0, system.y0], axis=1)
    assert np.abs(a.z - z0).max() > 1e-3  # the events moved the point
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-9)


# ------------------------------------------------------------------ selection and validation
def test_auto_selection_by_size(case, case300):
    small = TrapezoidIntegrator(build_system(case, vsm(1, 3)), IntegratorOptions())
    assert not small.sparse and small.compiled
    big = TrapezoidIntegrator(build_system(case300, vsm(1, len(case300.generators))),
                              IntegratorOptions())
    assert big.sparse and not big.compiled
    assert isinstance(big.solver, SparseLUSolver)
    forced = TrapezoidIntegrator(build_system(case, vsm(1, 3)),
                                 IntegratorOptions(linear_solver="sparse"))
    assert forced.sparse and not forced.compiled


def test_linear_solver_validation(case, case300):
    with pytest.raises(ValueError, match="linear_solver: invalid value 'klu'"):
        IntegratorOptions(linear_solver="klu")
    with pytest.raises(ValueError, match="backend: 'compiled' stores a dense 876 x 876"):
        TrapezoidIntegrator(build_system(case300, vsm(1, len(case300.generators))),
                            IntegratorOptions(backend="compiled"))
    with pytest.raises(ValueError, match="backend: 'compiled'"):
        TrapezoidIntegrator(build_system(case, vsm(1, 3)),
                            IntegratorOptions(backend="compiled", linear_solver="sparse"))


def coupled_m(B: int = 3) -> GSCSpec:
    """VSM with ``M`` coupled on ``ln e`` and ``omega``: positive definite, singular (rank 1:
    one combination is algebraic) and diagonal, one realisation each, per converter."""
    mats = {k: np.broadcast_to(v, (B, 3, 2, 2)).copy()
            for k, v in get_gsc_preset("vsm").matrices().items()}
    mats["M"][0] = [[0.05, 0.1], [0.1, 10.0]]
    mats["M"][1] = [[0.01, 0.1], [0.1, 1.0]]  # det 0
    return GSCSpec(**mats)


def test_coupled_M_is_rotated_per_pair_and_matches_the_dense_path(case):
    """The sparse path rotates each converter's (rho, omega) rows by its own 2x2 SVD (no dense
    T): the same trajectories and verdicts as the dense path's SVD rotation."""
    system = build_system(case, coupled_m(), B=3)
    d, pairs, blocks = system.mass_pairs()
    T = system.mass_matrix()
    np.testing.assert_array_equal(d, np.diagonal(T, axis1=1, axis2=2))
    np.testing.assert_array_equal(blocks, T[:, pairs[:, :, None], pairs[:, None, :]])
    assert pairs.shape == (3, 2)  # one pair per converter
    events = (LoadStep(0.5, 5, 0.5, 0.5), BranchOutage(1.0, 8))
    sparse = _run(case, coupled_m(), "sparse", events)
    dense = _run(case, coupled_m(), "dense", events)
    assert not sparse.integration.failed.any()
    _same(sparse, dense)


def test_sparse_pair_iteration_matrix_equals_the_rotated_dense_one(case):
    system = build_system(case, coupled_m(), B=3)
    integ = TrapezoidIntegrator(system, IntegratorOptions(linear_solver="sparse"))
    mass = integ.mass
    x, y = perturbed(system)
    sel, nx, h = np.arange(system.B), system.layout.nx, 0.01
    J = system.jacobian_sparse(x, y, sel, mass.pairs)
    data = IterationPattern(J.pattern, nx).assemble(
        J.data.copy(), -mass.row_factor(h, sel), mass.t_diagonal(sel), mass.Ut_pairs,
        mass.T_pairs)
    Ut = np.broadcast_to(np.eye(nx), (system.B, nx, nx)).copy()
    a, b = mass.pairs[:, 0], mass.pairs[:, 1]
    for r, c in ((0, 0), (0, 1), (1, 0), (1, 1)):
        Ut[:, (a, b)[r], (a, b)[c]] = mass.Ut_pairs[..., r, c]
    A = system.jacobian_dense(x, y, sel)
    A[:, :nx] = -mass.row_factor(h, sel)[:, :, None] * (Ut @ A[:, :nx])
    A[:, :nx, :nx] += Ut @ system.mass_matrix()
    np.testing.assert_allclose(J.pattern.dense(data), A, rtol=0, atol=1e-12)


def test_power_flow_solves_with_superlu_without_kvxopt(monkeypatch):
    """The power flow's KLU (simcore.klu, shared with the integrator) has the same fallback."""
    case = load_case(CASE300)
    with_klu = solve_power_flow(case)
    monkeypatch.setattr(klu, "_klu", None)
    without = solve_power_flow(case)
    np.testing.assert_allclose(without.v, with_klu.v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(without.theta, with_klu.theta, rtol=0, atol=1e-10)
