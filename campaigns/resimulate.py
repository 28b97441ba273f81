"""Re-simulation of one stored realisation (the best configuration of a campaign), with its
trajectories, for the report and the dashboard."""

from __future__ import annotations

import numpy as np
import pandas as pd

from campaigns.analysis import top_configurations
from campaigns.sampling import parameter_arrays
from campaigns.spec import CampaignSpec

SHOWN_CONVERTERS_MAX = 12  # converter trajectories in a realisation view (the largest ones)


def resimulate(spec: CampaignSpec, row: pd.DataFrame, resolver=None) -> dict:
    """Simulate the realisation in ``row`` (one row of the results table) again, with the full
    trajectory: ``{"t": [...], "omega": {unit: [...]}, "v": {unit: [...]}, "omega_coi": [...],
    "converters_total": n, "configuration": {..}, "eigenvalues": {"re": [...], "im": [...]}}``
    (internal converter frequency and terminal voltage in pu of :func:`shown_converters`, keyed
    by bus number, or ``BUS_ID`` where a bus has several units; the centre-of-inertia
    frequency in pu; the small-signal eigenvalues in 1/s, the structural zero mode removed)."""
    # the simulator (numba) is imported here, not with the readers of results (REST service)
    from campaigns.chunk import build_events, gsc_spec, prepare, scenario_options
    from simcore.run import Scenario, simulate

    if len(row) != 1:
        raise ValueError(f"row: one realisation expected, got {len(row)} rows")
    context = prepare(spec, resolver)
    M, D, K, dual = parameter_arrays(spec, row, context.n_gsc, context.gsc_buses,
                                     base=context.base)
    options = scenario_options(spec) | {"screen_eigen": False}
    scenario = Scenario(context.case, gsc_spec(spec, M, D, K, dual), B=1,
                        events=build_events(spec, context, row),
                        static_generators=context.imports, fleet=context.fleet, **options)
    result = simulate(scenario, record=True, pf=context.pf)
    tr = result.trajectory
    gsc = result.system.model("gsc")
    shown = shown_converters(gsc.scale)
    numbers = context.case.bus_numbers
    omega, v = {}, {}
    for k in shown:
        key = gsc.labels[k].removeprefix("gsc_")  # the bus, or BUS_ID where a bus has several
        omega[key] = tr.values[0, :, gsc.x_idx[k, 3]].tolist()
        v[key] = tr.column(f"v_{numbers[gsc.bus_pos[k]]}")[0].tolist()
    config = {col: float(row[col].iloc[0]) for col in spec.draw_columns if col in row}
    config |= {"index": int(row["index"].iloc[0]),
               "mu_ts": float(result.mu["total"]["ts"][0]),
               "stable": bool(result.verdict.stable[0])}
    lam = result.small_signal.eigenvalues[0]
    lam = lam[np.isfinite(lam)]
    eig = {"re": lam.real.tolist(), "im": lam.imag.tolist()}
    return {"t": np.asarray(tr.t).tolist(), "omega": omega, "v": v,  # series: tr's times
            "omega_coi": result.series["omega_coi"][0].tolist(), "converters_total": gsc.n,
            "configuration": config, "eigenvalues": eig}


def shown_converters(rating: np.ndarray, most: int = SHOWN_CONVERTERS_MAX) -> list[int]:
    """Positions of the converters whose trajectories a realisation view shows: every one up
    to ``most``, else the ``most`` largest by ``rating``, in their order in the system."""
    rating = np.asarray(rating, dtype=float)
    if rating.size <= most:
        return list(range(rating.size))
    return sorted(int(k) for k in np.argsort(-rating, kind="stable")[:most])


def resimulate_best(spec: CampaignSpec, df: pd.DataFrame, resolver=None, rank: int = 1):
    """:func:`resimulate` of the ``rank``-th best stable realisation; ``None`` if there is none."""
    top = top_configurations(df, n=rank)
    if len(top) < rank:
        return None
    index = int(top.iloc[rank - 1]["index"])
    return resimulate(spec, df[df["index"] == index], resolver)
