"""One chunk of a campaign: the draws of some realisations, run as one batched simulation.

:func:`prepare` loads the grid, solves its power flow and resolves the base matrices once per
campaign; the :class:`GridContext` it returns is picklable (shipped to the workers once).
:func:`run_chunk` is pure: the same ``(spec, indices)`` give the same table, whatever the
chunking and order (``wall_time_s`` aside), as long as the fixed step is used
(``simulation.adaptive = False``: an adaptive step is shared by the batch).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from campaigns.columns import INVALID_PARAMETERS
from campaigns.columns import SIMULATED_COLUMNS as RESULT_COLUMNS
from campaigns.sampling import check_indices, draw, parameter_arrays
from campaigns.spec import (
    BaseResolver,
    BranchOutageSpec,
    CampaignSpec,
    DeviceTripSpec,
    GeneratorTripSpec,
    ImportTripSpec,
    LargestInfeedTripSpec,
    LoadStepSpec,
    grid_case,
    resolve_base,
)
from simcore.build import PAPER_FLEET_MACHINES, FilterSpec, GSCSpec, unit_assignment
from simcore.case import Case
from simcore.criteria import CriteriaOptions
from simcore.events import (
    BranchOutage,
    DeviceTrip,
    Event,
    GeneratorTrip,
    ImportTrip,
    LoadStep,
    add_import,
    largest_infeeds,
    trip_of,
)
from simcore.fleet import GSC, FleetSpec
from simcore.integrate import IntegratorOptions
from simcore.metrics import MetricWeights
from simcore.powerflow import PowerFlowResult, solve_power_flow
from simcore.psd import m_is_psd
from simcore.run import RunResult, Scenario, simulate

__all__ = [
    "INVALID_PARAMETERS",
    "RESULT_COLUMNS",
    "GridContext",
    "build_events",
    "check_columns",
    "prepare",
    "run_chunk",
    "scenario_options",
]



@dataclass(frozen=True)
class GridContext:
    """What every chunk of one campaign shares: computed once by :func:`prepare`."""

    case: Case
    pf: PowerFlowResult
    gsc_buses: tuple[int, ...]  # terminal bus of each converter, in model order
    M: np.ndarray  # (n_gsc, 2, 2) base matrices before sampling
    D: np.ndarray
    K: np.ndarray
    dual: np.ndarray  # (n_gsc,) bool
    key: str  # canonical JSON of the spec's grid and gsc sections it was built for
    fleet: FleetSpec | None = None  # grid.replace other than "all"
    imports: tuple[int, ...] = ()  # positions in case.generators of the import_trip units
    largest: tuple[tuple[int, ...], ...] = ()  # per largest_infeed_trip: the units it trips

    @property
    def n_gsc(self) -> int:
        return len(self.gsc_buses)

    @property
    def base(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.M, self.D, self.K, self.dual


_CASE_EVENTS = (ImportTripSpec, LargestInfeedTripSpec)  # they shape the context


def _key(spec: CampaignSpec) -> str:
    key = {"grid": spec.grid.model_dump(mode="json"), "gsc": spec.gsc.model_dump(mode="json")}
    shaping = [ev.model_dump(mode="json") for ev in spec.contingency
               if isinstance(ev, _CASE_EVENTS)]
    if shaping:
        key["contingency"] = shaping
    return json.dumps(key, sort_keys=True)


def prepare(spec: CampaignSpec, resolver: BaseResolver | None = None) -> GridContext:
    """Grid, operating point and base matrices of ``spec`` (``resolver``: for
    ``gsc.base_from``, see :func:`campaigns.spec.resolve_base`)."""
    case = grid_case(spec)
    imports = []
    for ev in spec.contingency:  # imports are part of the operating point
        if isinstance(ev, ImportTripSpec):
            case, k = add_import(case, ev.bus, ev.mw)
            imports.append(k)
    pf = solve_power_flow(case)
    fleet = spec.grid.fleet()
    machines = PAPER_FLEET_MACHINES if fleet is not None else None
    assignment = unit_assignment(case, fleet, machines, tuple(imports)) if (
        fleet is not None or imports) else (GSC,) * len(case.generators)
    buses = tuple(g.bus for g, a in zip(case.generators, assignment, strict=True) if a == GSC)
    largest = tuple(tuple(largest_infeeds(case, pf.gen_p, ev.n, imports))
                    for ev in spec.contingency if isinstance(ev, LargestInfeedTripSpec))
    n = len(buses)
    M, D, K, dual = resolve_base(spec, resolver)

    def per_device(name, value, shape, dtype):
        arr = np.asarray(value, dtype)
        try:
            out = np.broadcast_to(arr, shape).copy()
        except ValueError:
            raise ValueError(
                f"gsc.{name}: base of shape {arr.shape} does not fit {n} converters"
            ) from None
        out.setflags(write=False)
        return out

    return GridContext(
        case=case,
        pf=pf,
        gsc_buses=buses,
        M=per_device("M", M, (n, 2, 2), float),
        D=per_device("D", D, (n, 2, 2), float),
        K=per_device("K", K, (n, 2, 2), float),
        dual=per_device("dual", dual, (n,), bool),
        key=_key(spec),
        fleet=fleet,
        imports=tuple(imports),
        largest=largest,
    )


def pass_context(context: GridContext) -> GridContext:
    """The task that carries the context to the workers (see campaigns.orchestrate)."""
    return context


def build_events(spec: CampaignSpec, context: GridContext, draws: pd.DataFrame) -> tuple:
    """simcore events of ``spec.contingency`` for the rows of ``draws`` (signs per row)."""
    events: list[Event] = []
    step_cols = iter(spec.sign_columns)
    imports, big = iter(range(len(context.imports))), iter(range(len(context.largest)))
    for ev in spec.contingency:
        if isinstance(ev, LoadStepSpec):
            sign = draws[next(step_cols)].to_numpy(dtype=float)
            events.append(LoadStep(ev.time, ev.bus, ev.p, ev.q, sign=sign))
        elif isinstance(ev, BranchOutageSpec):
            events.append(BranchOutage(ev.time, ev.branch))
        elif isinstance(ev, DeviceTripSpec):
            events.append(DeviceTrip(ev.time, context.gsc_buses.index(ev.device)))
        elif isinstance(ev, GeneratorTripSpec):
            events.append(GeneratorTrip(ev.time, ev.bus, ev.id))
        elif isinstance(ev, ImportTripSpec):
            k = context.imports[next(imports)]
            g = context.case.generators[k]
            events.append(ImportTrip(ev.time, g.bus, g.machine_id, mw=ev.mw))
        elif isinstance(ev, LargestInfeedTripSpec):
            events += [trip_of(context.case, k, ev.time) for k in context.largest[next(big)]]
    return tuple(events)


def gsc_spec(spec: CampaignSpec, M: np.ndarray, D: np.ndarray, K: np.ndarray,
             dual: np.ndarray) -> GSCSpec:
    """The converters of one batch: these matrices with the spec's filter and dual sign."""
    flt = spec.gsc.filter
    return GSCSpec(M, D, K, dual, filter=FilterSpec() if flt is None
                   else FilterSpec(**flt.model_dump()), dual_sign=spec.gsc.sign)


def scenario_options(spec: CampaignSpec) -> dict:
    """``integrator``, ``criteria``, ``weights`` and ``screen_eigen`` of a simcore Scenario."""
    s, c, w = spec.simulation, spec.criteria, spec.weights
    return {
        "integrator": IntegratorOptions(t_end=s.t_end, dt=s.dt, adaptive=s.adaptive),
        "criteria": CriteriaOptions(
            eps=complex(c.eps_rho, c.eps_omega),
            window_s=c.window_s,
            t_min=c.t_min,
            check_limits=c.check_limits,
        ),
        "weights": MetricWeights(t_omega=w.t_omega, t_rho=w.t_rho, s_omega=w.s_omega, s_v=w.s_v),
        "screen_eigen": s.screen_eigen,
        "grid_code": spec.grid_code.code(),
    }


def check_columns(result: RunResult) -> dict[str, pd.api.extensions.ExtensionArray | np.ndarray]:
    """The grid-code and power-balance columns of ``result`` (campaigns.columns
    ``GRID_CODE_COLUMNS``, ``POWER_BALANCE_COLUMNS``): per check the worst value (Hz, pu and
    kV of the worst bus's nominal, Hz/s) and a nullable boolean ``*_ok``, NA where the check
    has no value (not simulated, or the time domain failed); ``grid_code_ok``: all three;
    the power-balance residual in % of the larger side of the balance."""
    gc, pb = result.grid_code, result.power_balance

    def passed(ok: np.ndarray, value: np.ndarray) -> pd.api.extensions.ExtensionArray:
        out = pd.array(np.asarray(ok, dtype=bool), dtype="boolean")
        out[np.isnan(value)] = pd.NA
        return out

    f, v, r = gc["frequency"], gc["voltage"], gc["rocof"]
    cols = {
        "grid_code_frequency_ok": passed(f["ok"], f["worst_hz"]),
        "grid_code_frequency_worst_hz": f["worst_hz"],
        "grid_code_voltage_ok": passed(v["ok"], v["worst_pu"]),
        "grid_code_voltage_worst_pu": v["worst_pu"],
        "grid_code_voltage_worst_kv": v["worst_kv"],
        "grid_code_rocof_ok": passed(r["ok"], r["worst_hz_s"]),
        "grid_code_rocof_worst_hz_s": r["worst_hz_s"],
    }
    cols["grid_code_ok"] = (cols["grid_code_frequency_ok"] & cols["grid_code_voltage_ok"]
                            & cols["grid_code_rocof_ok"])
    cols["power_balance_residual_pct"] = pb["residual_pct"]
    cols["power_balance_ok"] = passed(pb["ok"], pb["residual_pct"])
    return cols


def run_chunk(spec: CampaignSpec, context: GridContext, indices, *,
              on_progress: Callable[[float], None] | None = None) -> pd.DataFrame:
    """Simulate realisations ``indices`` of ``spec`` as one batch; one row each, by index.

    ``on_progress``: called after each time step with the realisations simulated so far (see
    :class:`simcore.run.ProgressObserver`; e.g. :class:`campaigns.chunk_progress.ChunkProgress`);
    it does not change the results.

    Columns: ``index``, the draw columns (see :func:`campaigns.sampling.draw`), ``sign``,
    :data:`RESULT_COLUMNS` and ``wall_time_s`` (the chunk's wall time over its size).
    Draws the simulator cannot take (``M`` not positive semi-definite, possible when
    off-diagonal entries are sampled) are not simulated: ``failure_reason`` is
    ``"invalid_parameters"``, unstable, criteria False/NA, numbers NaN."""
    t0 = time.perf_counter()
    if context.key != _key(spec):
        raise ValueError("context: prepared for another grid/gsc configuration than spec")
    idx = check_indices(spec, indices)
    if idx.size == 0:
        raise ValueError("indices: empty chunk")
    draws = draw(spec, idx)
    M, D, K, dual = parameter_arrays(
        spec, draws, context.n_gsc, context.gsc_buses, base=context.base
    )
    valid = m_is_psd(M).all(axis=1)  # (B,): every converter's M (the simulator's own test)
    if not valid.all():
        M[~valid] = context.M  # placeholder rows, overwritten below
    scenario = Scenario(
        context.case,
        gsc_spec(spec, M, D, K, dual),
        B=idx.size,
        events=build_events(spec, context, draws),
        static_generators=context.imports,
        fleet=context.fleet,
        participation=False,  # result rows hold no participation factors
        **scenario_options(spec),
    )
    result = simulate(scenario, record=False, pf=context.pf, on_progress=on_progress)
    table = result.table().assign(**check_columns(result))
    extra = [c for c in table.columns if c not in RESULT_COLUMNS]
    table = table[[c for c in RESULT_COLUMNS if c in table.columns] + extra]
    if not valid.all():
        _mark_invalid(table, ~valid)
    out = pd.concat([draws.reset_index(drop=True), table.reset_index(drop=True)], axis=1)
    out["wall_time_s"] = (time.perf_counter() - t0) / idx.size
    return out


def _mark_invalid(table: pd.DataFrame, bad: np.ndarray) -> None:
    for col in table.columns:
        dtype = table[col].dtype
        if col == "failure_reason":
            table.loc[bad, col] = INVALID_PARAMETERS
        elif isinstance(dtype, pd.BooleanDtype):
            table.loc[bad, col] = pd.NA
        elif dtype == np.dtype(bool):
            table.loc[bad, col] = False
        elif isinstance(dtype, np.dtype) and np.issubdtype(dtype, np.floating):
            table.loc[bad, col] = np.nan
