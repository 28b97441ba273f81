"""Grid-following converter (REGC_A + REEC_A, simcore.models.gfl_regca): analytic Jacobian
against central finite differences in every control mode and on the limits, equilibrium at the
power flow, parameter and initialisation errors, the builder hook."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore.build import build_system
from simcore.build_gfl import add_gfl_converters, static_to_gfl
from simcore.build_machines import MachineSpec
from simcore.models.gfl_params import GFLParams
from simcore.smallsignal import analyse
from tests.helpers import assert_jacobian_matches_fd, perturbed_state

B = 3
WIDE = dict(q_max=2.0, q_min=-2.0, p_max=2.0, i_max=2.5)  # room for the perturbed states
MODES = {
    "q": GFLParams(**WIDE),
    "pf": GFLParams(q_control="pf", **WIDE),
    "v": GFLParams(q_control="v", kvp=0.5, **WIDE),
    "v+droop": GFLParams(q_control="v", kvp=0.5, kc=0.05, **WIDE),
    "q+pll": GFLParams(pll=True, **WIDE),
    "v+pll+p-priority": GFLParams(q_control="v", pll=True, pq_priority="p", **WIDE),
    "pf+vdl": GFLParams(q_control="pf", vdl=True, **WIDE),
    "algebraic lags": GFLParams(trv=0.0, tpord=0.0, tiq=0.0, tp=0.0, tfltr=0.0, **WIDE),
}


def _system(case, pf, params, B=B, load_model="p"):
    """wscc9 with classical machines at buses 1, 2 and a GFL converter at bus 3."""
    system = build_system(case, None, B=B, pf=pf, load_model=load_model,
                          machines=MachineSpec("classical", damping=1.0), static_generators=(2,))
    return static_to_gfl(system, pf, params)


@pytest.mark.parametrize("name", sorted(MODES))
def test_initial_point_is_an_equilibrium(case, pf, name):
    system = _system(case, pf, MODES[name], B=2)
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert np.abs(f).max() < 1e-12
    assert np.abs(g).max() < 1e-12
    gfl = system.model("gfl")
    s = gfl.injection(system.x0, system.y0)
    np.testing.assert_allclose(s[0], [pf.gen_p[2] + 1j * pf.gen_q[2]], atol=1e-12)


@pytest.mark.parametrize("name", sorted(MODES))
@pytest.mark.parametrize("load_model", ["p", "z"])
def test_jacobian_matches_finite_differences(case, pf, name, load_model):
    system = _system(case, pf, MODES[name], load_model=load_model)
    x, y = perturbed_state(system, np.random.default_rng(len(name)), scale=0.01)
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


def _set(system, x, y, b, **values):
    """Set GFL states (by name) and the plant's bus voltage ``v`` in realisation ``b``."""
    gfl = system.model("gfl")
    for name, val in values.items():
        if name == "v":
            y[b, system.layout.n_bus + gfl.bus_pos] = val
        else:
            x[b, gfl.col(name)] = val


def test_jacobian_on_the_limits(case, pf):
    """Each realisation sits well inside another branch of the limits: a voltage dip (freeze,
    Iqinj, LVG, LVPL), a high voltage (HVG, Iolim not reached), the current limit with Q
    priority; FD matches the analytic Jacobian on every branch."""
    params = GFLParams(q_control="v", kvp=0.5, **{**WIDE, "i_max": 1.0})
    system = _system(case, pf, params)
    x, y = perturbed_state(system, np.random.default_rng(7), scale=1e-3)
    _set(system, x, y, 0, v=0.6, vt=0.62, vl=0.6, ip=0.9)  # dip; LVG and LVPL slopes
    _set(system, x, y, 1, v=1.35, vt=1.3, vl=1.3)  # over-voltage: HVG, dip (v > v_up)
    _set(system, x, y, 2, xv=1.5, pord=0.8)  # Iqcmd on -/+Iqmax, Ipmax from Imax^2 - Iq^2
    gfl = system.model("gfl")
    f, _ = system.residual(x, y, np.arange(B))
    assert f[0, gfl.col("pord")[0]] == 0.0 and f[0, gfl.col("xv")[0]] == 0.0  # frozen
    assert_jacobian_matches_fd(system, x, y, np.arange(B))
    limits = analyse(system, np.concatenate([x, y], axis=1)).active_limits
    assert "gfl_3.v_dip" in limits[0] and "gfl_3.lvg" in limits[0]
    assert "gfl_3.volim" in limits[1]


@pytest.mark.parametrize("limits", [True, False])
@pytest.mark.parametrize("priority", ["q", "p"])
@pytest.mark.parametrize("pll", [False, True])
@pytest.mark.parametrize("q_control", ["q", "pf", "v"])
def test_jacobian_on_every_branch(case, pf, q_control, pll, priority, limits):
    """Every reactive mode, PLL on and off, Q and P priority, limits active and not (then no
    branch acts): FD matches the analytic Jacobian in a dip (freeze, Iqinj, LVG, LVPL), at a
    high voltage (HVG) and on the current limit; the dip freezes the REEC_A lags."""
    params = GFLParams(q_control=q_control, pll=pll, pq_priority=priority, kvp=0.5,
                       **{**WIDE, "i_max": 1.0})
    system = _system(case, pf, params, B=4)
    gfl = system.model("gfl")
    gfl.limits_active = limits
    x, y = perturbed_state(system, np.random.default_rng(9), scale=1e-3)
    _set(system, x, y, 0, v=0.6, vt=0.62, vl=0.6, ip=0.9)  # dip; LVG and LVPL slopes
    _set(system, x, y, 1, v=1.35, vt=1.3, vl=1.3)  # over-voltage: HVG, dip (v > v_up)
    _set(system, x, y, 2, xv=1.5, s4=1.5, pord=0.8)  # Iqcmd on +Iqmax
    _set(system, x, y, 3, xv=-1.5, s4=-1.5, pord=0.3)  # Iqcmd on -Iqmax
    f, _ = system.residual(x, y, np.arange(4))
    frozen = f[0, gfl.col("pord")[0]] == 0.0 and f[0, gfl.col("s4")[0]] == 0.0
    assert frozen == limits
    assert_jacobian_matches_fd(system, x, y, np.arange(4))


@pytest.mark.parametrize("priority", ["q", "p"])
def test_jacobian_on_the_vdl_limits(case, pf, priority):
    """The voltage-dependent current limits bind on a sloped segment (filtered voltage 0.6 pu,
    the terminal voltage normal): Q priority limits Iqcmd by VDL1, P priority Ipcmd by VDL2
    (unit 3 of wscc9: 0.647 pu active current on its 128 MVA)."""
    table = dict(vq_points=(0.2, 0.4, 0.8, 1.0), iq_points=(0.2, 0.5, 0.9, 1.2),
                 vp_points=(0.2, 0.4, 0.8, 1.0), ip_points=(0.2, 0.5, 0.9, 1.2))
    params = GFLParams(vdl=True, pq_priority=priority, **table, **WIDE)
    system = _system(case, pf, params)
    x, y = perturbed_state(system, np.random.default_rng(8), scale=1e-3)
    for b in range(B):
        _set(system, x, y, b, vt=0.42 + 0.05 * b, s4=0.9)  # limits 0.52 .. 0.62 pu
    gfl = system.model("gfl")
    f, _ = system.residual(x, y, np.arange(B))
    vt = x[:, gfl.col("vt")[0]]
    lim = 0.5 + (vt - 0.4) * 1.0  # the tables' slope on [0.4, 0.8]
    target = x[:, gfl.col("iq" if priority == "q" else "ip")[0]] + f[:, gfl.col(
        "iq" if priority == "q" else "ip")[0]]
    np.testing.assert_allclose(target, lim, rtol=1e-12)  # the command sits on the limit
    assert_jacobian_matches_fd(system, x, y, np.arange(B))


def test_linearisation_ignores_the_limits(case, pf):
    """At the operating point no limit binds: the eigenvalues with and without the limits
    (limits_active) are the same, and the GFL adds its 8 states."""
    system = _system(case, pf, MODES["q"], B=1)
    ss = analyse(system)
    assert ss.active_limits == [[]]
    gfl = system.model("gfl")
    gfl.limits_active = False
    ss_free = analyse(system)
    np.testing.assert_allclose(np.sort_complex(ss.valid(0)), np.sort_complex(ss_free.valid(0)),
                               rtol=1e-9, atol=1e-9)
    assert np.all(ss.valid(0).real < 0)


def test_scaled_to_the_rating(case, pf):
    """The converter's currents are per unit of its MBASE: a 200 MVA unit has half the current
    of the 100 MVA one for the same power."""
    gens = list(case.generators)

    def rated(mva):
        return dataclasses.replace(case, generators=(*gens[:2], dataclasses.replace(
            gens[2], mbase=mva)))

    s100 = _system(rated(100.0), pf, MODES["q"], B=1)
    s200 = _system(rated(200.0), pf, MODES["q"], B=1)
    i100 = s100.model("gfl").currents(s100.x0)["ip"]
    i200 = s200.model("gfl").currents(s200.x0)["ip"]
    np.testing.assert_allclose(i200, 0.5 * i100)
    f, g = s200.residual(s200.x0, s200.y0, np.arange(1))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12


def test_initialisation_names_the_violated_limit(case, pf):
    """wscc9's unit 3 (0.66 pu P, -0.085 pu Q on its 128 MVA) against tight limits."""
    for params, field in ((GFLParams(p_max=0.5), "p_max"),
                          (GFLParams(q_min=-0.05, p_max=2.0), "q_min"),
                          (GFLParams(i_max=0.5, p_max=2.0, q_min=-2.0), "i_max"),
                          (GFLParams(v_up=1.01, p_max=2.0, q_min=-2.0), "v_dip")):
        with pytest.raises(ValueError, match=rf"^{field}: converter gfl_3"):
            _system(case, pf, params, B=1)


@pytest.mark.parametrize(("kw", "field"), [
    ({"q_control": "x"}, "q_control"), ({"pq_priority": "both"}, "pq_priority"),
    ({"tg": 0.0}, "tg"), ({"trv": -1.0}, "trv"), ({"zerox": 0.95}, "zerox"),
    ({"dbd1": 0.01}, "dbd1"), ({"iolim": 0.5}, "iolim"), ({"i_max": float("nan")}, "i_max"),
    ({"pll": 1}, "pll"), ({"vq_points": (0.5, 0.4, 0.8, 1.0)}, "vq_points"),
    ({"iq_points": (1.0, 2.0)}, "iq_points"), ({"kp_pll": -1.0}, "kp_pll"),
])
def test_params_errors_name_the_field(kw, field):
    with pytest.raises(ValueError, match=rf"^{field}:"):
        GFLParams(**kw)


def test_params_from_dict():
    assert GFLParams.from_dict({"tg": 0.05, "vq_points": [0.1, 0.5]
                                , "iq_points": [1.0, 2.0]}).vq_points == (0.1, 0.5)
    with pytest.raises(ValueError, match=r"^tq: not a GFL parameter"):
        GFLParams.from_dict({"tq": 1.0})


def test_add_gfl_converters_hook(case, pf):
    """The builder hook on its own: one model, states laid out after the existing ones, labels
    per bus, positions in case.generators; an empty list adds nothing."""
    from simcore.dae import Layout

    layout = Layout(n_bus=case.n_bus, bus_numbers=case.bus_numbers)
    layout.add_states(["other.a"])
    gens = [(1, case.generators[1]), (2, case.generators[2])]
    s_gen = pf.gen_p + 1j * pf.gen_q
    models, xs = add_gfl_converters(layout, case, gens, s_gen, pf, 2, GFLParams(**WIDE))
    (m,) = models
    assert m.labels == ["gfl_2", "gfl_3"] and list(m.gen_positions) == [1, 2]
    assert layout.state_names[1] == "gfl_2.vt" and layout.nx == 1 + 2 * 8
    assert xs[0].shape == (16,)
    assert add_gfl_converters(layout, case, [], s_gen, pf, 2) == ([], [])
    with pytest.raises(TypeError, match=r"^params:"):
        add_gfl_converters(layout, case, gens, s_gen, pf, 2, {"tg": 0.1})


def test_with_gsc_converters(case, pf):
    """GSC converters at buses 1, 2 and a GFL converter at bus 3: equilibrium, FD Jacobian;
    the compiled kernel has both kinds (and machines: the wscc9 system of :func:`_system`)."""
    from simcore import compiled
    from tests.helpers import random_gsc_spec

    rng = np.random.default_rng(11)
    system = build_system(case, random_gsc_spec(rng, 2, n=2), B=2, pf=pf,
                          static_generators=(2,))
    system = static_to_gfl(system, pf, MODES["v"])
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12
    x, y = perturbed_state(system, rng, scale=0.01)
    assert_jacobian_matches_fd(system, x, y, np.arange(2))
    assert compiled.supports(system)
    assert compiled.supports(_system(case, pf, MODES["q"], B=1))


def test_activsg2000_renewables_initialise():
    """ACTIVSg2000's generators without a machine record (its wind and solar plants) start
    inside every limit of the default parameters."""
    from simcore.build_machines import resolve_data
    from simcore.cases import load_case
    from simcore.dae import Layout
    from simcore.powerflow import solve_power_flow

    big = load_case("activsg2000")
    big_pf = solve_power_flow(big)
    data = resolve_data(big, MachineSpec("from-data"))
    gens = [(k, g) for k, g in enumerate(big.generators)
            if data.find("machines", g.bus, 1 + sum(o.bus == g.bus
                                                    for o in big.generators[:k])) is None]
    assert len(gens) == 98
    layout = Layout(n_bus=big.n_bus, bus_numbers=big.bus_numbers)
    (m,), (x0,) = add_gfl_converters(layout, big, gens, big_pf.gen_p + 1j * big_pf.gen_q,
                                     big_pf, 1)
    ip = x0.reshape(m.n, -1)[:, m.STATES.index("ip")]
    assert m.n == 98 and np.all(ip > 0) and np.all(ip <= GFLParams().i_max)


def test_pll_angle_in_the_zero_mode(case, pf):
    """Without an infinite bus a uniform shift of every angle, the PLL's included, is an
    equilibrium: the structural zero mode is removed and every other mode is stable; the
    sparse eigenvalue path finds the same rightmost mode."""
    system = _system(case, pf, MODES["q+pll"], B=1)
    vec = system.angle_vector()
    assert vec[system.model("gfl").col("th")].tolist() == [1.0]
    x = system.x0 + 0.3 * vec[: system.layout.nx]
    y = system.y0 + 0.3 * vec[system.layout.nx :]
    f, g = system.residual(x, y, np.arange(1))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12
    ss = analyse(system, method="dense")
    assert ss.zero_mode_removed[0]
    lam = ss.valid(0)
    assert np.all(lam.real < 0)
    sp = analyse(system, method="sparse", vectors=False)
    right = lam[np.argmax(lam.real)]
    got = sp.valid(0)
    assert np.min(np.abs(got - right)) < 1e-6 * max(1.0, abs(right))


def test_trip_removes_the_injection(case, pf):
    """``GeneratorTrip`` finds the converter by its generator position and zeroes its output;
    the machines take up the loss and the run goes on."""
    from simcore.events import GeneratorTrip
    from simcore.integrate import IntegratorOptions, TrapezoidIntegrator

    system = _system(case, pf, MODES["q"], B=2)
    res = TrapezoidIntegrator(system, IntegratorOptions(t_end=0.5, dt=0.01)).run(
        events=[GeneratorTrip(0.1, 3)])
    assert not res.failed.any()
    gfl = system.model("gfl")
    nx = system.layout.nx
    np.testing.assert_array_equal(gfl.injection(res.z[:, :nx], res.z[:, nx:]), 0.0)
    assert gfl.status.tolist() == [[0.0], [0.0]]


def test_voltage_control_droop_in_steady_state(case, pf):
    """Local voltage control with droop ``Kc``: after a load step the PI integrates
    ``v_ref - vt - Kc (Q - Q0)`` to zero, so the plant's Q change is the voltage deviation over
    ``Kc``; without droop the voltage returns to its reference."""
    from simcore.events import LoadStep
    from simcore.integrate import IntegratorOptions, TrapezoidIntegrator

    out = {}
    for kc in (0.0, 0.1):
        params = GFLParams(q_control="v", kc=kc, **WIDE)
        system = build_system(case, None, B=1, pf=pf, machines=MachineSpec(
            "classical", damping=100.0), static_generators=(2,))
        system = static_to_gfl(system, pf, params)
        res = TrapezoidIntegrator(system, IntegratorOptions(t_end=6.0, dt=0.02)).run(
            events=[LoadStep(0.5, 9, 0.3, 0.2)])
        assert not res.failed[0]
        gfl = system.model("gfl")
        nx = system.layout.nx
        x, y = res.z[:, :nx], res.z[:, nx:]
        q = gfl.injection(x, y).imag[0, 0] / gfl.scale[0]  # pu MBASE
        dq = q - gfl.setpoints["q_ref"][0, 0]
        dv = gfl.setpoints["v_ref"][0, 0] - x[0, gfl.col("vt")[0]]
        out[kc] = (dq, dv)
    dq0, dv0 = out[0.0]  # measured: 0.156 pu, 5e-11 pu
    dq1, dv1 = out[0.1]  # measured: 0.125 pu, 0.0125 pu (on the line to 1e-11)
    assert dv1 > 1e-2 and dq0 > 0.1
    assert abs(dv0) < 1e-4 * dv1  # without droop the plant holds its voltage, giving Q
    assert abs(dv1 - 0.1 * dq1) < 1e-4 * dv1  # with droop it sits on the droop line
    assert dq1 < dq0
