"""The four scenarios of the study: which units are converters and with which ``M, D, K``.

- ``sm``: the synchronous base; every unit with a machine record stays a synchronous machine
  (the data's model, the paper's DC1 + PSS2 + TG1 controls, simcore.controls_paper);
- ``vsm``, ``vsm_coupled``, ``dvsm``: those units become GSC converters rated as the machines
  they replace (``replace = synchronous``), with the preset's matrices (``vsm``,
  ``vsm_coupled``) or the dVSM base (:mod:`campaigns.study.dvsm_base`), scaled by the matching.

The units without a machine record (wind, solar) are renewables per ``renewables`` in every
scenario, and the imports of ``--trip-import`` stay constant-power injections.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from campaigns.presets import get_preset
from campaigns.study.setup import StudyCase, StudyOptions
from simcore.build import PAPER_FLEET_MACHINES, GSCSpec
from simcore.fleet import FleetSpec
from simcore.integrate import IntegratorOptions
from simcore.run import Scenario

SM = "sm"
CONVERTER_SCENARIOS = ("vsm", "vsm_coupled", "dvsm")
SCENARIO_TEXT = {
    "sm": "synchronous base: sixth-order machines with DC1 exciter, PSS2 and TG1 governor",
    "vsm": "every synchronous machine replaced by a VSM converter (preset vsm)",
    "vsm_coupled": "VSM converters with symmetric damping couplings D12 = D21 (preset "
                   "vsm_coupled)",
    "dvsm": "dual VSM converters, base from the top configuration of a WSCC dvsm campaign",
}


@dataclass(frozen=True)
class ConverterParams:
    """``M, D, K`` ``(2, 2)`` pu on each converter's base, and the ordering (dual or not)."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    dual: bool

    def scaled(self, s_m: float = 1.0, s_d: float = 1.0, s_k: float = 1.0) -> ConverterParams:
        return ConverterParams(self.M * s_m, self.D * s_d, self.K * s_k, self.dual)

    def to_dict(self) -> dict:
        return {"M": self.M.tolist(), "D": self.D.tolist(), "K": self.K.tolist(),
                "dual": bool(self.dual)}


def preset_params(name: str) -> ConverterParams:
    p = get_preset(name)
    mats = p.matrices()
    return ConverterParams(mats["M"], mats["D"], mats["K"], p.dual)


def build_scenario(sc: StudyCase, opt: StudyOptions, name: str,
                   params: ConverterParams | None, t_end: float | None = None) -> Scenario:
    """The simcore scenario of ``name`` (``params`` unused for ``sm``), run to ``t_end``
    (default the study's)."""
    if name == SM:
        fleet, params = FleetSpec("none", opt.renewables), preset_params("vsm")  # unused
    else:
        if params is None:
            raise ValueError(f"scenario {name}: converter parameters missing")
        fleet = FleetSpec("synchronous", opt.renewables)
    gsc = GSCSpec(**_matrices(params), filter=opt.filter)
    return Scenario(
        case=sc.case, gsc=gsc, events=sc.trips, load_model=opt.load_model,
        integrator=IntegratorOptions(t_end=opt.t_end if t_end is None else t_end, dt=opt.dt),
        machines=PAPER_FLEET_MACHINES, static_generators=sc.imports, fleet=fleet,
        grid_code=opt.grid_code, monitor_buses=sc.monitor_buses,
        monitor_units=sc.named_units, participation=False)


def _matrices(p: ConverterParams) -> dict:
    return {"M": p.M, "D": p.D, "K": p.K, "dual": p.dual}
