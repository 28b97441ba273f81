"""``POST /campaigns/{id}/refine`` against a real service (TestClient, dask, SQLite, Parquet):
a linked, importance-weighted campaign, and the refusals."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.settings import ServiceSettings
from tests.service.api_helpers import API, READ, READ_KEY, WRITE, WRITE_KEY, preset_body, wait_for

# a box around a well-damped VSM tuning, so that 64 short runs have stable rows
NARROW = [{"name": n, "distribution": "log_uniform", "low": lo, "high": hi}
          for n, lo, hi in (("M22", 0.3, 10.0), ("D22", 3.0, 100.0), ("D11", 0.3, 10.0),
                            ("K11", 3.0, 100.0))]

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    settings = ServiceSettings(data_dir=tmp_path_factory.mktemp("refine-data"), workers=2,
                               max_concurrent=1, api_keys=f"{WRITE_KEY},{READ_KEY}:read",
                               max_queued=20, events_poll_s=0.1)
    with TestClient(create_app(settings)) as c:
        yield c


def test_refine_queues_a_linked_weighted_campaign(client):
    body = preset_body(64, 32, seed=5, parameters=NARROW)
    r = client.post(f"{API}/campaigns", json=body, headers=WRITE)
    assert r.status_code == 202, r.text
    first = wait_for(client, r.json()["id"])
    assert first["state"] == "completed" and first["counts"]["stable"] > 0
    r = client.post(f"{API}/campaigns/{first['id']}/refine", json={"n": 32}, headers=WRITE)
    assert r.status_code == 202, r.text
    new = r.json()
    assert r.headers["Location"].endswith(new["id"])
    assert new["spec"]["origin"] == {"campaign": first["id"], "kind": "refine", "box": 0,
                                     "round": 0}
    assert new["spec"]["sampling"]["focus"]["share"] == 0.5
    done = wait_for(client, new["id"])
    assert done["state"] == "completed" and done["counts"]["done"] == 32
    summary = client.get(f"{API}/campaigns/{new['id']}/summary", headers=READ).json()
    w = summary["weighted"]
    assert w["n"] == 32 and 0 <= w["ci_low"] <= w["unstable_rate"] <= w["ci_high"] <= 1
    assert w["unweighted_unstable_rate"] == pytest.approx(summary["counts"]["unstable_rate"])
    assert summary["campaign"]["origin"]["campaign"] == first["id"]
    # a refinement is not refined again; a bad size is a 422 naming the field
    r = client.post(f"{API}/campaigns/{new['id']}/refine", json={"n": 8}, headers=WRITE)
    assert r.status_code == 409 and "derived campaign" in r.json()["detail"]
    r = client.post(f"{API}/campaigns/{first['id']}/refine", json={"n": 0}, headers=WRITE)
    assert r.status_code == 422 and "n" in str(r.json()["detail"])
    r = client.post(f"{API}/campaigns/{first['id']}/refine", json={"n": 8}, headers=READ)
    assert r.status_code == 403


def test_refine_of_an_unknown_campaign_is_404(client):
    r = client.post(f"{API}/campaigns/{'0' * 32}/refine", json={"n": 8}, headers=WRITE)
    assert r.status_code == 404


def test_summary_cache_follows_linked_campaigns(client, monkeypatch):
    """The cached /summary of a campaign is rebuilt when a campaign linked to it (here a
    refinement) lands results, and only then."""
    import service.api.routes_results as routes_results

    builds = []
    real = routes_results.campaign_summary

    def counting(*args, **kwargs):
        builds.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(routes_results, "campaign_summary", counting)
    first = wait_for(client, client.post(f"{API}/campaigns", json=preset_body(
        64, 32, seed=6, parameters=NARROW), headers=WRITE).json()["id"])
    url = f"{API}/campaigns/{first['id']}/summary"
    one = client.get(url, headers=READ).json()
    assert client.get(url, headers=READ).json() == one and len(builds) == 1  # cached
    r = client.post(f"{API}/campaigns/{first['id']}/refine", json={"n": 32}, headers=WRITE)
    assert r.status_code == 202, r.text
    assert wait_for(client, r.json()["id"])["state"] == "completed"
    client.get(url, headers=READ)
    assert len(builds) == 2  # a linked campaign changed: built again
    client.get(url, headers=READ)
    assert len(builds) == 2
