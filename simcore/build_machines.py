"""Synchronous machines and their controls for :func:`simcore.build.build_system`.

``MachineSpec`` says which model every generator gets (``classical``, ``two-axis``, ``sixth``,
or ``from-data``: each record's own ``kind``), and which controls (exciter ``dc1``, governor
``tg1``, PSS ``pss2``; ``from-data``: wherever the data hold a record). The data are typed
records (:mod:`simcore.machines_data`): the built-in ones of the case, or imported ones.

``controls`` instead gives every machine the paper's set (DC1, PSS2, TG1,
:mod:`simcore.controls_paper`, scaled by the unit's rating): ``"paper"`` always,
``"from-data"`` where the data hold no record of that control (the DYR's own ESDC1A/IEEEX1,
TGOV1, IEEEST records are used where they exist).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from simcore.case import Case, Generator
from simcore.controls_paper import paper_exciter, paper_governor, paper_pss
from simcore.dae import Layout
from simcore.machines_data import (
    MACHINE_KINDS,
    DynamicData,
    DynamicDataError,
    MachineData,
    builtin_dynamic_data,
)
from simcore.models.classical import ClassicalMachine
from simcore.models.exciter_dc1 import ExciterDC1Model
from simcore.models.governor_tg1 import GovernorTG1Model
from simcore.models.machine import SynchronousMachine
from simcore.models.pss2 import PSS2Model
from simcore.models.sixth_order import SixthOrderMachine
from simcore.models.two_axis import TwoAxisMachine
from simcore.powerflow import PowerFlowResult
from simcore.units import omega_base

MACHINE_MODELS: dict[str, type[SynchronousMachine]] = {
    "classical": ClassicalMachine, "two-axis": TwoAxisMachine, "sixth": SixthOrderMachine,
}
GENERATOR_MODELS = ("gsc", *MACHINE_KINDS)
EXCITERS = ("none", "dc1")
GOVERNORS = ("none", "tg1")
STABILISERS = ("none", "pss2")
FROM_DATA = "from-data"
CONTROL_SETS = ("paper", FROM_DATA)  # MachineSpec.controls


@dataclass(frozen=True)
class MachineSpec:
    """How the generators are modelled when they are synchronous machines."""

    model: str = "two-axis"  # classical | two-axis | sixth | from-data
    exciter: str = "none"  # none | dc1 | from-data
    governor: str = "none"  # none | tg1 | from-data
    pss: str = "none"  # none | pss2 | from-data
    damping: float | None = None  # D for every machine (pu power / pu speed); None: the data's
    saturation: bool = False  # d-axis saturation S(e'q) where the data give it
    data: DynamicData | None = None  # None: the built-in data of the case
    controls: str | None = None  # paper | from-data: the paper's set on every machine

    def __post_init__(self) -> None:
        if self.controls is not None:
            if self.controls not in CONTROL_SETS:
                raise DynamicDataError(f"controls: {self.controls!r} is not one of "
                                       f"{list(CONTROL_SETS)}")
            given = [n for n in ("exciter", "governor", "pss") if getattr(self, n) != "none"]
            if given:
                raise DynamicDataError(f"{given[0]}: not with controls {self.controls!r} "
                                       "(the control set names every control)")
        for name, allowed in (("model", (*MACHINE_KINDS, FROM_DATA)),
                              ("exciter", (*EXCITERS, FROM_DATA)),
                              ("governor", (*GOVERNORS, FROM_DATA)),
                              ("pss", (*STABILISERS, FROM_DATA))):
            if getattr(self, name) not in allowed:
                raise DynamicDataError(f"{name}: {getattr(self, name)!r} is not one of "
                                       f"{list(allowed)}")
        if self.damping is not None and not (np.isfinite(self.damping) and self.damping >= 0):
            raise DynamicDataError(f"damping: must be finite and >= 0, got {self.damping}")
        if self.pss not in ("none", FROM_DATA) and self.exciter == "none":
            raise DynamicDataError("pss: a PSS acts through an exciter; choose exciter dc1")


@dataclass
class MachineParts:
    models: list
    x: list[np.ndarray]
    y: list[np.ndarray]


def resolve_data(case: Case, spec: MachineSpec) -> DynamicData:
    """``spec.data``, else the case's DYR records (``case.dynamics``), else the built-in data
    of the case."""
    data = spec.data
    if data is None and getattr(case, "dynamics", None) is not None:
        from simcore.dyr_dynamics import dynamic_data_from_case

        data = dynamic_data_from_case(case)
    data = data or builtin_dynamic_data(case.name)
    if data is None:
        raise DynamicDataError(f"case {case.name!r}: no dynamic data for synchronous machines "
                               "(built-in data exist for wscc9; give a DYR file)")
    return data


def machine_positions(case: Case, spec: MachineSpec) -> set[int]:
    """Positions in ``case.generators`` of the units that have a machine record."""
    data = resolve_data(case, spec)
    return {k for k, g in enumerate(case.generators)
            if data.find("machines", g.bus, _rank(case, k)) is not None}


def _rank(case: Case, k: int) -> int:
    """1-based rank of generator ``k`` among the case's generators at its bus (the data's
    ``gen_index``)."""
    bus = case.generators[k].bus
    return 1 + sum(other.bus == bus for other in case.generators[:k])


class _Unit(NamedTuple):
    """A generator that is a synchronous machine here, with its machine record."""

    k: int  # position in case.generators
    gen: Generator
    idx: int  # 1-based rank among the case's generators at its bus (the data's gen_index)
    label: str  # e.g. "gen_3"
    kind: str  # one of MACHINE_KINDS
    data: MachineData


class _Slot(NamedTuple):
    """Machine ``j`` of ``model`` (``unit``): where a control device attaches."""

    model: SynchronousMachine
    j: int
    unit: _Unit

    @property
    def suffix(self) -> str:
        """The label without its prefix (``"gen_3"`` -> ``"3"``), for the controls' labels."""
        return self.unit.label.split("_", 1)[1]

    def state_col(self, state: str) -> int:
        """Global column of the machine's ``state`` (e.g. ``"omega"``)."""
        return int(self.model.col(state)[self.j])

    def y_pos(self, name: str) -> int:
        """Position in ``y`` of the machine's algebraic ``name`` (``"pm"``, ``"vf"``)."""
        return int(self.model.y_pos(name)[self.j])

    def setpoint(self, name: str) -> float:
        """The machine's initial ``name`` (``"vf_0"``, ``"pm_0"``) once it is initialised."""
        return self.model.setpoints[name][self.j]


def add_machines(layout: Layout, case: Case, gens: list, s_gen: np.ndarray,
                 pf: PowerFlowResult, spec: MachineSpec, B: int, labels: list[str]
                 ) -> MachineParts:
    """Machines (grouped by model) and controls for generators ``gens`` (``(k, Generator)``)
    with power-flow generation ``s_gen (n_gen,)``; returns the models and initial parts."""
    data = resolve_data(case, spec)
    omega_b = omega_base(case.f_hz)
    units: list[_Unit] = []
    for (k, g), lab in zip(gens, labels, strict=True):
        # 1-based rank among the case's generators at that bus (the data's gen_index), counting
        # those that are not machines here too (static generators)
        idx = _rank(case, k)
        rec = data.find("machines", g.bus, idx)
        if rec is None:
            raise DynamicDataError(f"{data.source}: no machine record for the generator at bus "
                                   f"{g.bus} (#{idx})")
        kind = rec.kind if spec.model == FROM_DATA else spec.model
        rec.check(kind, f"{data.source}: machine at bus {g.bus}")
        if spec.damping is not None:
            rec = replace(rec, D=float(spec.damping))
        units.append(_Unit(k, g, idx, lab, kind, rec))
    models, x_parts, y_parts = [], [], []
    machines: list[tuple[SynchronousMachine, list[_Unit]]] = []
    for kind in MACHINE_KINDS:
        group = [u for u in units if u.kind == kind]
        if not group:
            continue
        model = MACHINE_MODELS[kind](
            layout, [case.bus_index(u.gen.bus) for u in group], [u.data for u in group],
            [u.label for u in group], case.base_mva, omega_b, B, saturation=spec.saturation)
        model.gen_positions = np.array([u.k for u in group], dtype=int)  # in case.generators
        machines.append((model, group))
        models.append(model)
    # machines first (their vf_0 sizes the paper's exciter ceiling); s_gen by case position
    # (unit.k)
    for model, group in machines:
        xs, ys = model.init(pf.v, pf.theta, s_gen[[u.k for u in group]])
        x_parts.append(xs.reshape(-1))
        y_parts.append(ys.reshape(-1))
    # controls: one device per machine that has one, in machine order
    exc: list[tuple[_Slot, Any]] = []
    gov: list[tuple[_Slot, Any]] = []
    pss: list[tuple[_Slot, Any]] = []
    for model, group in machines:
        for j, u in enumerate(group):
            slot = _Slot(model, j, u)
            g = u.gen
            if spec.controls is not None:
                output = float(s_gen[u.k].real) * case.base_mva
                e, t, s = _control_set(data, spec.controls, u.data, g.mbase, output,
                                       slot.setpoint("vf_0"))
                if u.kind != "classical":  # a classical machine has no field: governor only
                    exc.append((slot, e))
                    pss.append((slot, s))
                gov.append((slot, t))
                continue
            e = _control(data, "exciters", spec.exciter, g.bus, u.idx)
            if e is not None:
                if u.kind == "classical":
                    if spec.exciter != FROM_DATA:
                        raise DynamicDataError(
                            "exciter: dc1 needs field dynamics; the classical machine has none "
                            "(use two-axis or sixth)")
                else:
                    e.check(f"{data.source}: exciter at bus {g.bus}")
                    exc.append((slot, e))
            t = _control(data, "governors", spec.governor, g.bus, u.idx)
            if t is not None:
                t.check(f"{data.source}: governor at bus {g.bus}")
                gov.append((slot, t))
            s = _control(data, "pss", spec.pss, g.bus, u.idx)
            if s is not None and any(sl.unit.label == u.label for sl, _ in exc):
                s.check(f"{data.source}: pss at bus {g.bus}")
                pss.append((slot, s))
    exc_model = gov_model = pss_model = None
    if exc:
        exc_model = ExciterDC1Model(
            layout, [e for _, e in exc], [f"exc_{sl.suffix}" for sl, _ in exc], B,
            [sl.model.bus_pos[sl.j] for sl, _ in exc], [sl.y_pos("vf") for sl, _ in exc])
        models.append(exc_model)
    if gov:
        gov_model = GovernorTG1Model(
            layout, [t for _, t in gov], [f"gov_{sl.suffix}" for sl, _ in gov], B,
            [sl.state_col("omega") for sl, _ in gov], [sl.y_pos("pm") for sl, _ in gov])
        models.append(gov_model)
    if pss:
        exc_labels = [sl.unit.label for sl, _ in exc]
        vref = exc_model.y_pos("vref")
        pss_model = PSS2Model(
            layout, [s for _, s in pss], [f"pss_{sl.suffix}" for sl, _ in pss], B,
            [sl.state_col("omega") for sl, _ in pss],
            [vref[exc_labels.index(sl.unit.label)] for sl, _ in pss])
        models.append(pss_model)
    # initialisation, in the order the variables were laid out (machines: above)
    if exc_model is not None:
        vf0 = np.array([sl.setpoint("vf_0") for sl, _ in exc])
        xs, ys = exc_model.init(pf.v, vf0)
        x_parts.append(xs.reshape(-1))
        y_parts.append(ys.reshape(-1))
    if gov_model is not None:
        pm0 = np.array([sl.setpoint("pm_0") for sl, _ in gov])
        x_parts.append(gov_model.init(pm0).reshape(-1))
    if pss_model is not None:
        x_parts.append(pss_model.init().reshape(-1))
    return MachineParts(models, x_parts, y_parts)


def _control_set(data: DynamicData, controls: str, machine: MachineData, rating: float,
                 output_mw: float, vf_0: float | None = None):
    """Exciter, governor and PSS records of ``machine`` (rated ``rating`` MVA, producing
    ``output_mw`` with field voltage ``vf_0`` pu at the operating point) under
    ``MachineSpec.controls``."""
    paper = (paper_exciter(machine, vf_0), paper_governor(machine, rating, output_mw),
             paper_pss(machine))
    if controls == "paper":
        return paper
    own = [data.find(group, machine.bus, machine.gen_index)
           for group in ("exciters", "governors", "pss")]
    return tuple(p if o is None else o for o, p in zip(own, paper, strict=True))


def control_notes(case: Case, spec: MachineSpec, positions) -> list[str]:
    """What ``spec.controls`` did for the machines at ``positions`` (in ``case.generators``):
    how many units got the paper's DC1, TG1, PSS2 and which DYR control records (by model,
    with counts) it replaced or left unused. Sized for large grids: one sentence each."""
    if spec.controls is None:
        return []
    data = resolve_data(case, spec)
    n = len(list(positions))
    counts = {"exciters": 0, "governors": 0, "pss": 0}
    for k in positions:
        g = case.generators[k]
        for group in counts:
            if spec.controls == "paper" or data.find(group, g.bus, _rank(case, k)) is None:
                counts[group] += 1
    names = {"exciters": "DC1 exciter", "governors": "TG1 governor", "pss": "PSS2"}
    notes = [f"controls {spec.controls}: " + ", ".join(
        f"the paper's {names[g]} on {c} of {n} machines" for g, c in counts.items())]
    dyn = getattr(case, "dynamics", None)
    if dyn is not None:
        unknown: dict[str, int] = {}
        for rec in dyn.unknown:
            unknown[rec.model] = unknown.get(rec.model, 0) + 1
        if spec.controls == "paper":  # the records simcore could map are not used either
            for rec in dyn.records:
                if rec.family != "machine":
                    unknown[rec.model] = unknown.get(rec.model, 0) + 1
        if unknown:
            listed = ", ".join(f"{m} ({c})" for m, c in sorted(unknown.items()))
            why = ("not used (controls paper)" if spec.controls == "paper"
                   else "replaced with the paper's set (simcore has no such model)")
            notes.append(f"controls {spec.controls}: DYR records {why}: {listed}")
    return notes


def _control(data: DynamicData, group: str, choice: str, bus: int, idx: int):
    if choice == "none":
        return None
    rec = data.find(group, bus, idx)
    if rec is None and choice != FROM_DATA:
        raise DynamicDataError(f"{data.source}: no {group[:-1] if group != 'pss' else 'pss'} "
                               f"record for the generator at bus {bus} (#{idx})")
    return rec


def machine_models(system) -> list[SynchronousMachine]:
    """The machine models of ``system``, in layout order."""
    return [m for m in system.models if isinstance(m, SynchronousMachine)]


__all__ = ["CONTROL_SETS", "GENERATOR_MODELS", "MachineData", "MachineSpec", "add_machines",
           "control_notes", "machine_models", "machine_positions"]
