"""Campaign specs with a mixed fleet (``grid.replace``) and the study's events
(``import_trip``, ``largest_infeed_trip``): validation, hashing, and a chunk that runs."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from campaigns.chunk import build_events, prepare, run_chunk
from campaigns.spec import CampaignSpec, format_validation_error, load_spec, spec_hash
from simcore.events import GeneratorTrip, ImportTrip


def spec(grid: dict | None = None, events: list | None = None, **over) -> CampaignSpec:
    return load_spec({
        "name": "fleet",
        "grid": {"case": "wscc9", **(grid or {})},
        "gsc": {"preset": "vsm"},
        "parameters": [{"name": "D22", "distribution": "values", "values": [20.0, 30.0]}],
        "contingency": events if events is not None else [{"type": "load_step", "p": 0.1,
                                                           "q": 0.05}],
        "simulation": {"t_end": 3.0, "dt": 0.02},
        "n_realisations": 2,
        "seed": 0,
        **over,
    })


def rejected(**kw) -> str:
    with pytest.raises(ValidationError) as exc:
        spec(**kw)
    return format_validation_error(exc.value)


def test_replace_fields_and_hash():
    s = spec({"replace": ["2", 3]})
    assert s.grid.replace == ["2", "3"]
    assert s.grid.fleet().replace == ((2, None), (3, None))
    assert spec().grid.fleet() is None
    # the defaults are left out of the canonical JSON: specs from before keep their hash
    assert '"replace"' not in spec().to_json()
    assert spec_hash(spec()) == spec_hash(spec({"replace": "all"}))
    assert spec_hash(spec()) != spec_hash(spec({"replace": "synchronous"}))


@pytest.mark.parametrize(("grid", "events", "needle"), [
    ({"replace": "none"}, None, "none leaves no GSC converter"),
    ({"replace": ["4"]}, None, "grid.replace: 4: bus: bus 4 has no generator"),
    ({"replace": ["2:"]}, None, "empty ID"),
    ({"replace": []}, None, "the list of units is empty"),
    ({"replace": "some"}, None, "grid.replace"),
    ({}, [{"type": "import_trip", "bus": 1, "mw": 50}], "contingency[0].bus: 1 is the slack"),
    ({}, [{"type": "import_trip", "bus": 7, "mw": -5}], "contingency.0.import_trip.mw"),
    ({}, [{"type": "largest_infeed_trip", "n": 0}], "contingency.0.largest_infeed_trip.n"),
])
def test_rejected(grid, events, needle):
    assert needle in rejected(grid=grid, events=events)


def test_gfl_renewables_refused_until_the_model_exists():
    try:
        import simcore.build_gfl  # noqa: F401
        pytest.skip("the grid-following model exists")
    except ImportError:
        assert "gfl: the grid-following converter model is not available yet" in rejected(
            grid={"replace": "synchronous", "renewables": "gfl"})


def test_a_mixed_fleet_chunk_with_the_study_events_runs():
    """G2 and G3 converters, G1 a machine with the paper's controls; an import of 40 MW at
    bus 7 trips at 1 s with the largest infeed (G2)."""
    s = spec({"replace": ["2", "3"]},
             [{"type": "import_trip", "bus": 7, "mw": 40.0, "time": 1.0},
              {"type": "largest_infeed_trip", "time": 1.5}])
    ctx = prepare(s)
    assert ctx.gsc_buses == (2, 3) and ctx.n_gsc == 2
    assert ctx.imports == (3,) and ctx.largest == ((1,),)
    assert ctx.pf.gen_p[3] * ctx.case.base_mva == pytest.approx(40.0)  # in the operating point
    events = build_events(s, ctx, None)
    assert isinstance(events[0], ImportTrip) and (events[0].bus, events[0].mw) == (7, 40.0)
    assert type(events[1]) is GeneratorTrip and events[1].bus == 2
    table = run_chunk(s, ctx, [0, 1])
    assert list(table["index"]) == [0, 1]
    assert set(table["D22"]) <= {20.0, 30.0}
    assert table["sim_ok"].all()
    assert np.isfinite(table["final_frequency"]).all()
    # the lost infeed (40 MW import + 163 MW) pulls the frequency down
    assert (table["final_frequency"] < 1.0 - 1e-3).all()


def test_spec_with_replace_all_runs_as_before():
    s = spec()
    ctx = prepare(s)
    assert ctx.gsc_buses == (1, 2, 3) and ctx.fleet is None and ctx.imports == ()


def test_a_mixed_fleet_realisation_resimulates_as_its_chunk_ran_it():
    """The realisation view re-runs a row with the spec's fleet and imports: same mu_ts and
    verdict as the chunk; only the converters (G2, G3) have internal frequencies."""
    from campaigns.resimulate import resimulate

    s = spec({"replace": ["2", "3"]},
             [{"type": "import_trip", "bus": 7, "mw": 40.0, "time": 1.0}])
    ctx = prepare(s)
    table = run_chunk(s, ctx, [0])
    detail = resimulate(s, table)
    np.testing.assert_allclose(detail["configuration"]["mu_ts"], table["mu_ts"].iloc[0],
                               rtol=1e-9)
    assert detail["configuration"]["stable"] is bool(table["stable"].iloc[0])
    assert set(detail["omega"]) == set(detail["v"]) == {"2", "3"}
    assert detail["converters_total"] == 2
    coi = np.asarray(detail["omega_coi"])
    assert coi.shape == (len(detail["t"]),) and coi[0] == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(coi[-1], table["coi_final_hz"].iloc[0] / ctx.case.f_hz,
                               rtol=1e-9)


def test_the_view_shows_the_largest_converters_of_a_large_fleet():
    from campaigns.resimulate import shown_converters

    assert shown_converters(np.array([5.0, 1.0, 3.0])) == [0, 1, 2]
    rating = np.array([10.0, 900.0, 50.0, 900.0, 1.0])
    assert shown_converters(rating, most=3) == [1, 2, 3]  # system order, ties by position


def test_the_filter_is_part_of_the_spec_and_of_its_hash():
    base = spec()
    assert '"filter"' not in base.to_json()  # specs from before the field keep their hash
    per_unit = spec(gsc={"preset": "vsm", "filter": {"per_unit": True}})
    assert per_unit.gsc.filter.x_pu == 0.05 and per_unit.gsc.filter.b_pu == 1.5e-4
    assert spec_hash(per_unit) != spec_hash(base)
    bad = load_spec_error(gsc={"preset": "vsm", "filter": {"per_unit": True, "x_pu": 0}})
    assert "gsc.filter.x_pu" in bad and "greater than 0" in bad
    assert "gsc.filter.lf_mH" in load_spec_error(gsc={"preset": "vsm", "filter": {"lf_mH": -1}})
    assert "gsc.filter.x" in load_spec_error(gsc={"preset": "vsm", "filter": {"x": 0.1}})
    # a value of the other kind would be ignored: refused, naming it
    bad = load_spec_error(gsc={"preset": "vsm", "filter": {"x_pu": 0.1}})
    assert "gsc.filter" in bad and "x_pu: not used with per_unit: false" in bad
    bad = load_spec_error(gsc={"preset": "vsm", "filter": {"per_unit": True, "lf_mH": 0.3}})
    assert "lf_mH: not used with per_unit: true" in bad
    # the canonical JSON (every field, as stored) reads back to the same spec
    again = CampaignSpec.model_validate_json(per_unit.to_json())
    assert again == per_unit and spec_hash(again) == spec_hash(per_unit)


def test_a_per_unit_filter_reaches_the_converters():
    """The chunk's converters get the spec's per-unit filter: a stiffer one (x_f = 0.01 pu)
    moves the results, the default paper filter leaves them as before."""
    from campaigns.chunk import gsc_spec

    s = spec(gsc={"preset": "vsm", "filter": {"per_unit": True, "x_pu": 0.01, "b_pu": 0.0}})
    one = np.ones((1, 3, 2, 2))
    flt = gsc_spec(s, one, one, one, np.zeros((1, 3), bool)).filter
    assert flt.per_unit and flt.x_pu == 0.01 and flt.b_pu == 0.0
    a = run_chunk(s, prepare(s), [0])
    b = run_chunk(spec(), prepare(spec()), [0])
    assert a["sim_ok"].all() and b["sim_ok"].all()
    assert abs(a["mu_ts"].iloc[0] - b["mu_ts"].iloc[0]) > 1e-6 * abs(b["mu_ts"].iloc[0])


def load_spec_error(**kw) -> str:
    from campaigns.spec import SpecError

    with pytest.raises((ValidationError, SpecError)) as exc:
        spec(**kw)
    err = exc.value
    return format_validation_error(err) if isinstance(err, ValidationError) else str(err)
