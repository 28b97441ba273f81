"""Build a batched dynamic system from a case and its power flow.

The paper's study replaces every synchronous generator by a GSC converter of the same rating
(``mbase``), with ``M, D, K`` in pu of that rating ("weighted by the generator base power").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from simcore.build_machines import MachineSpec, add_machines
from simcore.case import Case, CaseError
from simcore.dae import Layout, NetworkModel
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
    """Physical LC filter of every converter (the paper's values by default)."""

    lf_mH: float = 0.2
    rf_ohm: float = 0.0
    cf_uF: float = 0.265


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
) -> DynamicSystem:
    """Every generator becomes a GSC converter (``machines`` None, the default) or a
    synchronous machine with its controls (``machines``), except those at ``infinite_buses``
    and those listed in ``static_generators`` (0-based positions in ``case.generators``):
    constant ``P + jQ`` injections without dynamics (:mod:`simcore.models.static_generator`).

    Every generator model carries ``gen_positions``, the positions in ``case.generators`` of its
    devices (what :class:`simcore.events.GeneratorTrip` looks up)."""
    pf = pf or solve_power_flow(case)
    if B < 1:
        raise ValueError(f"B: must be >= 1, got {B}")
    for bus in infinite_buses:
        case.bus_index(bus)
    static = set(static_generators)
    n_gen = len(case.generators)
    bad = sorted(k for k in static if not 0 <= k < n_gen)
    if bad:
        raise ValueError(f"static_generators: {bad} are not generator positions "
                         f"(0..{n_gen - 1})")
    layout = Layout(n_bus=case.n_bus, bus_numbers=case.bus_numbers)
    network = NetworkModel(build_network(case), layout)
    s_gen = pf.gen_p + 1j * pf.gen_q
    gens = list(enumerate(case.generators))
    inf = [(k, g) for k, g in gens if g.bus in infinite_buses]
    fixed = [(k, g) for k, g in gens if k in static and g.bus not in infinite_buses]
    conv = [(k, g) for k, g in gens if g.bus not in infinite_buses and k not in static]
    if not conv and not inf:
        raise CaseError(f"case {case.name!r}: no generators with dynamics to model")
    models = []
    x_parts, y_extra = [], []
    if conv and machines is not None:
        parts = add_machines(layout, case, conv, s_gen, pf, machines, B,
                             _labels("sm", [g.bus for _, g in conv]))
        models += parts.models
        x_parts += parts.x
        y_extra += parts.y
    elif conv:
        if gsc is None:
            raise ValueError("gsc: a GSCSpec is needed when the generators are GSC converters")
        bus_pos = np.array([case.bus_index(g.bus) for _, g in conv])
        s_n = np.array([g.mbase for _, g in conv])
        v_n = np.array([case.buses[i].base_kv for i in bus_pos])
        flt = gsc.filter
        filt = GSCFilter(
            r=np.broadcast_to(resistance_to_pu(flt.rf_ohm, v_n, s_n), s_n.shape).copy(),
            x=np.broadcast_to(inductance_to_reactance_pu(flt.lf_mH, v_n, s_n, case.f_hz),
                              s_n.shape).copy(),
            b=capacitance_to_susceptance_pu(flt.cf_uF, v_n, s_n, case.f_hz),
        )
        params = GSCParams.broadcast(gsc.M, gsc.D, gsc.K, gsc.dual, B, len(conv),
                                     gsc.dual_sign)
        model = GSCModel(layout, bus_pos, s_n, case.base_mva, omega_base(case.f_hz), filt,
                         params, _labels("gsc", [g.bus for _, g in conv]))
        x_parts.append(model.init(pf.v, pf.theta, s_gen[[k for k, _ in conv]]).reshape(-1))
        model.gen_positions = np.array([k for k, _ in conv], dtype=int)
        models.append(model)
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


def _labels(prefix: str, buses: list[int]) -> list[str]:
    out = []
    for k, bus in enumerate(buses):
        same = [j for j, b in enumerate(buses) if b == bus]
        out.append(f"{prefix}_{bus}" if len(same) == 1 else f"{prefix}_{bus}_{same.index(k) + 1}")
    return out
