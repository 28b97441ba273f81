"""The ``generator_trip`` contingency of campaign specs: validation against the grid and a run
through the chunk path (``campaigns.chunk``)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from campaigns.chunk import build_events, prepare, run_chunk
from campaigns.spec import CampaignSpec, GeneratorTripSpec, format_validation_error, load_spec
from simcore.events import GeneratorTrip

SHORT = {"t_end": 3.0}


def spec(*events: dict, **over) -> CampaignSpec:
    return load_spec({
        "name": "trips",
        "gsc": {"preset": "vsm"},
        "parameters": [{"name": "D22", "distribution": "values", "values": [20.0, 30.0]}],
        "contingency": list(events),
        "simulation": SHORT,
        "n_realisations": 4,
        "seed": 0,
        **over,
    })


def rejected(*events: dict) -> str:
    with pytest.raises(ValidationError) as exc:
        spec(*events)
    return format_validation_error(exc.value)


def test_generator_trip_fields():
    s = spec({"type": "generator_trip", "bus": 3})
    ev = s.contingency[0]
    assert isinstance(ev, GeneratorTripSpec)
    assert (ev.bus, ev.id, ev.time) == (3, None, 1.0)
    # a numeric ID (YAML `id: 1`) is text like PSS/E's; wscc9 has no IDs, so it is refused
    text = rejected({"type": "generator_trip", "bus": 3, "id": 1})
    assert "contingency[0].id: no generator with ID '1' at bus 3" in text


@pytest.mark.parametrize(
    ("event", "needle"),
    [
        ({"type": "generator_trip", "bus": 5}, "contingency[0].bus: bus 5 has no generator"),
        ({"type": "generator_trip", "bus": 42}, "contingency[0].bus: 42 is not a bus of case"),
        ({"type": "generator_trip", "bus": 3, "time": 4.0}, "contingency[0].time"),
        ({"type": "generator_trip"}, "contingency.0.generator_trip.bus"),
        ({"type": "generator_trip", "bus": 3, "id": True}, "contingency.0.generator_trip.id"),
    ],
)
def test_generator_trip_is_checked_against_the_grid(event, needle):
    assert needle in rejected(event)


def test_a_chunk_with_a_generator_trip_runs():
    """Through campaigns.chunk: the trip of the converter at bus 3 gives the same table as the
    existing device_trip of that converter; the droop shares the lost 85 MW."""
    s = spec({"type": "generator_trip", "bus": 3, "time": 1.0})
    ctx = prepare(s)
    assert build_events(s, ctx, None) == (GeneratorTrip(1.0, 3, None),)
    tab = run_chunk(s, ctx, range(4))
    assert len(tab) == 4 and tab["sim_ok"].all() and tab["eig_stable"].all()
    assert tab["sign"].isna().all()  # no load step
    assert (tab["final_frequency"] < 1.0 - 1e-3).all()
    ref = run_chunk(spec({"type": "device_trip", "device": 3, "time": 1.0}), ctx, range(4))
    for col in ("final_frequency", "frequency_nadir", "mu_ts", "min_voltage"):
        np.testing.assert_array_equal(tab[col].to_numpy(), ref[col].to_numpy())
    # a larger droop gain (D22 = 30) gives a smaller frequency drop
    by_d = tab.groupby("D22")["final_frequency"].mean()
    assert by_d[30.0] > by_d[20.0]
