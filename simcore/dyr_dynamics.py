"""PSS/E DYR records (``case.dynamics``, :mod:`simcore.cases.psse_dyr`) -> simcore's typed
dynamic data (:mod:`simcore.machines_data`).

Mapping (parameters stay pu on the generator's ``MBASE``; every approximation is a note):

- GENCLS -> classical (``H``, ``D``; ``x'd`` = the generator's ``ZSORCE`` reactance).
- GENROU -> sixth order (``x''q = x''d``); saturation ``S(1.0), S(1.2)`` refitted to
  ``S(e'q) = sat_a exp(sat_b e'q)`` through ``e S_psse(e)`` at ``e = 1.0, 1.2``.
- GENSAL -> sixth order with ``x'q = xq`` (no q-axis transient circuit), ``x''q = x''d``.
- ESDC1A, IEEEX1 -> DC1 (``TF1`` -> ``Tf``; saturation refitted through ``(E1, SE(E1))``,
  ``(E2, SE(E2))``; the ``TB/TC`` lead-lag is dropped).
- TGOV1 -> TG1 (``T1`` -> ``Ts``, lead-lag ``(1 + s T2)/(1 + s T3)`` -> ``T3/Tc``, second
  lead-lag neutral; the valve limits act on the input; ``Dt`` dropped).
- IEEEST with speed input (``ICS = 1``) -> PSS2 (``KS`` and washout ``T5/T6`` -> ``Kw, Tw``;
  lead-lags ``T1..T4``; ``A1..A6`` filter dropped; ``LSMAX/LSMIN`` -> ``vs_max/vs_min``).
"""

from __future__ import annotations

import math
from pathlib import Path

from simcore.case import Case
from simcore.cases.psse_dyr import DyrRecord, mapping_warning
from simcore.machines_data import (
    DynamicData,
    DynamicDataError,
    ExciterDC1Data,
    GovernorTG1Data,
    MachineData,
    PSS2Data,
)


def dynamic_data_from_case(case: Case) -> DynamicData:
    """Typed dynamic data from ``case.dynamics`` (the DYR records attached to the case)."""
    dyr = case.dynamics
    if dyr is None:
        raise DynamicDataError(f"case {case.name!r}: no DYR data attached")
    notes: list[str] = []
    groups: dict[str, list] = {"machines": [], "exciters": [], "governors": [], "pss": []}
    count: dict[int, int] = {}
    for gen in case.generators:
        count[gen.bus] = count.get(gen.bus, 0) + 1
        idx = count[gen.bus]
        recs = dyr.for_machine(gen.bus, gen.machine_id)
        if "machine" in recs:
            groups["machines"].append(_machine(recs["machine"], gen, idx, dyr.file, notes))
        if "exciter" in recs:
            groups["exciters"].append(_exciter(recs["exciter"], idx, dyr.file, notes))
        if "governor" in recs:
            groups["governors"].append(_governor(recs["governor"], idx, dyr.file, notes))
        if "stabilizer" in recs:
            pss = _pss(recs["stabilizer"], idx, dyr.file, notes)
            if pss is not None:
                groups["pss"].append(pss)
    return DynamicData(**{k: tuple(v) for k, v in groups.items()}, source=dyr.file,
                       notes=tuple(notes))


def _where(rec: DyrRecord, file: str) -> str:
    return f"{Path(file).name}: line {rec.line}: {rec.model} at bus {rec.bus}"


def _machine(rec: DyrRecord, gen, idx: int, file: str, notes: list[str]) -> MachineData:
    p = rec.view()
    base = {"bus": rec.bus, "gen_index": idx, "s_n_mva": gen.mbase, "H": p.H, "D": p.D,
            "ra": gen.r_source}
    if rec.model == "GENCLS":
        if not gen.x_source > 0:
            raise DynamicDataError(f"{_where(rec, file)}: GENCLS needs the generator's ZSORCE "
                                   "reactance (X'd) in the case, which is not given")
        return MachineData(**base, x1d=gen.x_source, kind="classical")
    sat_a, sat_b = _fit_exp(1.0, p.S10 * 1.0, 1.2, p.S12 * 1.2)
    x1q = p.Xq_p if rec.model == "GENROU" else p.Xq
    t1q0 = p.Tq0_p if rec.model == "GENROU" else 1.0  # GENSAL: e'd is not excited (x'q = xq)
    detail = "x''q = x''d" + ("" if rec.model == "GENROU" else ", x'q = xq")
    if p.S10 > 0:
        detail += (", saturation refitted to sat_a exp(sat_b e'q), used only with saturation "
                   "on")
    notes.append(mapping_warning(rec, "the sixth-order machine", detail, file))
    return MachineData(**base, xd=p.Xd, xq=p.Xq, x1d=p.Xd_p, x1q=x1q, x2d=p.Xd_pp,
                       x2q=p.Xd_pp, xl=p.Xl, t1d0=p.Td0_p, t1q0=t1q0, t2d0=p.Td0_pp,
                       t2q0=p.Tq0_pp, sat_a=sat_a, sat_b=sat_b, kind="sixth")


def _exciter(rec: DyrRecord, idx: int, file: str, notes: list[str]) -> ExciterDC1Data:
    p = rec.view()
    Ae, Be = _fit_exp(p.E1, p.SE_E1, p.E2, p.SE_E2)
    dropped = [name for name in ("TB", "TC") if getattr(p, name) != 0.0]
    detail = "saturation refitted to Ae exp(Be Efd)"
    if dropped:
        detail += f"; lead-lag {'/'.join(dropped)} dropped"
    notes.append(mapping_warning(rec, "the DC1 exciter", detail, file))
    if p.KE == 0.0:
        notes.append(f"{_where(rec, file)}: KE = 0 (PSS/E: computed at initialisation) is "
                     "used as 0")
    return ExciterDC1Data(bus=rec.bus, gen_index=idx, Ka=p.KA, Ta=p.TA, Kf=p.KF, Tf=p.TF1,
                          Ke=p.KE, Te=p.TE, Tr=p.TR, vr_min=p.VRMIN, vr_max=p.VRMAX,
                          Ae=Ae, Be=Be)


def _governor(rec: DyrRecord, idx: int, file: str, notes: list[str]) -> GovernorTG1Data:
    p = rec.view()
    detail = "valve limits on the input" + (f"; Dt = {p.Dt:g} dropped" if p.Dt else "")
    notes.append(mapping_warning(rec, "the type 1 governor", detail, file))
    return GovernorTG1Data(bus=rec.bus, gen_index=idx, R=p.R, Ts=p.T1, Tc=p.T3, T3=p.T2,
                           T4=1.0, T5=1.0, t_min=p.VMIN, t_max=p.VMAX)


def _pss(rec: DyrRecord, idx: int, file: str, notes: list[str]) -> PSS2Data | None:
    p = rec.view()
    if int(p.ICS) != 1:
        notes.append(f"{_where(rec, file)}: input code ICS = {int(p.ICS)} (only 1, rotor "
                     "speed, is modelled): stabiliser left out")
        return None
    detail = "A1..A6 filter dropped" if any(getattr(p, f"A{k}") for k in range(1, 7)) else ""
    kw = p.KS if p.T6 == 0 else p.KS * p.T5 / p.T6
    notes.append(mapping_warning(rec, "the type 2 PSS", detail, file))
    return PSS2Data(bus=rec.bus, gen_index=idx, Kw=kw, Tw=p.T6 if p.T6 > 0 else p.T5,
                    T1=p.T1, T2=p.T2, T3=p.T3, T4=p.T4, vs_min=p.LSMIN, vs_max=p.LSMAX)


def _fit_exp(e1: float, s1: float, e2: float, s2: float) -> tuple[float, float]:
    """``(A, B)`` with ``A exp(B e) = s`` at both points; ``(0, 0)`` without saturation."""
    if s1 <= 0 or s2 <= 0 or e1 == e2:
        return 0.0, 0.0
    B = math.log(s2 / s1) / (e2 - e1)
    return s1 * math.exp(-B * e1), B


__all__ = ["dynamic_data_from_case"]
