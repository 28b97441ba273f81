"""The paper's control set of a synchronous machine: IEEE DC1 (simplified) exciter, PSS2 and
TG1 governor on every unit, typical parameters scaled by the unit's rating.

The paper (Sec. IV, Irish system) names the models but gives no values; these are the values
of simcore's WSCC 9-bus data, which docs/models.md tabulates with their sources ("The paper's
control set"):

- DC1: Sauer-Pai, *Power System Dynamics and Stability*, Example 7.1 (the WSCC 9-bus
  exciters; ``Ka = 20, Ta = 0.2 s, Kf = 0.063, Ke = 1, Te = 0.314 s``, ``Efd`` saturation
  ``0.0039 exp(1.555 Efd)``, ``vr`` in ``[-5, 5]`` pu), except the rate-feedback time
  constant ``Tf = 1 s`` (the example's 0.35 s leaves the exciter-field mode of large
  machines with ``xd`` near 2 pu unstable: ACTIVSg2000, 0.32 Hz, +0.08 1/s, -0.18 1/s
  with 1 s; 1 s is the ``TF1`` of all twelve ESDC1A records of ACTIVSg2000);
- PSS2: ``Kw = 5, Tw = 10 s`` (typical), lead-lags ``0.5 / 0.02 s`` twice (a coarse search
  for the best minimum damping of the WSCC 9 two-axis + DC1 case), output within ``+-0.1``;
- TG1: typical values (droop ``R = 0.05``, ``Ts = 0.1 s``, ``Tc = 0.45 s``, ``T3 = 0``,
  ``T4 = 12 s``, ``T5 = 50 s``), mechanical power within ``[0, 1.1]`` pu of the unit's rating
  (of its power-flow output where that is larger: ACTIVSg2000 has 16 units above 1.1 MBASE).

The same rule for the exciter ceiling: a unit whose field voltage at the operating point needs
an amplifier output ``vr_0 = (Ke + Ae exp(Be vf_0)) vf_0`` above ``vr_max / 1.1`` gets
``vr_max = 1.1 vr_0`` (and ``vr_min = -vr_max``), so that the operating point is an
equilibrium with the same 10 % headroom as the governor: on ACTIVSg2000 the four GENSAL hydro
units producing 2.5 times their MBASE (buses 3105, 6083, 6266, 6268) need ``vf_0`` of 3.2 to
3.8 pu, i.e. ``vr_0`` of 5.5 to 9.3 pu (docs/models.md, "The paper's control set").

Scaled by rating: every value is per unit on the unit's own rating ``S_r`` (the generator's
``MBASE``, MVA); a machine record on another base ``S_n`` (the built-in WSCC data are on
100 MVA) gets ``R S_n / S_r`` and the power limits times ``S_r / S_n``, so a unit's governor
answers ``S_r / R`` MW per pu speed and its power is limited to ``1.1 S_r`` MW whatever the
base of its record. The exciter and the PSS act on voltages (pu of the bus's nominal): their
values do not depend on the rating.
"""

from __future__ import annotations

import math
from dataclasses import replace

from simcore.machines_data import ExciterDC1Data, GovernorTG1Data, MachineData, PSS2Data

PAPER_EXCITER = ExciterDC1Data(bus=0, Ka=20.0, Ta=0.2, Kf=0.063, Tf=1.0, Ke=1.0, Te=0.314,
                               Tr=0.0, vr_min=-5.0, vr_max=5.0, Ae=0.0039, Be=1.555)
PAPER_PSS = PSS2Data(bus=0, Kw=5.0, Tw=10.0, T1=0.5, T2=0.02, T3=0.5, T4=0.02, vs_min=-0.1,
                     vs_max=0.1)
PAPER_GOVERNOR = GovernorTG1Data(bus=0, R=0.05, Ts=0.1, Tc=0.45, T3=0.0, T4=12.0, T5=50.0,
                                 t_min=0.0, t_max=1.1)  # R, limits pu on the unit's rating


EXCITER_HEADROOM = 1.1  # vr_max / vr_0 at least (the governor's 1.1 of the output)


def paper_exciter(machine: MachineData, vf_0: float | None = None) -> ExciterDC1Data:
    """The paper's DC1 for ``machine`` (same bus and ``gen_index``). With the machine's field
    voltage ``vf_0`` (pu) at the operating point, the ceiling is raised to ``1.1 vr_0`` where
    the paper's ``vr_max`` leaves less than that headroom (``vr_min = -vr_max`` then)."""
    e = replace(PAPER_EXCITER, bus=machine.bus, gen_index=machine.gen_index)
    if vf_0 is None:
        return e
    if not math.isfinite(vf_0):
        raise ValueError(f"vf_0: must be finite, got {vf_0}")
    vr_0 = (e.Ke + e.Ae * math.exp(e.Be * vf_0)) * vf_0
    ceiling = EXCITER_HEADROOM * abs(vr_0)
    if ceiling <= e.vr_max:
        return e
    return replace(e, vr_max=ceiling, vr_min=-ceiling)


def paper_pss(machine: MachineData) -> PSS2Data:
    """The paper's PSS2 for ``machine``."""
    return replace(PAPER_PSS, bus=machine.bus, gen_index=machine.gen_index)


def paper_governor(machine: MachineData, rating_mva: float,
                   output_mw: float = 0.0) -> GovernorTG1Data:
    """The paper's TG1 for ``machine`` rated ``rating_mva``, on the base of its record
    (``machine.s_n_mva``): droop ``R S_n / S_r``, limits times ``S_r / S_n``. A unit whose
    power-flow output ``output_mw`` exceeds its rating (data where ``P > MBASE``) gets its upper
    limit on that output instead (``1.1 P``), so that its operating point is an equilibrium."""
    if not rating_mva > 0:
        raise ValueError(f"rating_mva: must be > 0, got {rating_mva}")
    ratio = rating_mva / machine.s_n_mva
    g = PAPER_GOVERNOR
    t_max = g.t_max * max(rating_mva, output_mw) / machine.s_n_mva
    return replace(g, bus=machine.bus, gen_index=machine.gen_index, R=g.R / ratio,
                   t_min=g.t_min * ratio, t_max=t_max)


__all__ = ["EXCITER_HEADROOM", "PAPER_EXCITER", "PAPER_GOVERNOR", "PAPER_PSS", "paper_exciter",
           "paper_governor", "paper_pss"]
