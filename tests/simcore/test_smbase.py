"""The synchronous base of a large grid (issue 12): the paper's control set on units that run
far above their rating, and the voltage control of a mixed fleet's renewables. The
ACTIVSg2000 figures are in ``validation/activsg2000_smbase.py``; these are the small cases
that catch a regression of either fix."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from campaigns.presets import get_preset
from simcore.build import GSCSpec, build_system
from simcore.build_machines import MachineSpec
from simcore.cases import load_case
from simcore.controls_paper import EXCITER_HEADROOM, PAPER_EXCITER, paper_exciter
from simcore.events import LoadStep
from simcore.fleet import FleetSpec
from simcore.integrate import IntegratorOptions
from simcore.machines_data import MachineData, builtin_dynamic_data
from simcore.models.gfl_params import FLEET_PARAMS
from simcore.run import Scenario, simulate
from simcore.smallsignal import active_limits


@pytest.fixture(scope="module")
def wscc9():
    return load_case("wscc9")


@pytest.fixture(scope="module")
def gsc():
    m = get_preset("vsm").matrices()
    return GSCSpec(m["M"], m["D"], m["K"])


def _vr0(vf0: float) -> float:
    e = PAPER_EXCITER
    return (e.Ke + e.Ae * np.exp(e.Be * vf0)) * vf0


def test_paper_exciter_ceiling_keeps_headroom_over_the_operating_point():
    rec = MachineData(bus=7, s_n_mva=100.0, H=3.0)
    assert paper_exciter(rec) == paper_exciter(rec, 1.8) == dataclasses.replace(
        PAPER_EXCITER, bus=7)  # WSCC 9 field voltages: the paper's [-5, 5]
    high = paper_exciter(rec, 3.8)  # ACTIVSg2000 bus 6268: 2.5 times its MBASE
    assert _vr0(3.8) > PAPER_EXCITER.vr_max
    assert high.vr_max == pytest.approx(EXCITER_HEADROOM * _vr0(3.8))
    assert high.vr_min == -high.vr_max and high.Ka == PAPER_EXCITER.Ka
    with pytest.raises(ValueError, match="vf_0: must be finite"):
        paper_exciter(rec, float("nan"))
    # the rate feedback of ACTIVSg2000's own ESDC1A records, not the WSCC 9 exciters' 0.35 s
    # (with 0.35 s its synchronous base has a 0.32 Hz exciter-field mode at +0.08 1/s)
    assert PAPER_EXCITER.Tf == 1.0 and PAPER_EXCITER.Kf == 0.063


def test_overloaded_unit_starts_at_equilibrium_with_its_exciter_off_the_ceiling(wscc9, gsc):
    """A unit producing 2.5 times its rating (ACTIVSg2000 has 16 such hydro units) needs a
    field voltage whose DC1 output is above the paper's vr_max: the operating point is an
    equilibrium only with the raised ceiling (before the fix the exciter started on its
    limit, ``exc_3.vr_max`` active, and ``vr`` was pulled back at t = 0)."""
    data = builtin_dynamic_data("wscc9")
    p3 = wscc9.generators[2].p * wscc9.base_mva  # 85 MW on a 34 MVA record: 2.5 pu
    machines = tuple(dataclasses.replace(m, s_n_mva=34.0) if m.bus == 3 else m
                     for m in data.machines)
    spec = MachineSpec(model="sixth", controls="paper",
                       data=dataclasses.replace(data, machines=machines))
    system = build_system(wscc9, gsc, fleet=FleetSpec("none"), machines=spec)
    exc = system.model("exciter_dc1")
    k = [lab.endswith("_3") for lab in exc.labels].index(True)
    assert p3 / 34.0 > 2.4 and exc.p["vr_max"][0, k] > PAPER_EXCITER.vr_max
    assert np.allclose(np.delete(exc.p["vr_max"][0], k), PAPER_EXCITER.vr_max)
    z = np.concatenate([system.x0, system.y0], axis=1)
    assert active_limits(system, z) == [[]]
    f, g = system.residual(system.x0, system.y0, np.arange(1))
    assert np.abs(f).max() < 1e-9 and np.abs(g).max() < 1e-9


def test_fleet_renewables_hold_their_voltage(wscc9, gsc):
    """``--renewables gfl`` in a fleet: the plants control their bus voltage (FLEET_PARAMS,
    not constant Q): after a load step next to the plant (+0.5 + j0.3 pu at bus 8) the
    converter raises its reactive current and its voltage recovers towards the set-point
    (with constant Q this step collapses the voltage: the run diverges), and the start has no
    zero mode of the voltage integrator."""
    assert FLEET_PARAMS.q_control == "v" and FLEET_PARAMS.kc > 0
    data = builtin_dynamic_data("wscc9")
    spec = MachineSpec(model="sixth", controls="paper", data=dataclasses.replace(
        data, machines=tuple(m for m in data.machines if m.bus != 3)))
    res = simulate(Scenario(case=wscc9, gsc=gsc, machines=spec,
                            fleet=FleetSpec("none", "gfl"),
                            events=(LoadStep(time=0.2, bus=8, p=0.5, q=0.3),),
                            integrator=IntegratorOptions(t_end=3.0, dt=0.01)),
                   record=["v_3", "gfl_3.iq"])
    gfl = res.system.model("gfl")
    assert gfl.params == FLEET_PARAMS
    assert -0.5 < res.small_signal.max_real[0] < 0  # no zero mode left by the integrator
    v = res.trajectory.column("v_3")[0]
    iq = res.trajectory.column("gfl_3.iq")[0]
    assert iq[-1] - iq[0] > 0.1  # pu of MBASE: the plant supports the voltage
    dip = v[0] - v.min()
    assert dip > 0.03 and v[0] - v[-1] < 0.6 * dip  # the PI brings the voltage back
    assert np.all(np.diff(iq[res.trajectory.t > 0.3]) > -1e-6)  # rising, no oscillation
