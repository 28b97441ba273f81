"""Time-domain runs of the WSCC 9-bus case with synchronous machines: equilibrium, limits in
the time domain (anti-windup, governor and PSS limits), controls doing their job."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simcore.build_machines import MachineSpec
from simcore.events import LoadStep
from simcore.integrate import IntegratorOptions
from simcore.machines_data import builtin_dynamic_data
from simcore.run import Scenario, simulate
from simcore.smallsignal import analyse

STEP = (LoadStep(1.0, 5, 0.5, 0.5),)
DATA = builtin_dynamic_data("wscc9")


def _run(case, spec, t_end=6.0, events=STEP, load_model="p"):
    return simulate(Scenario(case=case, gsc=None, machines=spec, events=events,
                             load_model=load_model,
                             integrator=IntegratorOptions(t_end=t_end)))


def _replace_all(group: str, **changes):
    return dataclasses.replace(DATA, **{group: tuple(
        dataclasses.replace(r, **changes) for r in getattr(DATA, group))})


def test_no_event_stays_at_the_operating_point(case):
    spec = MachineSpec("sixth", exciter="dc1", governor="tg1", pss="pss2", damping=1.0)
    r = _run(case, spec, t_end=2.0, events=())
    z0 = np.concatenate([r.system.x0, r.system.y0], axis=1)
    assert np.abs(r.integration.z - z0).max() < 1e-10
    assert r.gen_buses == [1, 2, 3]


@pytest.mark.parametrize("model", ["classical", "two-axis", "sixth"])
def test_load_step_run_completes(case, model):
    exciter = "none" if model == "classical" else "dc1"
    r = _run(case, MachineSpec(model, exciter=exciter, damping=2.0))
    assert not r.integration.failed[0]
    omega = r.trajectory.column("sm_2.omega")[0]
    assert omega.min() < 1.0 - 1e-3  # the machines slow down after the load increase
    # machine frequency = rotor speed: the final frequency is the inertia-weighted speed
    assert r.metrics["final_frequency"][0] == pytest.approx(omega[-1], abs=1e-3)


def test_exciter_anti_windup(case):
    """With VR_max = 2.2 the amplifier output stops on the limit (never winds up beyond it)
    and leaves it once the voltage recovers."""
    spec = MachineSpec("two-axis", exciter="dc1", damping=2.0,
                       data=_replace_all("exciters", vr_max=2.2))
    limited = _run(case, spec, t_end=10.0, load_model="z")
    free = _run(case, dataclasses.replace(spec, data=DATA), t_end=10.0, load_model="z")
    assert not limited.integration.failed[0]
    vr = limited.trajectory.column("exc_2.vr")[0]
    vr_free = free.trajectory.column("exc_2.vr")[0]
    assert vr_free.max() > 2.3  # without the limit it would go there
    assert vr.max() <= 2.2 + 1e-9
    assert np.sum(vr > 2.2 - 1e-6) > 10  # it sat on the limit for a while
    assert vr[-1] < 2.2 - 0.05  # and came off it (no windup)


def test_governor_limit_in_the_time_domain(case):
    """The governor of machine 3 (pm_0 = 0.85) may give at most 0.9: its input is clipped."""
    govs = list(DATA.governors)
    govs[2] = dataclasses.replace(govs[2], t_max=0.9)
    spec = MachineSpec("two-axis", exciter="dc1", governor="tg1", damping=1.0,
                       data=dataclasses.replace(DATA, governors=tuple(govs)))
    r = _run(case, spec, t_end=8.0)
    assert not r.integration.failed[0]
    assert r.small_signal.active_limits == [[]]
    tg1 = r.trajectory.column("gov_3.tg1")[0]
    assert tg1.max() <= 0.9 + 1e-9
    assert tg1.max() > 0.9 - 1e-3
    unlimited = _run(case, dataclasses.replace(spec, data=DATA), t_end=8.0)
    assert unlimited.trajectory.column("gov_3.tg1")[0].max() > 0.95


def test_governor_reduces_the_frequency_drop(case):
    base = MachineSpec("two-axis", exciter="dc1", damping=1.0)
    r0 = _run(case, base)
    r1 = _run(case, dataclasses.replace(base, governor="tg1"))
    drop0 = 1 - r0.trajectory.column("sm_1.omega")[0][-1]
    drop1 = 1 - r1.trajectory.column("sm_1.omega")[0][-1]
    assert drop1 < 0.75 * drop0  # after 5 s; the reheat lag (T5 = 50 s) gives the rest later


def test_pss_damps_the_electromechanical_modes(case, pf):
    """The default PSS raises the smallest damping ratio of the two-axis + DC1 case."""
    from simcore.build import build_system

    def min_zeta(spec):
        lam = analyse(build_system(case, None, pf=pf, machines=spec)).valid(0)
        lam = lam[np.abs(lam) > 1e-6]
        return np.min(-lam.real / np.abs(lam))

    base = MachineSpec("two-axis", exciter="dc1", damping=0.0)
    assert min_zeta(dataclasses.replace(base, pss="pss2")) > 1.5 * min_zeta(base)


def test_pss_output_limit_in_the_time_domain(case):
    spec = MachineSpec("two-axis", exciter="dc1", pss="pss2", damping=1.0,
                       data=_replace_all("pss", vs_max=0.01, vs_min=-0.01))
    r = _run(case, spec)
    assert not r.integration.failed[0]
    ctx_names = r.trajectory.names
    assert "pss_1.v3" in ctx_names
    # the exciter reference moves by at most the PSS limit
    vref = r.trajectory.column("exc_2.vref")[0]
    vref0 = r.system.model("exciter_dc1").setpoints["vref_0"][1]
    assert np.abs(vref - vref0).max() <= 0.01 + 1e-9
    assert np.abs(vref - vref0).max() > 0.009
