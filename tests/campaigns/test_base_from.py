"""gsc.base_from: a campaign starts from the top-ranked configuration of a stored one."""

import numpy as np
import pytest

from campaigns.chunk import prepare, run_chunk
from campaigns.orchestrate import _chunk_counts, store_resolver, submit_campaign
from campaigns.resimulate import resimulate_best
from campaigns.spec import SpecError, load_spec, spec_from_preset
from storage import Store


def _stored_campaign(tmp_path):
    """A finished 24-realisation VSM campaign over ranges around stable values, its chunks run
    in-process (no cluster needed)."""
    store = Store.open(tmp_path)
    ranges = {"M22": (5, 20), "D22": (10, 40), "D11": (0.5, 2), "K11": (10, 40)}
    params = [{"name": k, "distribution": "log_uniform", "low": lo, "high": hi}
              for k, (lo, hi) in ranges.items()]
    spec = spec_from_preset("vsm", n_realisations=24, seed=3, chunk_size=12, parameters=params,
                            simulation={"t_end": 3.0},
                            criteria={"eps_rho": 1e-3, "eps_omega": 1e-3})
    rec = submit_campaign(store, spec, code_version="test")
    context = prepare(spec)
    store.set_state(rec.id, "running")
    for index in range(rec.n_chunks):
        df = run_chunk(spec, context, list(rec.chunk_range(index)))
        store.write_chunk(rec.id, index, df)
        store.record_chunk(rec.id, index, wall_s=1.0, **_chunk_counts(df))
    store.set_state(rec.id, "completed")
    return store, spec, rec


def test_base_from_takes_the_ranked_configuration(tmp_path):
    store, spec, rec = _stored_campaign(tmp_path)
    df = store.read_results(rec.id)
    ranked = df[df["stable"]].sort_values(["mu_ts", "index"])
    assert len(ranked) >= 2
    raw = spec.model_dump(mode="json") | {"name": "follow-up"}
    for rank in (1, 2):
        raw["gsc"] = {"base_from": {"campaign": rec.id, "rank": rank}}
        follow = load_spec(raw)
        context = prepare(follow, store_resolver(store))
        best = ranked.iloc[rank - 1]
        for m, i, j, col in (("M", 1, 1, "M22"), ("D", 1, 1, "D22"), ("D", 0, 0, "D11"),
                             ("K", 0, 0, "K11")):
            np.testing.assert_allclose(getattr(context, m)[:, i, j], best[col])


def test_base_from_errors_name_the_field(tmp_path):
    store, spec, rec = _stored_campaign(tmp_path)
    raw = spec.model_dump(mode="json") | {"name": "follow-up"}
    raw["gsc"] = {"base_from": {"campaign": rec.id, "rank": 10_000}}
    with pytest.raises(SpecError, match=r"base_from\.rank"):
        prepare(load_spec(raw), store_resolver(store))
    raw["gsc"] = {"base_from": {"campaign": "0" * 32, "rank": 1}}
    with pytest.raises(SpecError, match=r"base_from\.campaign"):
        prepare(load_spec(raw), store_resolver(store))


def test_resimulation_of_the_best_configuration_matches_its_row(tmp_path):
    """The report's trajectories re-run the best stored realisation: same mu_ts, same verdict."""
    store, spec, rec = _stored_campaign(tmp_path)
    df = store.read_results(rec.id)
    best = resimulate_best(spec, df)
    row = df[df["index"] == best["configuration"]["index"]].iloc[0]
    assert best["configuration"]["stable"] and bool(row["stable"])
    np.testing.assert_allclose(best["configuration"]["mu_ts"], row["mu_ts"], rtol=1e-9)
    assert set(best["omega"]) == {"1", "2", "3"} and set(best["v"]) == {"1", "2", "3"}
    assert len(best["t"]) == len(best["omega"]["1"]) == len(best["v"]["3"])
    assert best["t"][-1] == spec.simulation.t_end
