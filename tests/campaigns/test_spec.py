"""campaigns.spec: validation (one test per rejected field), loading, presets, hashing."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from campaigns.presets import PRESETS, get_preset
from campaigns.spec import (
    BaseFrom,
    CampaignSpec,
    LoadStepSpec,
    SpecError,
    format_validation_error,
    load_spec,
    preset_spec_names,
    resolve_base,
    spec_from_preset,
    spec_hash,
)


def base(**over) -> dict:
    data = {
        "name": "t",
        "parameters": [{"name": "M22", "distribution": "log_uniform", "low": 0.01, "high": 100.0}],
        "n_realisations": 10,
        "seed": 0,
    }
    data.update(over)
    return data


def rejects(data: dict, *needles: str) -> str:
    with pytest.raises(ValidationError) as exc:
        load_spec(data)  # the schema, then the check against the case
    text = format_validation_error(exc.value)
    for needle in needles:
        assert needle in text, text
    return text


def param(**kw) -> dict:
    return {"name": "M22", "distribution": "log_uniform", "low": 0.01, "high": 100.0, **kw}


# ----------------------------------------------------------------------------- defaults
def test_minimal_spec_gets_the_papers_defaults():
    s = CampaignSpec.model_validate(base())
    assert s.grid.case == "wscc9" and s.grid.replace_generators
    assert s.gsc.preset == "vsm"
    assert s.contingency == [
        LoadStepSpec(type="load_step", bus=5, p=0.5, q=0.5, sign="random", time=1.0)
    ]
    assert (
        s.simulation.t_end,
        s.simulation.dt,
        s.simulation.adaptive,
        s.simulation.screen_eigen,
    ) == (20.0, 0.01, False, True)
    assert (s.criteria.eps_rho, s.criteria.window_s, s.criteria.t_min) == (1e-10, 1.0, 0.01)
    assert s.chunk_size == 256 and s.sampling.method == "random"
    assert s.draw_columns == ["M22"] and s.sign_columns == ["sign"]


# ----------------------------------------------------------------------------- rejections
def test_rejects_unknown_parameter():
    rejects(base(parameters=[param(name="M33")]), "parameters.0.name", "M33")


def test_rejects_low_not_below_high():
    rejects(base(parameters=[param(low=5.0, high=5.0)]), "parameters.0", "low", "high")
    rejects(base(parameters=[param(distribution="uniform", low=3.0, high=1.0)]), "low")


def test_rejects_non_positive_low_for_log_uniform():
    rejects(base(parameters=[param(low=0.0)]), "parameters.0", "low", "log_uniform")
    rejects(base(parameters=[param(low=-1.0)]), "low")
    # fine for a linear scale
    CampaignSpec.model_validate(base(parameters=[param(distribution="uniform", low=-1.0)]))


def test_rejects_load_step_bus_not_in_grid():
    ev = {"type": "load_step", "bus": 42, "p": 0.5, "q": 0.5, "sign": "random", "time": 1.0}
    rejects(base(contingency=[ev]), "contingency[0].bus", "42")


def test_rejects_parameter_device_without_converter():
    rejects(base(parameters=[param(devices=[5])]), "parameters[0].devices", "bus 5")
    rejects(base(parameters=[param(devices=[99])]), "parameters[0].devices")


@pytest.mark.parametrize(
    ("field", "value"),
    [("n_realisations", 0), ("n_realisations", -5), ("seed", -1), ("chunk_size", 0)],
)
def test_rejects_negative_counts(field, value):
    rejects(base(**{field: value}), field)


def test_rejects_unknown_preset():
    text = rejects(base(gsc={"preset": "vsn"}), "gsc.preset", "vsn")
    assert "vsm" in text  # lists the known ones


@pytest.mark.parametrize("time", [0.0, -1.0, 20.0, 25.0])
def test_rejects_event_time_outside_the_run(time):
    ev = {"type": "load_step", "bus": 5, "p": 0.5, "q": 0.5, "sign": 1, "time": time}
    rejects(base(contingency=[ev]), "contingency[0].time")


def test_event_time_is_checked_against_the_specs_t_end():
    ev = {"type": "branch_outage", "branch": 0, "time": 4.0}
    rejects(base(contingency=[ev], simulation={"t_end": 3.0}), "contingency[0].time", "t_end=3.0")


def test_rejects_synchronous_machines_for_now():
    rejects(
        base(grid={"replace_generators": False}), "grid.replace_generators", "synchronous machines"
    )


def test_rejects_unknown_case():
    rejects(base(grid={"case": "no_such_case"}), "grid.case")


def test_rejects_extra_fields_everywhere():
    rejects(base(colour="red"), "colour")
    rejects(base(simulation={"t_end": 5.0, "tend": 5.0}), "simulation.tend")
    rejects(base(parameters=[param(scale="log")]), "parameters.0.scale")


@pytest.mark.parametrize(
    ("ties", "needle"),
    [
        ({"D21": "D33"}, "ties"),  # unknown leader
        ({"X1": "M22"}, "ties"),  # unknown follower
        ({"D21": "D12"}, "ties.D21"),  # leader not sampled
        ({"M22": "M22"}, "ties.M22"),  # itself
    ],
)
def test_rejects_bad_ties(ties, needle):
    rejects(base(ties=ties), needle)


def test_rejects_tie_chains_and_sampled_followers():
    two = [param(name="D12", distribution="uniform", low=0.0, high=1.0), param(name="M22")]
    rejects(base(parameters=two, ties={"D21": "D12", "D12": "M22"}), "ties", "chain")
    rejects(base(parameters=two, ties={"M22": "D12"}), "ties.M22", "sampled")


def test_rejects_overlapping_entries_of_one_parameter():
    rejects(base(parameters=[param(), param(devices=[2])]), "parameters[1].devices")
    CampaignSpec.model_validate(base(parameters=[param(devices=[1]), param(devices=[2, 3])]))


def test_rejects_values_distribution_without_values():
    rejects(base(parameters=[{"name": "K22", "distribution": "values"}]), "values")
    rejects(
        base(parameters=[{"name": "K22", "distribution": "values", "values": []}]),
        "parameters.0.values",
    )
    rejects(
        base(parameters=[{"name": "K22", "distribution": "values", "values": [1.0], "low": 0.0}]),
        "low",
    )


def test_rejects_bad_branch_and_device_and_sign():
    rejects(
        base(contingency=[{"type": "branch_outage", "branch": 9, "time": 1.0}]),
        "contingency[0].branch",
    )
    rejects(
        base(contingency=[{"type": "device_trip", "device": 5, "time": 1.0}]),
        "contingency[0].device",
    )
    rejects(
        base(
            contingency=[
                {"type": "load_step", "bus": 5, "p": 0.5, "q": 0.5, "sign": 2, "time": 1.0}
            ]
        ),
        "contingency.0",
    )
    rejects(base(contingency=[{"type": "fault", "time": 1.0}]), "contingency.0")


def test_rejects_bad_matrices_and_settings():
    rejects(base(gsc={"preset": None, "M": [[1, 0], [0, 1]]}), "gsc.D")
    rejects(base(gsc={"M": [[1, 0, 0], [0, 1, 0]]}), "gsc.M")
    rejects(base(gsc={"M": [[-1, 0], [0, 1]]}), "gsc.M", "semi-definite")
    rejects(base(gsc={"base_from": {"campaign": "c1", "rank": 0}}), "gsc.base_from.rank")
    rejects(base(simulation={"dt": 0.0}), "simulation.dt")
    rejects(base(simulation={"t_end": 1.0, "dt": 2.0}), "simulation.dt")
    rejects(base(criteria={"eps_rho": 0.0}), "criteria.eps_rho")
    rejects(base(criteria={"window_s": 30.0}), "criteria.window_s")
    rejects(base(weights={"s_v": -1.0}), "weights.s_v")


# ----------------------------------------------------------------------------- base matrices
def test_resolve_base_from_preset_and_overrides():
    s = CampaignSpec.model_validate(base())
    M, D, K, dual = resolve_base(s)
    p = get_preset("vsm").matrices()
    np.testing.assert_array_equal(M, p["M"])
    np.testing.assert_array_equal(K, p["K"])
    assert dual is False
    s = CampaignSpec.model_validate(
        base(gsc={"preset": "vsm", "K": [[5, 0], [0, 1]], "dual": True})
    )
    M, D, K, dual = resolve_base(s)
    np.testing.assert_array_equal(K, [[5, 0], [0, 1]])
    np.testing.assert_array_equal(D, p["D"])
    assert dual is True


def test_resolve_base_explicit_without_preset():
    mats = {"M": [[0, 0], [0, 4]], "D": [[1, 0], [0, 10]], "K": [[10, 0], [0, 0]]}
    s = CampaignSpec.model_validate(base(gsc={"preset": None, **mats}))
    M, _, _, dual = resolve_base(s)
    np.testing.assert_array_equal(M, mats["M"])
    assert dual is False


def test_base_from_needs_a_resolver():
    s = CampaignSpec.model_validate(base(gsc={"base_from": {"campaign": "c7", "rank": 2}}))
    with pytest.raises(SpecError, match=r"gsc\.base_from.*c7.*resolver"):
        resolve_base(s)
    seen = []

    def resolver(ref: BaseFrom):
        seen.append(ref)
        return np.eye(2), 2 * np.eye(2), 3 * np.eye(2), True

    _, _, K, dual = resolve_base(s, resolver)
    assert seen == [BaseFrom(campaign="c7", rank=2)]
    np.testing.assert_array_equal(K, 3 * np.eye(2))
    assert dual is True


# ----------------------------------------------------------------------------- loading
def test_load_spec_yaml_and_json_text_and_files(tmp_path):
    data = base(ties={}, sampling={"method": "sobol"}, criteria={"eps_rho": 1e-9})
    from_json = load_spec(json.dumps(data))
    text = yaml.safe_dump(data)
    from_yaml = load_spec(text)
    assert from_json == from_yaml
    assert from_yaml.criteria.eps_rho == 1e-9
    (tmp_path / "s.yaml").write_text(text)
    (tmp_path / "s.json").write_text(json.dumps(data, indent=2))
    assert load_spec(tmp_path / "s.yaml") == from_json
    assert load_spec(str(tmp_path / "s.json")) == from_json
    assert load_spec(data) == from_json


def test_load_spec_yaml_with_plain_exponents():
    # PyYAML reads 1e-9 (no dot) as a string; the float fields still take it
    text = "name: t\nn_realisations: 3\nseed: 1\ncriteria: {eps_omega: 1e-9}\n"
    assert load_spec(text).criteria.eps_omega == 1e-9


def test_load_spec_rejects_non_mappings():
    with pytest.raises(SpecError, match="mapping"):
        load_spec("- 1\n- 2\n")
    with pytest.raises(SpecError, match="neither JSON nor YAML"):
        load_spec("name: [unclosed\n")
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec("specs/missing.yaml")


def test_to_json_round_trips():
    s = spec_from_preset("vsm_coupled")
    assert load_spec(s.to_json()) == s
    assert CampaignSpec.model_validate_json(s.to_json()) == s


def test_spec_hash_is_stable_across_key_order_and_format():
    data = base(simulation={"t_end": 5.0, "dt": 0.02}, ties={})
    reordered = dict(reversed(list(data.items())))
    reordered["simulation"] = {"dt": 0.02, "t_end": 5}
    h = spec_hash(load_spec(json.dumps(data)))
    assert h == spec_hash(load_spec(json.dumps(reordered)))
    assert h == spec_hash(load_spec(yaml.safe_dump(reordered)))
    assert len(h) == 64 and int(h, 16) >= 0
    assert h != spec_hash(load_spec(json.dumps({**data, "seed": 1})))
    # a fixed sign written as a float hashes like the integer
    ev = {"type": "load_step", "bus": 5, "p": 0.5, "q": 0.5, "time": 1.0}
    a = load_spec(json.dumps(base(contingency=[{**ev, "sign": 1}])))
    b = load_spec(json.dumps(base(contingency=[{**ev, "sign": 1.0}])))
    assert spec_hash(a) == spec_hash(b)


# ----------------------------------------------------------------------------- shipped specs
def test_shipped_specs_are_the_four_paper_studies_and_the_large_grid_ones():
    assert preset_spec_names() == ["activsg2000_dvsm", "activsg2000_vsm",
                                   "activsg2000_vsm_coupled", "dvsm", "vsm", "vsm_coupled",
                                   "vsm_extended"]


@pytest.mark.parametrize("name", ["vsm", "vsm_extended", "vsm_coupled", "dvsm"])
def test_preset_spec_files_load_and_match_the_presets(name):
    s = spec_from_preset(name)
    p = PRESETS[name]
    assert s.name == name and s.gsc.preset == name
    assert [q.name for q in s.parameters] == list(p.sampled)
    assert s.ties == dict(p.ties)
    for q in s.parameters:
        assert (q.distribution, q.low, q.high, q.devices) == ("log_uniform", 0.01, 100.0, None)
    assert s.n_realisations == 20000 and s.seed == 1
    assert s.contingency == [LoadStepSpec(bus=5, p=0.5, q=0.5, sign="random", time=1.0)]
    assert s.simulation.t_end == 20.0
    M, D, K, dual = resolve_base(s)
    for got, want in zip((M, D, K), p.matrices().values(), strict=True):
        np.testing.assert_array_equal(got, want)
    assert dual == p.dual


def test_spec_from_preset_overrides():
    s = spec_from_preset("vsm", n_realisations=2000, seed=7, simulation={"t_end": 5.0})
    assert (s.n_realisations, s.seed, s.simulation.t_end, s.simulation.dt) == (2000, 7, 5.0, 0.01)
    with pytest.raises(ValidationError, match="n_realisations"):
        spec_from_preset("vsm", n_realisations=0)
    with pytest.raises(SpecError, match="preset"):
        spec_from_preset("vsn")


@pytest.mark.parametrize(("grid_code", "needle"), [
    ({"frequency_hz": [52.0, 48.0]}, "grid_code.frequency_hz: lower bound 52.0 must be below"),
    ({"voltage_kv": [200.0, -245.0]}, "grid_code.voltage_kv.1: Input should be greater than 0"),
    ({"voltage_kv": [200.0, 245.0, 250.0]}, "grid_code.voltage_kv"),
    ({"voltage_nominal_kv": 0}, "grid_code.voltage_nominal_kv: Input should be greater than 0"),
    ({"rocof_hz_s": True}, "grid_code.rocof_hz_s: expected a number, not a boolean"),
    ({"rocof_window_s": 25.0}, "grid_code.rocof_window_s: 25.0 s must be shorter than"),
    ({"rocof_limit": 1.0}, "grid_code.rocof_limit"),
])
def test_rejects_bad_grid_code_bands(grid_code, needle):
    rejects(base(grid_code=grid_code), needle)


def test_grid_code_section_defaults_to_simulates_and_keeps_old_hashes():
    """Absent (or the defaults): the bands of ``gsc simulate``'s ``--gc-*`` defaults and the
    hash the spec had before the section existed (pinned: computed before it was added)."""
    from simcore.gridcode import GridCode

    spec = load_spec(base())
    assert spec.grid_code.code() == GridCode()
    assert "grid_code" not in json.loads(spec.to_json())
    old = "995c93c67e766ee8fa70df97cbeca0dbbba79b8fd9bf161d51c9bb75ecc640d1"
    assert spec_hash(spec) == old
    assert spec_hash(load_spec(base(grid_code={"rocof_window_s": 0.5}))) == old
    banded = load_spec(base(grid_code={"frequency_hz": [59.0, 61.0], "rocof_hz_s": 0.5}))
    assert spec_hash(banded) != old
    assert json.loads(banded.to_json())["grid_code"]["frequency_hz"] == [59.0, 61.0]
    assert banded.grid_code.code() == GridCode(frequency_hz=(59.0, 61.0), rocof_hz_s=0.5)
    assert load_spec(json.loads(banded.to_json())) == banded  # round trip
