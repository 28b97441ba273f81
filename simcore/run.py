"""One batched run: power flow -> system -> small-signal check -> time domain -> verdict, mu.

``simulate(Scenario(...))`` is the single entry point the command line and the campaigns use;
``B = 1`` is an ordinary simulation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from simcore.build import GSCSpec, build_system
from simcore.build_machines import MachineSpec, machine_models
from simcore.case import Case
from simcore.coi import CoiRecorder, coi_summary, coi_weights
from simcore.criteria import CriteriaOptions, SettlingWindow, Verdict, eigen_criteria, judge
from simcore.events import Event
from simcore.fleet import FleetSpec
from simcore.gridcode import GridCode, grid_code_results
from simcore.integrate import IntegrationResult, IntegratorOptions, TrapezoidIntegrator
from simcore.metrics import MetricsAccumulator, MetricWeights
from simcore.monitor import PowerRecorder, representative_buses
from simcore.powerbalance import PowerBalance
from simcore.powerflow import PowerFlowResult, solve_power_flow
from simcore.smallsignal import SmallSignalResult, analyse
from simcore.system import DynamicSystem
from simcore.trajectory import Trajectory, TrajectoryRecorder


@dataclass(frozen=True)
class Scenario:
    """Everything one batched run needs; ``gsc`` matrices broadcast to ``(B, n_gsc, 2, 2)``.

    With ``machines`` set the generators are synchronous machines instead (``gsc`` unused)."""

    case: Case
    gsc: GSCSpec | None
    B: int = 1
    events: tuple[Event, ...] = ()
    integrator: IntegratorOptions = field(default_factory=IntegratorOptions)
    criteria: CriteriaOptions = field(default_factory=CriteriaOptions)
    weights: MetricWeights = field(default_factory=MetricWeights)
    load_model: str = "p"
    infinite_buses: tuple[int, ...] = ()
    screen_eigen: bool = False  # skip the time domain where criterion 2 or 3 already fails
    machines: MachineSpec | None = None
    modes: str = "criteria"  # "criteria": smallsignal method "auto"; "all": "dense"
    participation: bool = True  # sparse method: participation factors of the rightmost modes
    static_generators: tuple[int, ...] = ()  # positions in case.generators: constant P + jQ
    fleet: FleetSpec | None = None  # which units become GSC converters (mixed fleets)
    grid_code: GridCode = field(default_factory=GridCode)  # bands of the grid-code checks
    monitor_buses: tuple[int, ...] | None = None  # bus numbers; None: one per area
    monitor_units: tuple[int, ...] | None = None  # generator bus numbers; None: all if <= 10

    @property
    def t_disturbance(self) -> float:
        return min((ev.time for ev in self.events), default=0.0)


COI_COLUMNS = ("nadir_hz", "final_hz", "rocof_hz_s")  # as coi_<key> in RunResult.table()


@dataclass(frozen=True)
class RunResult:
    scenario: Scenario
    power_flow: PowerFlowResult
    system: DynamicSystem
    small_signal: SmallSignalResult
    integration: IntegrationResult
    verdict: Verdict
    mu: dict  # {"per_bus": {key: (B, k)}, "total": {key: (B,)}}
    metrics: dict[str, np.ndarray]  # (B,) each
    gen_buses: list[int]  # bus numbers of the converters or machines (mu per bus order)
    trajectory: Trajectory | None
    wall_s: dict[str, float]
    simulated: np.ndarray  # (B,) bool: False where eigen screening skipped the time domain
    coi: dict = field(default_factory=dict)  # (B,) arrays, see simcore.coi.coi_summary
    grid_code: dict = field(default_factory=dict)  # {check: {key: (B,)}}, simcore.gridcode
    power_balance: dict = field(default_factory=dict)  # (B,) arrays, simcore.powerbalance
    series: dict = field(default_factory=dict)  # "t" (T,), "omega_coi" (B, T); with a
    # trajectory also "p_gsc", "q_gsc" (B, T), "p_gen", "q_gen" (B, T, k) at "unit_buses"
    monitored: dict = field(default_factory=dict)  # "buses", "unit_buses": bus numbers

    def table(self) -> pd.DataFrame:
        """One row per realisation: criteria, verdict, eigen summary, mu and metrics."""
        v, ss = self.verdict, self.small_signal
        lam = ss.eigenvalues
        with np.errstate(invalid="ignore"):
            fastest_decay = np.nanmax(np.where(np.isnan(lam), np.nan, -lam.real), axis=1)
            fastest_osc = np.nanmax(np.where(np.isnan(lam), np.nan, np.abs(lam.imag)), axis=1)
        cols = {name: getattr(v, name) for name in ("eig_stable", "eig_fast_ok")}
        for name in ("cf_settled", "sim_ok", "limits_ok"):  # unknown where not simulated
            cols[name] = pd.array(np.where(self.simulated, getattr(v, name), False),
                                  dtype="boolean")
            cols[name][~self.simulated] = pd.NA
        cols.update({
            "simulated": self.simulated,
            "failure_reason": v.failure_reason.astype(str),
            "stable": v.stable,
            "paper_stable": v.paper_stable,
            "max_real_eig": ss.max_real,
            "fastest_decay": fastest_decay,
            "fastest_oscillation": fastest_osc,
        })
        cols.update({f"mu_{k}": val for k, val in self.mu["total"].items()})
        cols.update(self.metrics)
        cols.update(self.extra_columns())
        return pd.DataFrame(cols)

    def extra_columns(self) -> dict[str, np.ndarray]:
        """The CoI columns of :meth:`table`: ``coi_nadir_hz``, ``coi_final_hz``,
        ``coi_rocof_hz_s`` (NaN where the time domain has no value). The grid-code checks and
        the power balance stay in :attr:`grid_code` and :attr:`power_balance`."""
        if not self.coi:
            return {}
        return {f"coi_{k}": self.coi[k] for k in COI_COLUMNS}


class ProgressObserver:
    """Calls ``on_progress(simulated)`` at the start and after every accepted step, with the
    realisations of the batch simulated so far: ``(B,)`` those that failed or are skipped
    count whole, the others by the share of ``t_end`` integrated (a float in ``[0, B]``)."""

    def __init__(self, t_end: float, on_progress: Callable[[float], None]) -> None:
        self.t_end, self.on_progress = t_end, on_progress

    def start(self, t: float, z: np.ndarray, offset: np.ndarray) -> None:
        self.on_progress(0.0)

    def step(self, t0: float, t1: float, z0: np.ndarray, z1: np.ndarray, offset: np.ndarray,
             alive: np.ndarray) -> None:
        n_alive = int(np.count_nonzero(alive))
        self.on_progress(alive.size - n_alive + n_alive * min(1.0, t1 / self.t_end))


def simulate(scenario: Scenario, record: bool | list[str] = True,
             pf: PowerFlowResult | None = None,
             on_progress: Callable[[float], None] | None = None) -> RunResult:
    """Run ``scenario``. ``record``: ``True`` keeps the trajectory of every variable, a list of
    names (``layout.state_names`` / ``algeb_names``, e.g. ``["v_5", "gsc_1.omega"]``) keeps
    those, ``False`` none (campaigns: the metrics are computed on the fly). ``on_progress``:
    called during the time-domain run with the realisations simulated so far (see
    :class:`ProgressObserver`).

    With ``scenario.screen_eigen`` the realisations that fail criterion 2 or 3 are not
    simulated: their verdict (unstable) is the same, their time-domain results are NA/NaN."""
    walls: dict[str, float] = {}
    t0 = time.perf_counter()
    pf = pf or solve_power_flow(scenario.case)
    system = build_system(scenario.case, scenario.gsc, B=scenario.B, pf=pf,
                          load_model=scenario.load_model,
                          infinite_buses=scenario.infinite_buses,
                          machines=scenario.machines,
                          static_generators=scenario.static_generators,
                          fleet=scenario.fleet)
    walls["setup"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ss = analyse(system, method="dense" if scenario.modes == "all" else "auto",
                 vectors=scenario.participation)
    walls["eigen"] = time.perf_counter() - t0
    lay = system.layout
    gen = Generators.of(system)
    t_d = scenario.t_disturbance
    acc = MetricsAccumulator(lay, gen.bus_pos, system.omega_b, scenario.case.f_hz, t_d)
    opt = scenario.integrator
    window = SettlingWindow(gen.omega_cols if gen.rho_cols is None else gen.rho_cols,
                            gen.omega_cols, opt.t_end - scenario.criteria.window_s)
    coi = coi_weights(system)
    coi_rec = CoiRecorder(coi)
    balance = PowerBalance(system, pf.gen_p)
    observers = [acc, window, coi_rec, balance]
    recorder = powers = None
    monitored = _monitored(scenario, pf)
    if record:
        powers = PowerRecorder(system, np.array([scenario.case.bus_index(b) for b in
                                                 monitored["unit_buses"]], dtype=int))
        observers.append(powers)
        all_names = lay.state_names + lay.algeb_names
        names = all_names if record is True else list(record)
        position = {n: k for k, n in reversed(list(enumerate(all_names)))}  # first, as index
        unknown = [n for n in names if n not in position]
        if unknown:
            raise ValueError(f"record: {len(unknown)} unknown variables, e.g. {unknown[:5]} "
                             f"(the system has {len(all_names)}, e.g. {all_names[:5]})")
        cols = np.array([position[n] for n in names], dtype=int)
        recorder = TrajectoryRecorder(cols, names, system.angle_vector() > 0)
        observers.append(recorder)
    t0 = time.perf_counter()
    simulated = np.ones(scenario.B, dtype=bool)
    if scenario.screen_eigen:
        eig_stable, eig_fast = eigen_criteria(ss.eigenvalues, scenario.criteria.t_min)
        simulated = eig_stable & eig_fast
    if on_progress is not None:
        observers.append(ProgressObserver(opt.t_end, on_progress))
    integ = TrapezoidIntegrator(system, opt).run(list(scenario.events), observers,
                                                 skip=~simulated)
    walls["simulation"] = time.perf_counter() - t0
    failed = integ.failed & simulated
    in_service = gen.status > 0
    rho_dev, omega_dev = window.deviations()
    if gen.rho_cols is None:  # machines: criterion 1 on the rotor speed alone
        rho_dev = np.zeros_like(omega_dev)
    elif gen.has_rho is not None:  # mixed fleet: rho of the converters only
        rho_dev = np.where(gen.has_rho, rho_dev, 0.0)
    z = integ.z
    omega_final = z[:, gen.omega_cols]
    verdict = judge(scenario.criteria, rho_dev, omega_dev, in_service, ss.eigenvalues,
                    failed, integ.reason, omega_final, z[:, lay.v_col(np.arange(lay.n_bus))],
                    simulated)
    mu = acc.mu(in_service, scenario.weights)
    no_value = integ.failed  # numerically failed or not simulated
    nan_if_failed = lambda a: np.where(no_value, np.nan, a)  # noqa: E731
    mu = {"per_bus": {k: np.where(no_value[:, None], np.nan, v) for k, v in
                      mu["per_bus"].items()},
          "total": {k: nan_if_failed(v) for k, v in mu["total"].items()}}
    metrics = {
        "final_frequency": nan_if_failed(coi.frequency(z[:, coi.omega_cols])),
        "frequency_nadir": nan_if_failed(acc.nadir),
        "frequency_zenith": nan_if_failed(acc.zenith),
        "max_rocof_hz_s": nan_if_failed(acc.rocof),
        "min_voltage": nan_if_failed(acc.v_min),
        "max_voltage": nan_if_failed(acc.v_max),
    }
    case = scenario.case
    t_series, omega_coi = coi_rec.series()
    coi_out = coi_summary(t_series, omega_coi, case.f_hz, t_d,
                          scenario.grid_code.rocof_window_s)
    coi_out = {k: nan_if_failed(v) for k, v in coi_out.items()}
    grid = grid_code_results(scenario.grid_code, case.f_hz, coi_out, acc,
                             np.array([b.base_kv for b in case.buses]),
                             np.array(case.bus_numbers))
    grid = {c: {k: _nan_if(no_value, v) for k, v in d.items()} for c, d in grid.items()}
    bal = {k: _nan_if(no_value, v) for k, v in balance.result(z, case.base_mva).items()}
    series = {"t": t_series, "omega_coi": omega_coi}
    if powers is not None:
        series.update(powers.series())
    return RunResult(
        scenario, pf, system, ss, integ, verdict, mu, metrics,
        [scenario.case.buses[k].number for k in gen.bus_pos],
        recorder.result() if recorder else None, walls, simulated,
        coi_out, grid, bal, series, monitored,
    )


def _nan_if(no_value: np.ndarray, a: np.ndarray) -> np.ndarray:
    """NaN where ``no_value`` for float arrays; boolean and integer arrays unchanged."""
    return a if a.dtype.kind in "bi" else np.where(no_value, np.nan, a)


MONITORED_UNITS_MAX = 10  # without monitor_units, every generator bus up to this many


def _monitored(scenario: Scenario, pf: PowerFlowResult) -> dict[str, list[int]]:
    """The representative buses and the generator buses whose P, Q are recorded."""
    case = scenario.case
    numbers = set(case.bus_numbers)
    for name in ("monitor_buses", "monitor_units"):
        unknown = [b for b in getattr(scenario, name) or () if b not in numbers]
        if unknown:
            raise ValueError(f"{name}: buses {unknown} are not in case {case.name!r}")
    buses = (list(scenario.monitor_buses) if scenario.monitor_buses is not None
             else representative_buses(case, pf.gen_p))
    gen_buses = list(dict.fromkeys(g.bus for g in case.generators))
    if scenario.monitor_units is not None:
        missing = [b for b in scenario.monitor_units if b not in gen_buses]
        if missing:
            raise ValueError(f"monitor_units: buses {missing} have no generator")
        units = list(scenario.monitor_units)
    else:
        units = gen_buses if len(gen_buses) <= MONITORED_UNITS_MAX else []
    return {"buses": buses, "unit_buses": units}


@dataclass(frozen=True)
class Generators:
    """The generating units of a system as the criteria and metrics see them: GSC converters
    (internal ``rho, omega``) or synchronous machines (rotor speed ``omega``, no ``rho``).
    Static generators (constant ``P + jQ``) have no frequency and are not among them; a
    tripped unit (``status`` 0, :class:`simcore.events.GeneratorTrip`) stays listed but
    leaves the criteria and ``mu``. The centre-of-inertia weights are simcore.coi's."""

    bus_pos: np.ndarray  # (n,)
    omega_cols: np.ndarray  # (n,) global columns of the frequency (pu)
    rho_cols: np.ndarray | None  # (n,) or None (machines)
    units: tuple = ()  # the models, in order; their ``status`` is read live (events change it)
    gsc: object | None = None
    has_rho: np.ndarray | None = None  # (n,) bool, mixed fleets: True for the converters

    @property
    def status(self) -> np.ndarray:
        """``(B, n)``: 1 in service, 0 once tripped, as the models hold it now."""
        if len(self.units) == 1:
            return self.units[0].status
        return np.concatenate([m.status for m in self.units], axis=1)

    @staticmethod
    def of(system: DynamicSystem) -> Generators:
        ms = machine_models(system)
        if system.has_model("gsc") and ms:  # mixed fleet: the converters first
            g = system.model("gsc")
            omega = np.concatenate([g.x_idx[:, 3], *[m.col("omega") for m in ms]])
            return Generators(
                np.concatenate([g.bus_pos, *[m.bus_pos for m in ms]]), omega,
                np.concatenate([g.x_idx[:, 2], *[m.col("omega") for m in ms]]),
                (g, *ms), gsc=g, has_rho=np.arange(omega.size) < g.n)
        if system.has_model("gsc"):
            g = system.model("gsc")
            return Generators(g.bus_pos, g.x_idx[:, 3], g.x_idx[:, 2], (g,), gsc=g)
        if not ms:
            raise ValueError("system: neither GSC converters nor synchronous machines")
        return Generators(
            np.concatenate([m.bus_pos for m in ms]),
            np.concatenate([m.col("omega") for m in ms]),
            None,
            tuple(ms),
        )
