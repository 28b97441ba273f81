"""``gsc campaign run --sampling saltelli`` and ``gsc campaign verify`` end to end: real clusters,
SQLite and Parquet; the summary's maps, recommended_region (checked on a linked campaign) and
sensitivity blocks, and the report's sections."""

from __future__ import annotations

import json

import pytest

from campaigns.spec import load_spec
from storage import Store
from tests.service.test_campaign_cmd import gsc, strict_json, write_spec

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")

# a box around a well-damped VSM tuning: nearly every draw is stable, so a region exists
NARROW = [{"name": n, "distribution": "log_uniform", "low": lo, "high": hi}
          for n, lo, hi in (("M22", 0.8, 3.0), ("D22", 10.0, 60.0), ("D11", 0.8, 4.0),
                            ("K11", 10.0, 40.0))]


@pytest.fixture(scope="module")
def checked(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("region-cli")
    spec = write_spec(tmp / "spec.yaml", n_realisations=48, seed=2, chunk_size=24,
                      parameters=NARROW, simulation={"t_end": 3.0},
                      criteria={"eps_rho": 1e-3, "eps_omega": 1e-3})
    out = tmp / "data"
    rc, stdout, stderr = gsc("campaign", "run", spec, "--out", out, "--workers", "2",
                             "--sampling", "saltelli", "--quiet")
    assert rc == 0, stderr
    assert "gsc campaign verify" in stdout  # the hint, no check by default
    rc, vout, stderr = gsc("campaign", "verify", "--out", out, "--n", "24", "--rounds", "1",
                           "--workers", "2", "--quiet")
    assert rc == 0, stderr
    return out, stdout, vout


def test_verify_runs_a_linked_check_campaign(checked):
    out, _, vout = checked
    with Store.open(out) as store:
        rows, count = store.list_campaigns()
    assert count == 2
    original = next(r for r in rows if load_spec(r.spec_json).origin is None)
    check = next(r for r in rows if r is not original)
    origin = load_spec(check.spec_json).origin
    assert (origin.campaign, origin.kind, origin.round) == (original.id, "region", 0)
    assert check.state == "completed" and check.total == 24
    assert f"region check {check.id}" in vout and "verified stable share" in vout
    summary = strict_json((out / "summary.json").read_text())
    region = summary["recommended_region"]
    assert summary["campaign"]["id"] == original.id
    (v,) = region["verification"]
    assert v["campaign"] == check.id and v["n"] == 24 and v["stable"] == check.stable
    assert region["verified"]["campaign"] == check.id
    spec = load_spec(check.spec_json)
    for p in spec.parameters:  # the check drew inside the bounds it reports
        assert [p.low, p.high] == pytest.approx(v["bounds"][p.name])
    # the candidate is found from the pooled rows (campaign + check)
    assert region["from_realisations"] == 48 + 24


def test_summary_has_maps_and_sobol_indices(checked):
    out, _, _ = checked
    summary = strict_json((out / "summary.json").read_text())
    maps = summary["maps"]
    assert len(maps["pairs"]) == 6
    assert all(sum(map(sum, p["n"])) == 48 for p in maps["pairs"])
    sens = summary["sensitivity"]
    assert sens["available"] and sens["n_base"] == 8
    assert set(sens["outputs"]) == {"stable", "mu_ts"}
    assert set(sens["outputs"]["mu_ts"]["indices"]) == {"M22", "D22", "D11", "K11"}


def test_report_explains_the_scenario_region_and_indices(checked):
    out, _, _ = checked
    html = (out / "report.html").read_text()
    for heading in ("Scenario", "Recommended region", "Stability maps",
                    "Sensitivity (Sobol' indices)"):
        assert f"<h2>{heading}" in html, heading
    assert "Grid wscc9" in html and "load step of 0.5 pu P" in html
    assert "<code>cf_not_settled</code>" in html and "Verified region" in html
    assert 'alt="stability maps"' in html and 'alt="Sobol indices"' in html


def test_verify_refuses_a_check_campaign_and_bad_sizes(checked, capsys):
    out, _, _ = checked
    with Store.open(out) as store:
        rows, _ = store.list_campaigns()
    check = next(r for r in rows if json.loads(r.spec_json).get("origin"))
    rc, _, err = gsc("campaign", "verify", check.id, "--out", out)
    assert rc == 2 and "is itself a derived campaign" in err
    rc, _, err = gsc("campaign", "verify", "--out", out, "--n", "0")
    assert rc == 2 and "--n: must be >= 1" in err
