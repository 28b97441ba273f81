"""Build a batched dynamic system from a case and its power flow.

The paper's study replaces every synchronous generator by a GSC converter of the same rating
(``mbase``), with ``M, D, K`` in pu of that rating ("weighted by the generator base power").
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from simcore.build_gfl import add_gfl_converters
from simcore.build_machines import MachineParts, MachineSpec, add_machines, machine_positions
from simcore.case import Case, CaseError
from simcore.dae import Layout, NetworkModel
from simcore.fleet import (
    GFL,
    GSC,
    INFINITE,
    MACHINE,
    STATIC,
    UNIT_KINDS,
    FleetSpec,
    assign_units,
)
from simcore.models.gfl_params import FLEET_PARAMS
from simcore.models.gsc import GSCFilter, GSCModel, GSCParams
from simcore.models.infinite_bus import InfiniteBusModel
from simcore.models.loads import ZIPCoefficients, ZIPLoadModel
from simcore.models.static_generator import StaticGeneratorModel
from simcore.network import build_network
from simcore.powerflow import PowerFlowResult, solve_power_flow
from simcore.system import DynamicSystem
from simcore.units import (
    capacitance_to_susceptance_pu,
    inductance_to_reactance_pu,
    omega_base,
    resistance_to_pu,
)


@dataclass(frozen=True)
class FilterSpec:
    """LC filter of every converter: the physical ``lf_mH``, ``rf_ohm``, ``cf_uF`` (the paper's
    values, the default) converted on each device's base with its bus's kV, or, with
    ``per_unit``, ``x_pu``, ``r_pu``, ``b_pu`` on each device's base: a filter sized to the
    unit's rating, for grids whose units sit on buses of any voltage and size (the defaults are
    the paper's filter on WSCC's converter at bus 3, 13.8 kV and 128 MVA; docs/model.md)."""

    lf_mH: float = 0.2
    rf_ohm: float = 0.0
    cf_uF: float = 0.265
    per_unit: bool = False
    x_pu: float = 0.05
    r_pu: float = 0.0
    b_pu: float = 1.5e-4

    def to_dict(self) -> dict:
        """The filter as summaries state it: ``kind`` (``paper`` or ``per-unit``), its values."""
        if self.per_unit:
            return {"kind": "per-unit", "x_pu": self.x_pu, "r_pu": self.r_pu, "b_pu": self.b_pu}
        return {"kind": "paper", "lf_mH": self.lf_mH, "rf_ohm": self.rf_ohm,
                "cf_uF": self.cf_uF}

    def device_values(self, v_n_kv: np.ndarray, s_n_mva: np.ndarray, f_hz: float) -> GSCFilter:
        """Series ``r + j x`` and shunt ``b``, pu on the devices' bases ``(v_n_kv, s_n_mva)``."""
        shape = np.shape(s_n_mva)
        if self.per_unit:
            r, x, b = self.r_pu, self.x_pu, self.b_pu
        else:
            r = resistance_to_pu(self.rf_ohm, v_n_kv, s_n_mva)
            x = inductance_to_reactance_pu(self.lf_mH, v_n_kv, s_n_mva, f_hz)
            b = capacitance_to_susceptance_pu(self.cf_uF, v_n_kv, s_n_mva, f_hz)
        r, x, b = (np.broadcast_to(np.asarray(a, dtype=float), shape).copy() for a in (r, x, b))
        return GSCFilter(r=r, x=x, b=b, names=("x_pu", "r_pu", "b_pu") if self.per_unit
                         else ("lf_mH", "rf_ohm", "cf_uF"))


@dataclass(frozen=True)
class GSCSpec:
    """Control matrices (broadcast to ``(B, n_gsc, 2, 2)``) and the ordering flag."""

    M: np.ndarray
    D: np.ndarray
    K: np.ndarray
    dual: np.ndarray | bool = False
    filter: FilterSpec = field(default_factory=FilterSpec)
    dual_sign: np.ndarray | float = 1.0  # sign of p_o - p in a dual converter's voltage row


def build_system(
    case: Case,
    gsc: GSCSpec | None,
    B: int = 1,
    pf: PowerFlowResult | None = None,
    load_model: str | ZIPCoefficients = "p",
    infinite_buses: tuple[int, ...] = (),
    machines: MachineSpec | None = None,
    static_generators: tuple[int, ...] = (),
    fleet: FleetSpec | None = None,
) -> DynamicSystem:
    """The dynamic system of ``case`` at the operating point ``pf``; every generator gets one
    model (:func:`unit_assignment`): a GSC converter rated as the unit (``mbase``), a
    synchronous machine with its controls (``machines``), a static ``P + jQ`` injection
    (:mod:`simcore.models.static_generator`), a grid-following converter, or an infinite bus.

    Without ``fleet`` every generator becomes a GSC converter (``machines`` None, the default)
    or a synchronous machine (``machines``), except those at ``infinite_buses`` and those
    listed in ``static_generators`` (0-based positions in ``case.generators``). With ``fleet``
    (:class:`simcore.fleet.FleetSpec`) its ``replace`` and ``renewables`` decide; the
    machines then default to the data's own models with the paper's controls.

    Every generator model carries ``gen_positions``, the positions in ``case.generators`` of its
    devices (what :class:`simcore.events.GeneratorTrip` looks up)."""
    pf = pf or solve_power_flow(case)
    if B < 1:
        raise ValueError(f"B: must be >= 1, got {B}")
    for bus in infinite_buses:
        case.bus_index(bus)
    n_gen = len(case.generators)
    bad = sorted(k for k in set(static_generators) if not 0 <= k < n_gen)
    if bad:
        raise ValueError(f"static_generators: {bad} are not generator positions "
                         f"(0..{n_gen - 1})")
    if fleet is not None and machines is None:
        machines = PAPER_FLEET_MACHINES
    assignment = unit_assignment(case, fleet, machines, static_generators, infinite_buses)
    layout = Layout(n_bus=case.n_bus, bus_numbers=case.bus_numbers)
    network = NetworkModel(build_network(case), layout)
    s_gen = pf.gen_p + 1j * pf.gen_q
    gens = list(enumerate(case.generators))
    of = {kind: [(k, g) for k, g in gens if assignment[k] == kind] for kind in UNIT_KINDS}
    conv, mach, inf, fixed = of[GSC], of[MACHINE], of[INFINITE], of[STATIC]
    if not (conv or mach or inf or of[GFL]):
        raise CaseError(f"case {case.name!r}: no generators with dynamics to model")
    models = []
    x_parts, y_extra = [], []
    if conv:
        if gsc is None:
            raise ValueError("gsc: a GSCSpec is needed when the generators are GSC converters")
        model, x = _gsc_model(layout, case, conv, gsc, B, s_gen, pf)
        x_parts.append(x)
        models.append(model)
    if mach:
        parts = add_machines(layout, case, mach, s_gen, pf, machines, B,
                             _labels("sm", [g.bus for _, g in mach]))
        models += parts.models
        x_parts += parts.x
        y_extra += parts.y
    if of[GFL]:
        parts = _gfl_parts(layout, case, of[GFL], s_gen, pf, B)
        models += parts.models
        x_parts += parts.x
        y_extra += parts.y
    if inf:
        model = InfiniteBusModel(layout, [case.bus_index(g.bus) for _, g in inf],
                                 _labels("inf", [g.bus for _, g in inf]), B)
        y_extra.append(model.init(pf.v, pf.theta, s_gen[[k for k, _ in inf]]).reshape(-1))
        model.gen_positions = np.array([k for k, _ in inf], dtype=int)
        models.append(model)
    if fixed:
        model = StaticGeneratorModel(layout, [case.bus_index(g.bus) for _, g in fixed],
                                     _labels("sg", [g.bus for _, g in fixed]), B,
                                     [k for k, _ in fixed])
        model.init(s_gen[[k for k, _ in fixed]])
        models.append(model)
    coeffs = load_model if isinstance(load_model, ZIPCoefficients) else ZIPCoefficients.named(
        load_model)
    # the demand at the power-flow voltage (RAW loads may have current/impedance parts)
    s_load = [ld.demand(pf.v[case.bus_index(ld.bus)]) for ld in case.loads]
    loads = ZIPLoadModel(
        layout,
        [case.bus_index(ld.bus) for ld in case.loads],
        [s.real for s in s_load],
        [s.imag for s in s_load],
        coeffs,
        B,
    )
    loads.init(pf.v)
    models.append(loads)
    x0 = np.concatenate(x_parts) if x_parts else np.zeros(0)
    y0 = np.concatenate([pf.theta, pf.v, *y_extra])
    return DynamicSystem(
        case=case,
        layout=layout,
        network=network,
        models=models,
        B=B,
        x0=np.tile(x0, (B, 1)),
        y0=np.tile(y0, (B, 1)),
        branch_status=np.array([br.in_service for br in case.branches], dtype=bool),
    )


PAPER_FLEET_MACHINES = MachineSpec(model="from-data", controls="paper")
"""Machines of a mixed fleet by default: the data's models, the paper's controls."""


def unit_assignment(case: Case, fleet: FleetSpec | None, machines: MachineSpec | None,
                    static_generators=(), infinite_buses=()) -> tuple[str, ...]:
    """The model of every generator (case order, one of :data:`simcore.fleet.UNIT_KINDS`).

    Without ``fleet``: GSC converters, or machines where ``machines`` is given."""
    if fleet is None:
        every = MACHINE if machines is not None else GSC
        static = set(static_generators)
        return tuple(INFINITE if g.bus in infinite_buses else STATIC if k in static else every
                     for k, g in enumerate(case.generators))
    has = (machine_positions(case, machines or PAPER_FLEET_MACHINES)
           if fleet.needs_machines else ())
    return assign_units(case, fleet, has, static_generators, infinite_buses)


def _gsc_model(layout: Layout, case: Case, conv: list, gsc: GSCSpec, B: int,
               s_gen: np.ndarray, pf: PowerFlowResult) -> tuple[GSCModel, np.ndarray]:
    """GSC converters for ``conv`` (``(k, Generator)``), each rated ``mbase``; its initial
    states ``(n_gsc * n_state,)``."""
    bus_pos = np.array([case.bus_index(g.bus) for _, g in conv])
    s_n = np.array([g.mbase for _, g in conv])
    v_n = np.array([case.buses[i].base_kv for i in bus_pos])
    filt = gsc.filter.device_values(v_n, s_n, case.f_hz)
    params = GSCParams.broadcast(gsc.M, gsc.D, gsc.K, gsc.dual, B, len(conv), gsc.dual_sign)
    model = GSCModel(layout, bus_pos, s_n, case.base_mva, omega_base(case.f_hz), filt,
                     params, _labels("gsc", [g.bus for _, g in conv]))
    x = model.init(pf.v, pf.theta, s_gen[[k for k, _ in conv]]).reshape(-1)
    model.gen_positions = np.array([k for k, _ in conv], dtype=int)
    return model, x


def _gfl_parts(layout: Layout, case: Case, units: list, s_gen: np.ndarray,
               pf: PowerFlowResult, B: int):
    """Grid-following converters (``renewables = "gfl"``, simcore.build_gfl) with the
    fleet's :data:`~simcore.models.gfl_params.FLEET_PARAMS` (voltage control)."""
    models, x = add_gfl_converters(layout, case, units, s_gen, pf, B, FLEET_PARAMS,
                                   _labels("gfl", [g.bus for _, g in units]))
    return MachineParts(models, x, [])


def _labels(prefix: str, buses: list[int]) -> list[str]:
    """``prefix_BUS``, or ``prefix_BUS_R`` (R: 1-based rank at the bus) where a bus has several."""
    count = Counter(buses)
    seen: Counter = Counter()
    out = []
    for bus in buses:
        seen[bus] += 1
        out.append(f"{prefix}_{bus}" if count[bus] == 1 else f"{prefix}_{bus}_{seen[bus]}")
    return out
