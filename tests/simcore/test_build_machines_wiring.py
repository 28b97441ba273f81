"""simcore.build_machines: every control is wired to its own machine's variables by name
(the exciter to ``vf``, the governor to ``pm`` and ``omega``, the PSS to ``omega`` and its
exciter's ``vref``), checked through the layout's variable names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simcore.build import build_system
from simcore.build_machines import MachineSpec, machine_models
from simcore.cases import load_case

DATA = Path(__file__).resolve().parents[1] / "data"


def _owner(name: str) -> str:
    """``"gen_2.vf"`` -> ``"2"``, ``"exc_2.vref"`` -> ``"2"``."""
    return name.split(".", 1)[0].split("_", 1)[1]


@pytest.mark.parametrize(("case_args", "spec"), [
    (("wscc9",), MachineSpec("sixth", exciter="dc1", governor="tg1", pss="pss2", damping=1.0)),
    (("wscc9",), MachineSpec("two-axis", controls="paper")),
    ((DATA / "wscc9_v33.raw", DATA / "wscc9.dyr"),
     MachineSpec(model="from-data", controls="from-data")),
], ids=["sixth-all", "two-axis-paper", "dyr-from-data"])
def test_controls_read_their_own_machines_variables(case_args, spec):
    system = build_system(load_case(*case_args), None, machines=spec)
    layout = system.layout
    ys, xs = layout.algeb_names, layout.state_names
    machines = machine_models(system)
    assert machines
    for m in machines:
        for a in ("id", "iq", "pm", "vf"):
            assert [ys[i].rsplit(".", 1)[1] for i in m.y_pos(a)] == [a] * m.n
            np.testing.assert_array_equal(m.algeb_col(a), layout.nx + m.y_pos(a))
    exc, gov, pss = (system.model(n) if any(x.name == n for x in system.models) else None
                     for n in ("exciter_dc1", "governor_tg1", "pss2"))
    assert exc is not None and gov is not None
    assert all(ys[i].endswith(".vf") for i in exc.vf_y)
    assert [_owner(ys[i]) for i in exc.vf_y] == [_owner(lab) for lab in exc.labels]
    assert all(ys[i].endswith(".pm") for i in gov.pm_y)
    assert all(xs[i].endswith(".omega") for i in gov.omega_cols)
    assert [_owner(ys[i]) for i in gov.pm_y] == [_owner(xs[i]) for i in gov.omega_cols] == [
        _owner(lab) for lab in gov.labels]
    if pss is not None:
        assert all(ys[i].endswith(".vref") and ys[i].startswith("exc_") for i in pss.vref_y)
        assert [_owner(ys[i]) for i in pss.vref_y] == [_owner(xs[i]) for i in pss.omega_cols]
