"""Grid-following converters (REGC_A + REEC_A, :mod:`simcore.models.gfl_regca`) for generators
without a machine record, added to a layout that :func:`simcore.build.build_system` builds."""

from __future__ import annotations

import numpy as np

from simcore.case import Case
from simcore.dae import Layout
from simcore.models.gfl_params import GFLParams
from simcore.models.gfl_regca import GFLModel
from simcore.powerflow import PowerFlowResult
from simcore.units import omega_base


def add_gfl_converters(layout: Layout, case: Case, gens: list, s_gen: np.ndarray,
                       pf: PowerFlowResult, B: int, params: GFLParams | None = None,
                       labels: list[str] | None = None) -> tuple[list[GFLModel], list[np.ndarray]]:
    """One :class:`GFLModel` for generators ``gens`` (``(k, Generator)``, ``k`` the position in
    ``case.generators``), each rated on its ``mbase`` and initialised at its power-flow output
    ``s_gen[k]`` (pu system base; ``s_gen (n_gen,)``). Returns ``([model], [x0 part])``: the
    model's states are laid out now (after the layout's current states), its initial states
    flattened device-major; no algebraic variables. ``params`` None: :class:`GFLParams`
    defaults. Labels default to ``gfl_<bus>`` (``gfl_<bus>_<j>`` where a bus has several)."""
    if not gens:
        return [], []
    params = params or GFLParams()
    if not isinstance(params, GFLParams):
        raise TypeError(f"params: expected GFLParams, got {type(params).__name__}")
    buses = [g.bus for _, g in gens]
    if labels is None:
        labels = [f"gfl_{b}" if buses.count(b) == 1
                  else f"gfl_{b}_{buses[:j + 1].count(b)}" for j, b in enumerate(buses)]
    s_n = np.array([g.mbase for _, g in gens], dtype=float)
    bad = [g.bus for _, g in gens if not g.mbase > 0]
    if bad:
        raise ValueError(f"mbase: generators at buses {bad} have no positive MVA rating")
    model = GFLModel(layout, [case.bus_index(b) for b in buses], s_n, case.base_mva, params,
                     labels, B, omega_base(case.f_hz))
    model.gen_positions = np.array([k for k, _ in gens], dtype=int)
    x0 = model.init(pf.v, pf.theta, np.asarray(s_gen)[model.gen_positions])
    return [model], [x0.reshape(-1)]


def static_to_gfl(system, pf: PowerFlowResult, params: GFLParams | None = None):
    """``system`` (just built, never evaluated) with its static generators
    (:mod:`simcore.models.static_generator`) turned into grid-following converters: their
    states are appended to the state vector. For studies and validation until
    :func:`simcore.build.build_system` takes ``--renewables gfl``."""
    static = system.model("static_gen")
    case = system.case
    gens = [(int(k), case.generators[int(k)]) for k in static.gen_positions]
    s_gen = pf.gen_p + 1j * pf.gen_q
    models, xs = add_gfl_converters(system.layout, case, gens, s_gen, pf, system.B, params)
    system.models = [m for m in system.models if m is not static] + models
    system.x0 = np.concatenate([system.x0, np.tile(xs[0], (system.B, 1))], axis=1)
    return system
