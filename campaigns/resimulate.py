"""Re-simulation of one stored realisation (the best configuration of a campaign), with its
trajectories, for the report and the dashboard."""

from __future__ import annotations

import numpy as np
import pandas as pd

from campaigns.analysis import top_configurations
from campaigns.sampling import parameter_arrays
from campaigns.spec import CampaignSpec


def resimulate(spec: CampaignSpec, row: pd.DataFrame, resolver=None) -> dict:
    """Simulate the realisation in ``row`` (one row of the results table) again, with the full
    trajectory: ``{"t": [...], "omega": {bus: [...]}, "v": {bus: [...]}, "configuration": {..},
    "eigenvalues": {"re": [...], "im": [...]}}`` (internal converter frequency in pu and
    terminal voltage in pu, per converter bus; the small-signal eigenvalues in 1/s, the
    structural zero mode removed)."""
    # the simulator (numba) is imported here, not with the readers of results (REST service)
    from campaigns.chunk import build_events, prepare, scenario_options
    from simcore.build import GSCSpec
    from simcore.run import Scenario, simulate

    if len(row) != 1:
        raise ValueError(f"row: one realisation expected, got {len(row)} rows")
    context = prepare(spec, resolver)
    M, D, K, dual = parameter_arrays(spec, row, context.n_gsc, context.gsc_buses,
                                     base=context.base)
    options = scenario_options(spec) | {"screen_eigen": False}
    scenario = Scenario(context.case, GSCSpec(M, D, K, dual, dual_sign=spec.gsc.sign), B=1,
                        events=build_events(spec, context, row), **options)
    result = simulate(scenario, record=True, pf=context.pf)
    tr = result.trajectory
    gsc = result.system.model("gsc")
    omega = {bus: tr.values[0, :, gsc.x_idx[k, 3]].tolist() for k, bus in
             enumerate(result.gen_buses)}
    v = {bus: tr.column(f"v_{bus}")[0].tolist() for bus in result.gen_buses}
    config = {col: float(row[col].iloc[0]) for col in spec.draw_columns if col in row}
    config |= {"index": int(row["index"].iloc[0]),
               "mu_ts": float(result.mu["total"]["ts"][0]),
               "stable": bool(result.verdict.stable[0])}
    lam = result.small_signal.eigenvalues[0]
    lam = lam[np.isfinite(lam)]
    eig = {"re": lam.real.tolist(), "im": lam.imag.tolist()}
    return {"t": np.asarray(tr.t).tolist(), "omega": omega, "v": v, "configuration": config,
            "eigenvalues": eig}


def resimulate_best(spec: CampaignSpec, df: pd.DataFrame, resolver=None, rank: int = 1):
    """:func:`resimulate` of the ``rank``-th best stable realisation; ``None`` if there is none."""
    top = top_configurations(df, n=rank)
    if len(top) < rank:
        return None
    index = int(top.iloc[rank - 1]["index"])
    return resimulate(spec, df[df["index"] == index], resolver)
