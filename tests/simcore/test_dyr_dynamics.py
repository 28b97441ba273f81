"""DYR records -> simcore's typed machine data, and systems built from them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from simcore.build import build_system
from simcore.build_machines import MachineSpec, machine_models
from simcore.cases import load_case
from simcore.dyr_dynamics import dynamic_data_from_case
from simcore.machines_data import DynamicDataError
from tests.helpers import assert_jacobian_matches_fd, perturbed_state

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def dyr_case():
    return load_case(DATA / "wscc9_v33.raw", dyr=DATA / "wscc9.dyr")


def test_mapping(dyr_case):
    d = dynamic_data_from_case(dyr_case)
    kinds = [(m.bus, m.kind) for m in d.machines]
    assert kinds == [(1, "classical"), (2, "sixth"), (3, "sixth")]
    m1, m2, m3 = d.machines
    assert (m1.H, m1.x1d, m1.s_n_mva) == (9.5515, 0.0608, 247.5)  # x'd from ZSORCE
    assert (m2.t1d0, m2.x2d, m2.x2q, m2.x1q) == (6.0, 0.2, 0.2, 0.37805)
    assert m3.x1q == m3.xq  # GENSAL: no q-axis transient circuit
    # DC1 saturation through (2.8, 0.30338) and (3.73, 1.28836): 0.0039 exp(1.555 Efd)
    exc = d.exciters[0]
    assert exc.Ae == pytest.approx(0.0039, rel=1e-3) and exc.Be == pytest.approx(1.555, rel=1e-3)
    assert (exc.Ka, exc.Ta, exc.Tf, exc.vr_max) == (20.0, 0.2, 0.35, 5.0)
    gov = d.governors[0]
    assert (gov.R, gov.Ts, gov.T3, gov.Tc, gov.t_max) == (0.05, 0.5, 3.0, 10.0, 1.0)
    assert gov.T4 == gov.T5  # the second lead-lag is neutral
    pss = d.pss[0]
    assert (pss.bus, pss.Kw, pss.Tw, pss.T1, pss.T2, pss.vs_max) == (3, 5.0, 10.0, 0.3, 0.03,
                                                                     0.1)
    assert any("GENROU" in n and "sixth-order" in n for n in d.notes)
    assert any("GENSAL" in n and "x'q = xq" in n for n in d.notes)


def test_system_from_dyr_is_an_equilibrium(dyr_case):
    spec = MachineSpec("from-data", exciter="from-data", governor="from-data", pss="from-data",
                       damping=1.0)
    system = build_system(dyr_case, None, B=2, machines=spec)
    assert [m.name for m in machine_models(system)] == ["classical", "sixth_order"]
    assert system.model("exciter_dc1").labels == ["exc_2"]  # none on the classical machine
    assert system.model("governor_tg1").labels == ["gov_1"]
    assert not system.has_model("pss2")  # the stabiliser at bus 3 has no exciter to act on
    f, g = system.residual(system.x0, system.y0, np.arange(2))
    assert max(np.abs(f).max(), np.abs(g).max()) < 1e-12
    x, y = perturbed_state(system, np.random.default_rng(1), scale=0.02)
    assert_jacobian_matches_fd(system, x, y, np.arange(2))


def test_gencls_needs_the_source_reactance(dyr_case):
    gens = tuple(dataclasses.replace(g, x_source=0.0) for g in dyr_case.generators)
    case = dataclasses.replace(dyr_case, generators=gens)
    with pytest.raises(DynamicDataError, match="line 3: GENCLS at bus 1: GENCLS needs"):
        dynamic_data_from_case(case)
