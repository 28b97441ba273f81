"""Parameter matching (the paper's Sec. IV): scale the converters' ``M, D, K`` so that the
initial RoCoF and the steady-state frequency and voltage are comparable with the sm base.

Three quantities, each measured on the simulator the same way for the base and the probes
(:func:`quantities`):

- ``rocof``: the initial RoCoF of the CoI frequency, ``(f(t_d + W) - f(t_d+)) / W`` in Hz/s
  (``W`` the grid code's RoCoF window, default 0.5 s);
- ``frequency``: the steady-state CoI frequency deviation ``f(t_f) - f_n`` in Hz;
- ``voltage``: the steady-state deviation of the representative buses' voltages, the mean
  of ``v(t_f) - v(0)`` in pu.

``steady-state`` scales ``D`` (the whole matrix) to match the frequency, then ``K`` to match
the voltage; ``rocof`` then scales ``M`` (its first window also depends on ``D``). Each is a
one-dimensional root search in ``x = log10(scale)`` on ``[-2, 2]`` (the presets' sampling
range): the first probe is the proportional prediction (each quantity roughly inverse to its
matrix), the bracket is widened geometrically until the sign changes, then
:func:`scipy.optimize.brentq` finishes. Where no bracket exists (the quantity does not react,
or cannot reach the target in the range, e.g. the dual VSM's frequency) the scale stays 1
and the record says why. The probes skip the eigenvalues (only the time domain is needed);
the steady-state probes run to ``match_t_end`` (default the study's ``t_end``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from simcore.build import build_system
from simcore.coi import CoiRecorder, coi_weights, right_continuous
from simcore.integrate import TrapezoidIntegrator
from simcore.run import Scenario

X_RANGE = (-2.0, 2.0)  # log10 of the scale factors
XTOL = 0.005  # log10: 1.2 % in the scale
RTOL = 0.01  # relative tolerance on the quantity for an early "matched"
MAX_WIDEN = 4
QUANTITY_MATRIX = {"frequency": "D", "voltage": "K", "rocof": "M"}
UNITS = {"rocof": "Hz/s", "frequency": "Hz", "voltage": "pu"}


@dataclass(frozen=True)
class Quantities:
    """The matched quantities of one run (NaN where the run cannot give them)."""

    rocof: float  # Hz/s, initial, signed
    frequency: float  # Hz, f(t_f) - f_n
    voltage: float  # pu, mean over the representative buses of v(t_f) - v(0)
    failed: bool = False
    fail_time: float = math.nan

    def to_dict(self) -> dict:
        return {"rocof_hz_s": self.rocof, "frequency_dev_hz": self.frequency,
                "voltage_dev_pu": self.voltage}


def quantities(t: np.ndarray, omega_coi: np.ndarray, f_n: float, t_d: float, window_s: float,
               v0: np.ndarray, vf: np.ndarray, failed: bool = False,
               fail_time: float = math.nan) -> Quantities:
    """From a CoI series ``t (T,)``, ``omega_coi (T,)`` (pu) and the monitored voltages at the
    start ``v0 (k,)`` and the end ``vf (k,)`` (pu). A failed run keeps its RoCoF if its first
    window lies before the failure; its steady state is NaN."""
    tt, om = right_continuous(np.asarray(t, float), np.asarray(omega_coi, float)[None, :])
    f = f_n * om[0]
    i0 = int(np.searchsorted(tt, t_d - 1e-9))
    rocof = math.nan
    end = t_d + window_s
    if i0 < tt.size and tt[-1] >= end - 1e-9 and (not failed or fail_time > end):
        rocof = float((np.interp(end, tt, f) - f[i0]) / window_s)
    if failed:
        return Quantities(rocof, math.nan, math.nan, True, fail_time)
    return Quantities(rocof, float(f[-1] - f_n), float(np.mean(vf - v0)), False)


def probe(scenario: Scenario, pf, monitor_pos: np.ndarray) -> Quantities:
    """Run ``scenario`` (B = 1) in the time domain only and measure :class:`Quantities`."""
    system = build_system(scenario.case, scenario.gsc, B=1, pf=pf,
                          load_model=scenario.load_model, machines=scenario.machines,
                          static_generators=scenario.static_generators, fleet=scenario.fleet)
    rec = CoiRecorder(coi_weights(system))
    integ = TrapezoidIntegrator(system, scenario.integrator).run(list(scenario.events), [rec])
    t, om = rec.series()
    lay = system.layout
    vf = integ.z[0, lay.v_col(monitor_pos)]
    v0 = np.asarray(pf.v)[monitor_pos]
    return quantities(t, om[0], scenario.case.f_hz, scenario.t_disturbance,
                      scenario.grid_code.rocof_window_s, v0, vf, bool(integ.failed[0]),
                      float(integ.fail_time[0]))


@dataclass
class Search:
    """One root search's record (JSON-ready with :meth:`to_dict`)."""

    quantity: str
    target: float
    status: str = "not_run"
    scale: float = 1.0
    achieved: float = math.nan
    reason: str = ""
    evaluations: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "matrix": QUANTITY_MATRIX[self.quantity],
                "unit": UNITS[self.quantity], "target": self.target, "status": self.status,
                "scale": self.scale, "achieved": self.achieved, "reason": self.reason,
                "evaluations": self.evaluations}


def match_scale(measure: Callable[[float], float], target: float, quantity: str,
                x_range: tuple[float, float] = X_RANGE) -> Search:
    """Root of ``measure(scale) - target`` over ``scale = 10**x``, ``x`` in ``x_range``:
    the proportional first guess, a widened bracket, then brentq. ``measure`` may return NaN
    (a failed probe): such a point never closes a bracket."""
    rec = Search(quantity, float(target))
    if not math.isfinite(target) or target == 0.0:
        rec.status, rec.reason = "skipped", f"the sm base gives no usable target ({target})"
        return rec
    cache: dict[float, float] = {}

    def g(x: float) -> float:
        x = float(x)
        if x not in cache:
            t0 = time.perf_counter()
            value = float(measure(10.0 ** x))
            cache[x] = value
            rec.evaluations.append({"scale": 10.0 ** x, "value": value,
                                    "wall_s": time.perf_counter() - t0})
        return cache[x] - target

    def close(x: float) -> bool:
        r = g(x)
        return math.isfinite(r) and abs(r) <= RTOL * abs(target)

    lo, hi = x_range
    if close(0.0):
        rec.status, rec.scale, rec.achieved = "matched", 1.0, cache[0.0]
        return rec
    g0 = g(0.0)
    if not math.isfinite(g0):
        rec.status, rec.reason = "not_matched", "the probe with the base values failed"
        return rec
    ratio = cache[0.0] / target
    step = math.log10(ratio) if ratio > 0 else (1.0 if g0 * target > 0 else -1.0)
    step = step if abs(step) >= 0.05 else math.copysign(0.05, step)
    prev, bracket, why = 0.0, None, ""
    for k in range(MAX_WIDEN + 1):
        x = float(np.clip(step * 2.0 ** k, lo, hi))
        if x == prev:
            why = "the search reached the end of the range"
            break
        if close(x):
            rec.status, rec.scale, rec.achieved = "matched", 10.0 ** x, cache[x]
            return rec
        gx = g(x)
        if not math.isfinite(gx):
            why = f"the probe at scale {10 ** x:.4g} failed"
            break
        if gx * g(prev) < 0:
            bracket = (min(prev, x), max(prev, x))
            break
        prev = x
    if bracket is None:
        best = min(((abs(v - target), k) for k, v in cache.items() if math.isfinite(v)),
                   default=(math.nan, 0.0))
        rec.status = "not_bracketed"
        rec.reason = (f"no scale of {QUANTITY_MATRIX[quantity]} in [{10 ** lo:g}, {10 ** hi:g}]"
                      f" was found to reach {quantity} = {target:.6g} {UNITS[quantity]} "
                      f"({why or 'no sign change'}); closest {cache[best[1]]:.6g} at scale "
                      f"{10 ** best[1]:.4g}; the base value is kept")
        rec.achieved = cache[0.0]
        return rec
    root = float(brentq(g, *bracket, xtol=XTOL, maxiter=30))
    g(root)
    rec.status, rec.scale, rec.achieved = "matched", 10.0 ** root, cache[root]
    return rec


def target_notes(sm_row: dict, max_real_eig: float, q: Quantities) -> dict[str, str]:
    """Why a quantity of the sm base cannot be a target (empty where all can)."""
    notes = {}
    if q.failed:
        why = f"the sm base failed at t = {q.fail_time:.3f} s before reaching a steady state"
        notes["frequency"] = notes["voltage"] = why
        if not math.isfinite(q.rocof):
            notes["rocof"] = why + " and before the end of the first RoCoF window"
    elif not sm_row["criteria"]["eig_stable"]:
        why = (f"the sm base is small-signal unstable (max Re(lambda) = {max_real_eig:.4g} "
               "1/s): its final state is not a steady state; only the initial (pre-"
               "instability) RoCoF window is matched")
        notes["frequency"] = notes["voltage"] = why
    return notes


def match_converters(run_probe: Callable[[object, float | None], Quantities], base,
                     targets: Quantities, notes: dict[str, str], match: tuple[str, ...],
                     short_t_end: float, ss_t_end: float | None) -> tuple[object, dict]:
    """Scale ``base`` (a :class:`campaigns.study.scenarios.ConverterParams`) per ``match``;
    ``run_probe(params, t_end)`` runs one probe. Returns the matched parameters and the
    record (JSON-ready)."""
    scales = {"M": 1.0, "D": 1.0, "K": 1.0}
    searches = []

    def params():
        return base.scaled(scales["M"], scales["D"], scales["K"])

    order = []
    if "steady-state" in match:
        order += [("frequency", ss_t_end), ("voltage", ss_t_end)]
    if "rocof" in match:
        order.append(("rocof", short_t_end))
    for quantity, t_end in order:
        matrix = QUANTITY_MATRIX[quantity]
        if quantity in notes:
            searches.append(Search(quantity, getattr(targets, quantity), "skipped",
                                   reason=notes[quantity]))
            continue

        def measure(s: float, quantity=quantity, matrix=matrix, t_end=t_end) -> float:
            trial = dict(scales, **{matrix: s})
            return getattr(run_probe(base.scaled(trial["M"], trial["D"], trial["K"]), t_end),
                           quantity)

        rec = match_scale(measure, getattr(targets, quantity), quantity)
        if rec.status == "matched":
            scales[matrix] = rec.scale
        searches.append(rec)
    out = {"scales": dict(scales), "searches": [s.to_dict() for s in searches],
           "targets": targets.to_dict()}
    return params(), out
