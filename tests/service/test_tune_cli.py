"""``gsc tune`` end to end on a real cluster: generations stored as linked campaigns, the
optimiser's result, its JSON and HTML report."""

from __future__ import annotations

import json

import pytest
import yaml

from campaigns.spec import load_spec, spec_from_preset
from storage import Store
from tests.service.test_campaign_cmd import gsc, strict_json

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")

RANGES = [{"name": n, "distribution": "log_uniform", "low": lo, "high": hi}
          for n, lo, hi in (("M22", 0.3, 10.0), ("D22", 3.0, 100.0), ("D11", 0.3, 10.0),
                            ("K11", 3.0, 100.0))]


def test_tune_runs_generations_and_reports_the_best(tmp_path):
    spec = spec_from_preset("vsm", n_realisations=10, seed=3, parameters=RANGES,
                            simulation={"t_end": 3.0},
                            criteria={"eps_rho": 1e-3, "eps_omega": 1e-3})
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec.model_dump(mode="json")))
    out = tmp_path / "data"
    rc, stdout, stderr = gsc("tune", path, "--budget", "24", "--batch", "8", "--out", out,
                             "--workers", "2", "--quiet")
    assert rc == 0, stderr
    assert stdout.count("generation ") == 3
    (js,) = out.glob("tuning-*.json")
    result = strict_json(js.read_text())
    assert result["evaluated"] == 24 and len(result["generations"]) == 3
    with Store.open(out) as store:
        rows, count = store.list_campaigns()
        assert count == 3
        for r in rows:
            s = load_spec(r.spec_json)
            assert (s.origin.kind, s.origin.campaign) == ("tune", result["id"])
            assert s.n_realisations == 8 and s.sampling.points is not None
        if result["stable"]:
            best = result["best"][0]
            df = store.read_results(best["campaign"])
            stable_mu = df.loc[df["stable"], "mu_ts"]
            assert best["mu_ts"] == pytest.approx(stable_mu.min())
            # no stable realisation of any generation beats it
            for r in rows:
                d = store.read_results(r.id)
                assert d.loc[d["stable"], "mu_ts"].min() >= best["mu_ts"] - 1e-15
    so_far = [g["best_so_far"] for g in result["generations"] if g["best_so_far"] is not None]
    assert so_far == sorted(so_far, reverse=True)
    html = (out / f"tuning-{result['id']}.html").read_text()
    assert "<h2>Tuning" in html and "<h2>Best configurations" in html and "Scenario" in html
    assert json.loads(js.read_text())["id"] in html


def test_tune_rejects_a_bad_budget(tmp_path, capsys):
    rc, _, err = gsc("tune", "--preset", "vsm", "--budget", "0", "--out", tmp_path)
    assert rc == 2 and "--budget: must be >= 1" in err
