"""A single grid-following converter on an infinite bus (simcore.models.infinite_bus): the
bus voltage and angle are fixed, so the REGC_A current lags and the PLL follow their analytic
responses (a step of the P or Q reference; a PLL angle offset)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from simcore.build_gfl import add_gfl_converters
from simcore.cases import case_from_dict
from simcore.dae import Layout, NetworkModel
from simcore.integrate import IntegratorOptions, TrapezoidIntegrator
from simcore.models.gfl_params import GFLParams
from simcore.models.infinite_bus import InfiniteBusModel
from simcore.network import build_network
from simcore.powerflow import solve_power_flow
from simcore.system import DynamicSystem
from simcore.trajectory import TrajectoryRecorder

P0, Q0, V0 = 0.5, 0.1, 1.02  # pu on the converter's 100 MVA (the system base)


def _case():
    """One bus: the infinite source and the converter's generator (0.5 pu, 0.1 pu) on it."""
    return case_from_dict({
        "name": "gfl_ib", "base_mva": 100.0, "f_hz": 60.0,
        "buses": [{"number": 1, "kind": "slack", "base_kv": 20.0, "vm": V0, "va_deg": 10.0}],
        "loads": [], "shunts": [], "branches": [],
        "generators": [{"bus": 1, "p": 0.0, "v_set": V0, "mbase": 100.0},
                       {"bus": 1, "p": P0, "q": Q0, "v_set": V0, "mbase": 100.0}],
    })


def _system(params: GFLParams) -> DynamicSystem:
    case = _case()
    pf = solve_power_flow(case)
    layout = Layout(n_bus=1, bus_numbers=[1])
    network = NetworkModel(build_network(case), layout)
    s_gen = np.array([0.0, P0 + 1j * Q0])
    models, xs = add_gfl_converters(layout, case, [(1, case.generators[1])], s_gen, pf, 1,
                                    params)
    ib = InfiniteBusModel(layout, [0], ["inf_1"], 1)
    y_ib = ib.init(pf.v, pf.theta, np.array([-(P0 + 1j * Q0)]))  # absorbs the converter's power
    y0 = np.concatenate([pf.theta, pf.v, y_ib.reshape(-1)])
    return DynamicSystem(case=case, layout=layout, network=network, models=[*models, ib], B=1,
                         x0=xs[0][None, :], y0=y0[None, :],
                         branch_status=np.zeros(0, dtype=bool))


@dataclass(frozen=True)
class ReferenceStep:
    """Adds ``dp`` to the converter's P reference and ``dq`` to its Q reference (pu MBASE)."""

    time: float
    dp: float = 0.0
    dq: float = 0.0

    def apply(self, system: DynamicSystem) -> None:
        sp = system.model("gfl").setpoints
        sp["p_ref"] = sp["p_ref"] + self.dp
        sp["q_ref"] = sp["q_ref"] + self.dq


def _run(system, t_end, dt, events=(), z0=None):
    n = system.layout.n
    names = system.layout.state_names + system.layout.algeb_names
    rec = TrajectoryRecorder(np.arange(n), names, system.angle_vector())
    res = TrapezoidIntegrator(system, IntegratorOptions(t_end=t_end, dt=dt)).run(
        events=list(events), observers=[rec], z0=z0)
    assert not res.failed[0], res.reason
    return rec.result()


def test_the_operating_point_is_an_equilibrium():
    system = _system(GFLParams())
    f, g = system.residual(system.x0, system.y0, np.arange(1))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-13
    tr = _run(system, 0.5, 0.01)
    assert np.abs(tr.column("gfl_1.ip")[0] - P0 / V0).max() < 1e-12


@pytest.mark.parametrize("tg", [0.02, 0.1])
def test_current_lags_follow_tg(tg):
    """A step of the P reference (``Tpord = 0``: the command steps) and of the Q reference
    (``Tiq = 0``): ``ip`` and ``iq`` follow ``1 - exp(-t/Tg)`` of their steps to 1e-4."""
    params = GFLParams(tg=tg, tpord=0.0, tiq=0.0)
    system = _system(params)
    dp, dq, t1 = 0.1, -0.05, 0.2  # ramps 0.1/V0/tg < Rrpwr: no rate limit
    tr = _run(system, t1 + 6 * tg, tg / 50, [ReferenceStep(t1, dp, dq)])
    after = tr.t > t1 + 1e-12
    tau = tr.t[after] - t1
    ip = tr.column("gfl_1.ip")[0][after]
    iq = tr.column("gfl_1.iq")[0][after]
    np.testing.assert_allclose(ip, (P0 + dp * (1 - np.exp(-tau / tg))) / V0, rtol=0, atol=1e-4 * dp)
    np.testing.assert_allclose(iq, (Q0 + dq * (1 - np.exp(-tau / tg))) / V0, rtol=0,
                               atol=1e-4 * abs(dq))
    # a 20 % slower lag is far outside that band
    assert np.abs(ip - (P0 + dp * (1 - np.exp(-tau / (1.2 * tg)))) / V0).max() > 50e-4 * dp


def test_active_current_rate_limit():
    """A large step: ``ip`` rises at ``Rrpwr`` while the lag would ask for more."""
    params = GFLParams(tpord=0.0, rrpwr=2.0, i_max=2.0, p_max=2.0)
    system = _system(params)
    tr = _run(system, 0.4, 0.001, [ReferenceStep(0.1, dp=0.5)])
    ip = tr.column("gfl_1.ip")[0]
    win = (tr.t > 0.12) & (tr.t < 0.2)
    slope = np.diff(ip[win]) / np.diff(tr.t[win])
    np.testing.assert_allclose(slope, 2.0, rtol=1e-6)


def test_pll_settles_as_a_second_order_system():
    """The PLL angle offset ``e = theta - th`` from 1e-3 rad follows
    ``e'' + Kp v e' + Ki v e = 0`` with ``e'(0) = -Kp v e(0)``, to 1e-3 of the offset."""
    params = GFLParams(pll=True, kp_pll=30.0, ki_pll=900.0)
    system = _system(params)
    gfl = system.model("gfl")
    e0 = 1e-3
    z0 = np.concatenate([system.x0, system.y0], axis=1)
    z0[0, gfl.col("th")] -= e0
    ib = system.model("infinite_bus")
    nx = system.layout.nx
    s = gfl.injection(z0[:, :nx], z0[:, nx:])
    z0[0, nx + ib.y_idx[0]] = [-s.real[0, 0], -s.imag[0, 0]]  # consistent start
    tr = _run(system, 0.4, 2e-4, z0=z0)
    e = tr.column("theta_1")[0] - tr.column("gfl_1.th")[0]
    wn = np.sqrt(params.ki_pll * V0)
    zeta = params.kp_pll * V0 / (2 * wn)
    sigma, wd = zeta * wn, wn * np.sqrt(1 - zeta**2)
    t = tr.t
    exact = e0 * np.exp(-sigma * t) * (np.cos(wd * t) - sigma / wd * np.sin(wd * t))
    np.testing.assert_allclose(e, exact, rtol=0, atol=1e-3 * e0)
    assert abs(e[-1]) < 1e-2 * e0  # settled
    # the frequency estimate w returns to zero, and the power to its set point
    assert abs(tr.column("gfl_1.w")[0][-1]) < 1e-2 * params.ki_pll * e0 / wn
