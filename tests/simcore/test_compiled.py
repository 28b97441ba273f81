"""The compiled Newton kernel against the numpy models and the numpy integrator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore import compiled
from simcore.build import GSCSpec, build_system
from simcore.build_gfl import static_to_gfl
from simcore.build_machines import MachineSpec, builtin_dynamic_data
from simcore.events import BranchOutage, DeviceTrip, GeneratorTrip, LoadStep, add_import
from simcore.gsc_presets import get_gsc_preset
from simcore.integrate import IntegratorOptions, TrapezoidIntegrator
from simcore.linsolve import DenseBatchedSolver
from simcore.models import MODELS
from simcore.models.gfl_params import GFLParams
from simcore.powerflow import solve_power_flow
from simcore.run import Scenario, simulate
from simcore.trajectory import TrajectoryRecorder

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba is not installed")


def _random_params(B: int, rng: np.random.Generator):
    """Coupled D and K, diagonal M with a singular entry, some dual converters."""
    M = np.zeros((B, 3, 2, 2))
    M[..., 0, 0] = rng.choice([0.0, 0.3], size=(B, 3))
    M[..., 1, 1] = rng.uniform(0.5, 5.0, (B, 3))
    D = rng.uniform(-1.0, 5.0, (B, 3, 2, 2))
    K = rng.uniform(0.0, 5.0, (B, 3, 2, 2))
    dual = rng.random((B, 3)) < 0.3
    # the dual voltage row's sign of p_o - p: both, per device (docs/model.md)
    return GSCSpec(M=M, D=D, K=K, dual=dual, dual_sign=rng.choice([-1.0, 1.0], (B, 3)))


def _perturbed(system, rng):
    z = np.concatenate([system.x0, system.y0], axis=1)
    return z + rng.normal(0.0, 0.05, z.shape)


@pytest.mark.parametrize("load_model", ["p", "z", "i"])
def test_residual_and_jacobian_equal_the_numpy_models(case, load_model):
    rng = np.random.default_rng(11)
    B = 6
    system = build_system(case, _random_params(B, rng), B=B, load_model=load_model)
    LoadStep(1.0, 5, 0.4, 0.3, sign=rng.choice([-1.0, 1.0], B)).apply(system)
    BranchOutage(1.0, 4).apply(system)
    DeviceTrip(1.0, 1).apply(system)
    integ = TrapezoidIntegrator(system, IntegratorOptions(backend="numpy"))
    nx = integ.nx
    z = _perturbed(system, rng)
    x0 = z[:, :nx] + rng.normal(0.0, 0.01, (B, nx))
    fterm = rng.normal(0.0, 0.01, (B, nx))
    sel = np.array([4, 0, 2])  # a subset, out of order
    h = 0.01
    r_np, fr_np = integ._residual(z[sel], x0[sel], fterm[sel], h, sel)
    arrays = compiled.kernel_arrays(system)
    r_c, fr_c = compiled.residual(arrays, z[sel], x0[sel], fterm[sel], h, sel,
                                  integ.mass.Tt, integ.mass.alg)
    np.testing.assert_allclose(r_c, r_np, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fr_c, fr_np, rtol=1e-12, atol=1e-12)
    J_np = system.jacobian_dense(z[sel, :nx], z[sel, nx:], sel)
    J_c = compiled.jacobian(arrays, z[sel], sel)
    np.testing.assert_allclose(J_c, J_np, rtol=1e-12, atol=1e-12)


def _scenario(case, backend: str, B: int = 6) -> Scenario:
    rng = np.random.default_rng(5)
    mats = {k: np.broadcast_to(v, (B, 3, 2, 2)).copy()
            for k, v in get_gsc_preset("vsm").matrices().items()}
    mats["M"][..., 1, 1] = np.exp(rng.uniform(np.log(0.05), np.log(20.0), (B, 3)))
    mats["D"][..., 1, 1] = np.exp(rng.uniform(np.log(0.5), np.log(50.0), (B, 3)))
    mats["D"][3, :, 1, 1] = -60.0  # diverges: masked in both back-ends
    return Scenario(
        case, GSCSpec(mats["M"], mats["D"], mats["K"]), B=B,
        events=(LoadStep(1.0, 5, 0.5, 0.5, sign=np.where(rng.random(B) < 0.5, 1.0, -1.0)),
                BranchOutage(2.0, 7), DeviceTrip(2.5, 2)),
        integrator=IntegratorOptions(t_end=4.0, backend=backend),
    )


def test_runs_match_the_numpy_integrator(case):
    runs = {b: simulate(_scenario(case, b), record=False) for b in ("numpy", "compiled")}
    a, c = (runs[b].table() for b in ("numpy", "compiled"))
    assert runs["compiled"].integration.failed[3] and runs["numpy"].integration.failed[3]
    num = [col for col in a.columns if a[col].dtype.kind == "f"]
    other = [col for col in a.columns if col not in num and col != "wall_s"]
    assert (a[other] == c[other]).all().all()
    np.testing.assert_allclose(c[num].to_numpy(float), a[num].to_numpy(float),
                               rtol=1e-8, atol=1e-10)
    st_a, st_c = (runs[b].integration.stats for b in ("numpy", "compiled"))
    assert abs(st_c.newton_iterations - st_a.newton_iterations) <= 0.01 * st_a.newton_iterations


def test_auto_picks_the_compiled_kernel_and_numpy_can_be_forced(case):
    system = build_system(case, GSCSpec(**get_gsc_preset("vsm").matrices()), B=2)
    assert TrapezoidIntegrator(system, IntegratorOptions()).compiled
    assert not TrapezoidIntegrator(system, IntegratorOptions(backend="numpy")).compiled
    own = TrapezoidIntegrator(system, IntegratorOptions(), solver=DenseBatchedSolver())
    assert not own.compiled  # a caller's linear solver is used, in the numpy back-end


def test_unsupported_systems_use_numpy_or_refuse_the_compiled_backend(case):
    mats = get_gsc_preset("vsm").matrices()
    mats["M"] = np.array([[0.5, 0.1], [0.1, 2.0]])  # non-diagonal M: rotated rows
    system = build_system(case, GSCSpec(**mats), B=1)
    assert not TrapezoidIntegrator(system, IntegratorOptions()).compiled
    with pytest.raises(ValueError, match="backend"):
        TrapezoidIntegrator(system, IntegratorOptions(backend="compiled"))


def test_backend_option_is_validated():
    with pytest.raises(ValueError, match="backend"):
        IntegratorOptions(backend="gpu")
    assert dataclasses.replace(IntegratorOptions(), backend="numpy").backend == "numpy"


def test_compiled_extrapolation_has_the_bits_of_the_numpy_sum():
    rng = np.random.default_rng(2)
    buf = rng.normal(size=(5, 40, 7))
    slots = np.array([3, 4, 0, 1])
    w = rng.normal(size=4)
    for rows in (np.arange(40), np.array([1, 5, 39])):
        assert np.array_equal(compiled.extrapolate(buf, slots, w, rows),
                              compiled.extrapolate_numpy(buf, slots, w, rows))


# ------------------------------------------------------------------ machines and controls
# One system with every machine and control kind the compiled path has (numba compiles one
# specialisation per combination of kinds, so one combination tests them all for the price of
# one compilation):
# G1 classical with a TG1 governor, G2 two-axis and G3 sixth order, each with DC1, TG1 and
# PSS2, d-axis saturation, a static generator (a 40 MW import at bus 7) and ZIP loads.
MIXED_KINDS = ("classical", "two-axis", "sixth")


@pytest.fixture(scope="module")
def mixed(case):
    """``(case, pf, spec, static)`` of the every-kind system."""
    dyn = builtin_dynamic_data("wscc9")
    machines = tuple(dataclasses.replace(m, kind=k) for m, k in zip(dyn.machines, MIXED_KINDS,
                                                                    strict=True))
    data = dataclasses.replace(  # a classical machine has no field winding: no exciter, no PSS
        dyn, machines=machines, exciters=tuple(e for e in dyn.exciters if e.bus != 1),
        pss=tuple(p for p in dyn.pss if p.bus != 1))
    spec = MachineSpec("from-data", exciter="from-data", governor="tg1", pss="from-data",
                       saturation=True, data=data)
    with_import, k = add_import(case, 7, 40.0)
    return with_import, solve_power_flow(with_import), spec, (k,)


def _machine_system(mixed, B: int):
    case, pf, spec, static = mixed
    system = build_system(case, None, B=B, pf=pf, machines=spec, load_model="z",
                          static_generators=static)
    assert compiled.supports(system), [m.name for m in system.models]
    return system


def test_the_mixed_system_has_every_compiled_kind(mixed):
    """Every kind but the converters and the infinite bus (the GFL system below has them)."""
    names = {m.name for m in _machine_system(mixed, 1).models}
    assert names == set(compiled.KINDS) - {"gsc", "gfl", "infinite_bus"}


def test_machine_residual_and_jacobian_equal_the_numpy_models(mixed):
    """Every model kind on the compiled path gives the numpy path's residual and Jacobian,
    limits active and not, with a tripped machine and a static generator."""
    rng = np.random.default_rng(3)
    B = 5
    system = _machine_system(mixed, B)
    GeneratorTrip(1.0, 3).apply(system)
    LoadStep(1.0, 5, 0.4, 0.3).apply(system)
    for limits in (True, False):
        for m in system.models:
            if hasattr(m, "limits_active"):
                m.limits_active = limits
        _assert_kernel_equals_numpy(system, _perturbed(system, rng), rng)


def _assert_kernel_equals_numpy(system, z: np.ndarray, rng: np.random.Generator) -> None:
    """The compiled residual (and its f part) and Jacobian at ``z`` (``(5, N)``) equal the
    numpy path's to 1e-12, on realisations 4, 0, 2 of the batch."""
    integ = TrapezoidIntegrator(system, IntegratorOptions(backend="numpy"))
    nx, B = integ.nx, z.shape[0]
    x0 = z[:, :nx] + rng.normal(0.0, 0.01, (B, nx))
    fterm = rng.normal(0.0, 0.01, (B, nx))
    sel = np.array([4, 0, 2])
    r_np, fr_np = integ._residual(z[sel], x0[sel], fterm[sel], 0.01, sel)
    arrays = compiled.kernel_arrays(system)
    r_c, fr_c = compiled.residual(arrays, z[sel], x0[sel], fterm[sel], 0.01, sel,
                                  integ.mass.Tt, integ.mass.alg)
    np.testing.assert_allclose(r_c, r_np, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fr_c, fr_np, rtol=1e-12, atol=1e-12)
    J_np = system.jacobian_dense(z[sel, :nx], z[sel, nx:], sel)
    np.testing.assert_allclose(compiled.jacobian(arrays, z[sel], sel), J_np,
                               rtol=1e-12, atol=1e-12)


def _machine_run(mixed, backend: str, margin: float, B: int = 4):
    """Load steps of several sizes, a branch outage and a machine trip; the exciters'
    ceilings ``margin`` above their initial ``vr`` and the governors' 0.1 pu above their
    set-points, so that the limiters act."""
    system = _machine_system(mixed, B)
    for m in system.models:
        if m.name == "exciter_dc1":
            vr0 = system.x0[0, m.x_idx[:, 1]]
            m.p["vr_max"] = np.broadcast_to(vr0 + margin, (B, m.n))
        if m.name == "governor_tg1":
            m.p["t_max"] = np.broadcast_to(m.setpoints["p_ref"] + 0.1, (B, m.n))
    integ = TrapezoidIntegrator(system, IntegratorOptions(t_end=3.0, backend=backend))
    size = np.linspace(0.05, 0.25, B)
    events = [LoadStep(0.5, 5, size, size), BranchOutage(1.5, 8), GeneratorTrip(2.0, 3)]
    return system, integ, integ.run(events)


@pytest.mark.parametrize(("margin", "on_limit"), [
    # the ceilings are hit: two realisations end on them, Newton gives up on the others
    # (the larger load steps), the same way on both back-ends
    (0.02, True),
    (1.0, False),  # the limiters act for a while, every run completes
])
def test_machine_runs_match_the_numpy_integrator(mixed, margin, on_limit):
    """Both back-ends give the same trajectories, failures and Newton counts."""
    runs = {b: _machine_run(mixed, b, margin) for b in ("numpy", "compiled")}
    system, integ, res = runs["compiled"]
    assert integ.compiled and not runs["numpy"][1].compiled
    ref = runs["numpy"][2]
    assert np.array_equal(res.failed, ref.failed)
    assert list(res.reason) == list(ref.reason)
    np.testing.assert_array_equal(res.fail_time, ref.fail_time)
    np.testing.assert_allclose(res.z, ref.z, rtol=1e-10, atol=1e-10)
    assert res.stats.newton_iterations == ref.stats.newton_iterations
    if on_limit:  # the limiter acted: vr sits on its ceiling where the run completed
        assert res.failed.any() and not res.failed.all()
        dc1 = system.model("exciter_dc1")
        gap = dc1.p["vr_max"] - res.z[:, dc1.x_idx[:, 1]]
        assert np.all(np.abs(gap[~res.failed]).min(axis=1) < 1e-9)
    else:
        assert not res.failed.any()


def test_unsupported_models_are_named(case, pf):
    """Every model of simcore.models is on the compiled path; a model the kernel does not know
    (here a static generator under another name) is named, and the system runs numpy."""
    system = build_system(case, None, B=1, pf=pf, machines=MachineSpec("classical"),
                          static_generators=(2,))
    assert compiled.supports(system)
    assert {name for name, _ in MODELS} == set(compiled.KINDS)
    system.model("static_gen").name = "uncompiled_gen"
    assert compiled.unsupported_models(system) == ["uncompiled_gen"]
    assert not compiled.supports(system)
    assert not TrapezoidIntegrator(system, IntegratorOptions()).compiled
    with pytest.raises(ValueError, match="uncompiled_gen: no compiled kernel"):
        TrapezoidIntegrator(system, IntegratorOptions(backend="compiled"))


# ------------------------------------------------------------------ converters and an infinite bus
# One more combination of kinds: wscc9 with an infinite bus at bus 1, a classical machine at
# bus 2 and a grid-following converter (REGC_A + REEC_A, voltage control, PLL) at bus 3, ZIP
# loads. The converter's current limit and dip threshold are tight, so that a load step
# takes it into the dip logic (freeze, Iqinj) and onto its current limit.
GFL_PARAMS = GFLParams(q_control="v", pll=True, kvp=0.5, kc=0.02, v_dip=1.0, i_max=0.7,
                       q_max=2.0, q_min=-2.0)


def _gfl_system(case, pf, B: int):
    system = build_system(case, None, B=B, pf=pf, machines=MachineSpec("classical",
                                                                       damping=5.0),
                          load_model="z", static_generators=(2,), infinite_buses=(1,))
    system = static_to_gfl(system, pf, GFL_PARAMS)
    assert {m.name for m in system.models} == {"infinite_bus", "classical", "gfl", "zip_load"}
    assert compiled.supports(system)
    return system


def test_gfl_and_infinite_bus_residual_and_jacobian_equal_the_numpy_models(case, pf):
    """The converter's and the infinite bus's kernels give the numpy path's residual and
    Jacobian, limits active and not, in a dip and on the current limit."""
    rng = np.random.default_rng(4)
    B = 5
    system = _gfl_system(case, pf, B)
    gfl = system.model("gfl")
    GeneratorTrip(1.0, 2).apply(system)
    for limits in (True, False):
        gfl.limits_active = limits
        nx = system.layout.nx
        z = _perturbed(system, rng)
        z[0, nx + system.layout.n_bus + gfl.bus_pos[0]] = 0.7  # a dip
        z[2, gfl.col("xv")[0]] = 1.5  # Iqcmd on the current limit
        _assert_kernel_equals_numpy(system, z, rng)


def test_gfl_runs_match_the_numpy_integrator(case, pf):
    """Load steps of several sizes next to the converter (bus 9), a branch outage and the trip
    of the converter: both back-ends give the same trajectories, failures and Newton
    counts; the dip logic and the current limit acted."""
    B = 4
    runs = {}
    for backend in ("numpy", "compiled"):
        system = _gfl_system(case, pf, B)
        gfl, lay = system.model("gfl"), system.layout
        cols = np.array([lay.nx + lay.n_bus + gfl.bus_pos[0], gfl.col("ip")[0],
                         gfl.col("iq")[0]])
        rec = TrajectoryRecorder(cols, ["v", "ip", "iq"], system.angle_vector())
        integ = TrapezoidIntegrator(system, IntegratorOptions(t_end=3.0, backend=backend))
        size = np.linspace(0.1, 0.7, B)
        events = [LoadStep(0.5, 9, size, size), BranchOutage(1.5, 4), GeneratorTrip(2.5, 3)]
        runs[backend] = (integ, integ.run(events, observers=[rec]), rec.result())
    integ, res, tr = runs["compiled"]
    assert integ.compiled and not runs["numpy"][0].compiled
    _, ref, tr_ref = runs["numpy"]
    # Newton gives up on the largest step, the same way on both back-ends
    assert res.failed.any() and not res.failed.all()
    assert np.array_equal(res.failed, ref.failed)
    assert list(res.reason) == list(ref.reason)
    np.testing.assert_array_equal(res.fail_time, ref.fail_time)
    np.testing.assert_allclose(res.z, ref.z, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(tr.values, tr_ref.values, rtol=1e-10, atol=1e-10)
    assert res.stats.newton_iterations == ref.stats.newton_iterations
    v, current = tr.values[..., 0], np.hypot(tr.values[..., 1], tr.values[..., 2])
    assert np.all(np.nanmin(v, axis=1) < GFL_PARAMS.v_dip)  # in the dip logic
    assert np.all(np.nanmax(current, axis=1) > GFL_PARAMS.i_max - 1e-6)  # on the limit


def test_auto_compiles_machine_grids_from_a_campaign_sized_batch(case, pf, mixed):
    """``backend="auto"``: converters and loads compiled at any ``B``; machines and controls
    only from ``AUTO_OTHER_KINDS_FROM_B`` realisations (a first compilation per combination of
    kinds would cost a one-realisation run far more than it saves); ``"compiled"`` forces it."""
    small = _machine_system(mixed, B=1)
    assert not compiled.auto_prefers(small)
    assert not TrapezoidIntegrator(small, IntegratorOptions()).compiled
    assert TrapezoidIntegrator(small, IntegratorOptions(backend="compiled")).compiled
    big = _machine_system(mixed, B=compiled.AUTO_OTHER_KINDS_FROM_B)
    assert TrapezoidIntegrator(big, IntegratorOptions()).compiled
    gsc = build_system(case, GSCSpec(**get_gsc_preset("vsm").matrices()), B=1, pf=pf)
    assert TrapezoidIntegrator(gsc, IntegratorOptions()).compiled
