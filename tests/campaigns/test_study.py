"""campaigns.study (``gsc study run``): the four scenarios on WSCC 9-bus RAW + DYR with very
short runs; numbers from the runs (a bigger event changes them), the JSON keys, the report,
the dVSM base from a stored campaign and from the shipped file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from campaigns.chunk import prepare, run_chunk
from campaigns.orchestrate import _chunk_counts, submit_campaign
from campaigns.spec import spec_from_preset
from campaigns.study import StudyError, StudyOptions, run_study, write_study
from campaigns.study.dvsm_base import campaign_base, shipped_base
from campaigns.study.results import MU_NAMES
from storage import Store

DATA = Path(__file__).resolve().parents[1] / "data"
RAW, DYR = str(DATA / "wscc9_v33.raw"), str(DATA / "wscc9.dyr")
SHORT = {"t_end": 1.0, "dt": 0.02, "trip_time": 0.2}  # s: 40 steps, one RoCoF window


def options(**kw) -> StudyOptions:
    base = {"case": RAW, "dyr": DYR, "trip_imports": ((5, 20.0),), "match": (), **SHORT}
    return StudyOptions(**{**base, **kw})


@pytest.fixture(scope="module")
def study():
    return run_study(options())


@pytest.fixture(scope="module")
def written(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    return out, write_study(study, out)


def test_study_json_has_every_scenario_and_key(written):
    out, files = written
    assert [f.name for f in files] == ["study.json", "report.html"]
    s = json.loads((out / "study.json").read_text())
    assert list(s["scenarios"]) == ["sm", "vsm", "vsm_coupled", "dvsm"]
    for name, sc in s["scenarios"].items():
        assert set(sc["mu"]) == set(MU_NAMES)
        mu = sc["mu"]
        assert mu["mu_t"] == pytest.approx(mu["mu_t_rho"] + mu["mu_t_omega"])
        assert mu["mu_s"] == pytest.approx(mu["mu_s_omega"] + mu["mu_s_v"])
        assert mu["mu_ts"] == pytest.approx(mu["mu_t"] + mu["mu_s"])
        for key in ("nadir_hz", "final_hz", "rocof_hz_s"):
            assert np.isfinite(sc["coi"][key])
        assert set(sc["grid_code"]) >= {"frequency", "voltage", "rocof", "ok"}
        assert isinstance(sc["stable"], bool) and set(sc["criteria"]) >= {"eig_stable"}
        assert sc["power_balance"]["ok"]
        if name != "sm":
            assert set(sc["parameters"]) == {"base", "base_from", "matched", "matching"}
    assert s["scenarios"]["dvsm"]["parameters"]["base_from"]["from"] == "shipped"
    assert s["scenarios"]["sm"]["fleet"]["machine"]["count"] == 3
    assert s["scenarios"]["vsm"]["fleet"]["gsc"]["count"] == 3
    ev = s["event"]
    assert ev["mw_lost"] == pytest.approx(20.0)
    assert ev["share_of_load_pct"] == pytest.approx(100 * 20.0 / ev["load_mw"])
    assert [r["scenario"] for r in s["table"]] == list(s["scenarios"])
    assert "20.0 MW lost" in s["words"]["event"]


def test_report_renders_the_table_figures_and_words(study, written):
    html = (written[0] / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 4  # CoI, voltages, converters, units
    assert "μ<sub>ts</sub>" in html and "20.0 MW lost" in html
    mu = study.summary["scenarios"]["vsm"]["mu"]["mu_ts"]
    assert f"{mu:.4g}" in html


def test_numbers_come_from_the_run(study):
    """A larger import loss gives other numbers (and the MW lost of the new event)."""
    big = run_study(options(trip_imports=((5, 40.0),), scenarios=("sm", "vsm")))
    assert big.summary["event"]["mw_lost"] == pytest.approx(40.0)
    for name in ("sm", "vsm"):
        small_sc, big_sc = study.summary["scenarios"][name], big.summary["scenarios"][name]
        assert big_sc["coi"]["nadir_hz"] < small_sc["coi"]["nadir_hz"]
        assert big_sc["mu"]["mu_ts"] > small_sc["mu"]["mu_ts"]
        assert big_sc["coi"]["rocof_hz_s"] == pytest.approx(
            2 * small_sc["coi"]["rocof_hz_s"], rel=0.2)  # nearly linear in the step


def test_bad_input_names_the_option(tmp_path):
    with pytest.raises(StudyError, match=r"^--trip-import: 1:20"):
        run_study(options(trip_imports=((1, 20.0),)))  # the slack bus
    with pytest.raises(StudyError, match=r"^--match: 'fast'"):
        options(match=("fast",))
    with pytest.raises(StudyError, match=r"^--trip-time"):
        options(trip_time=5.0)
    with pytest.raises(StudyError, match=r"^--dvsm-from"):
        run_study(options(dvsm_from="0" * 32, data_dir=tmp_path, scenarios=("sm", "dvsm")))
    with pytest.raises(StudyError, match=r"^--dyr"):
        run_study(options(dyr=None, case=str(DATA / "ieee39.raw")))


def test_shipped_dvsm_base_has_its_provenance():
    params, prov = shipped_base()
    assert params.dual and params.K[1, 1] > 0
    assert prov["preset"] == "dvsm" and prov["generated_by"] == "validation/dvsm_base.py"
    assert prov["stable"] >= 1 and prov["n_realisations"] >= 1000 and prov["spec_hash"]


def test_dvsm_base_from_a_stored_campaign(tmp_path):
    """The top configuration (lowest mu_ts of the stable rows) of a stored dvsm campaign."""
    store = Store.open(tmp_path)
    base, _ = shipped_base()  # stable on WSCC 9-bus with the paper's event
    params = [{"name": "K22", "distribution": "values", "values": [20.0, 30.0]}]
    gsc = {"preset": "dvsm", "M": base.M.tolist(), "D": base.D.tolist(), "K": base.K.tolist()}
    spec = spec_from_preset("dvsm", n_realisations=3, chunk_size=3, parameters=params,
                            gsc=gsc, simulation={"t_end": 3.0, "dt": 0.02},
                            criteria={"eps_rho": 1e-2, "eps_omega": 1e-2})
    rec = submit_campaign(store, spec, code_version="test")
    store.set_state(rec.id, "running")
    df = run_chunk(spec, prepare(spec), [0, 1, 2])
    store.write_chunk(rec.id, 0, df)
    store.record_chunk(rec.id, 0, wall_s=1.0, **_chunk_counts(df))
    store.set_state(rec.id, "completed")
    stable = df[df["stable"]].sort_values(["mu_ts", "index"])
    assert len(stable) >= 1
    got, prov = campaign_base(rec.id, tmp_path)
    assert got.dual and prov["campaign"] == rec.id and prov["rank"] == 1
    assert got.K[1, 1] == pytest.approx(stable.iloc[0]["K22"])
    np.testing.assert_allclose(got.M, base.M)
    vsm = spec_from_preset("vsm", n_realisations=2, chunk_size=2, parameters=[
                           {"name": "D22", "distribution": "values", "values": [20.0, 30.0]}],
                           simulation={"t_end": 3.0, "dt": 0.02},
                           criteria={"eps_rho": 1e-2, "eps_omega": 1e-2})
    rec2 = submit_campaign(store, vsm, code_version="test")
    store.set_state(rec2.id, "running")
    df2 = run_chunk(vsm, prepare(vsm), [0, 1])
    store.write_chunk(rec2.id, 0, df2)
    store.record_chunk(rec2.id, 0, wall_s=1.0, **_chunk_counts(df2))
    store.set_state(rec2.id, "completed")
    assert df2["stable"].any()
    with pytest.raises(StudyError, match=r"^--dvsm-from: campaign .* is not a dual VSM"):
        campaign_base(rec2.id, tmp_path)


def test_study_options_default_to_grid_following_renewables():
    assert StudyOptions().renewables == "gfl"
    assert StudyOptions(renewables="constant-power").renewables == "constant-power"


def test_study_load_model_reaches_every_scenario_and_the_json(study):
    """``load_model`` defaults to constant impedance, is recorded in ``settings`` and is the
    load model of every scenario's run; a bad one is an error naming the option."""
    from campaigns.study.scenarios import build_scenario, preset_params
    from campaigns.study.setup import prepare_case

    assert StudyOptions().load_model == "z"
    assert study.summary["settings"]["load_model"] == "z"
    opt = options(load_model="i")
    sc = prepare_case(opt)
    assert build_scenario(sc, opt, "sm", None).load_model == "i"
    assert build_scenario(sc, opt, "vsm", preset_params("vsm")).load_model == "i"
    with pytest.raises(StudyError, match=r"^--load-model: 'zip' is not one of i, p, z"):
        options(load_model="zip")


def test_study_runs_differ_with_the_load_model():
    """The load model acts: the same event with constant-power loads gives another sm run."""
    z = run_study(options(scenarios=("sm",)))
    p = run_study(options(scenarios=("sm",), load_model="p"))
    cz, cp = z.summary["scenarios"]["sm"]["coi"], p.summary["scenarios"]["sm"]["coi"]
    assert cz["nadir_hz"] != pytest.approx(cp["nadir_hz"], abs=1e-6)
