"""``POST /tunings`` and ``GET /tunings/{id}`` against a real service: generations queued as
campaigns and run by the service's runner on its cluster and storage."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.settings import ServiceSettings
from tests.service.api_helpers import API, LOOSE, READ, READ_KEY, SHORT, WRITE, WRITE_KEY

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")

RANGES = [{"name": n, "distribution": "log_uniform", "low": lo, "high": hi}
          for n, lo, hi in (("M22", 0.3, 10.0), ("D22", 3.0, 100.0), ("D11", 0.3, 10.0),
                            ("K11", 3.0, 100.0))]


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    settings = ServiceSettings(data_dir=tmp_path_factory.mktemp("tune-data"), workers=2,
                               max_concurrent=1, api_keys=f"{WRITE_KEY},{READ_KEY}:read",
                               max_queued=20, events_poll_s=0.1)
    with TestClient(create_app(settings)) as c:
        yield c


def test_a_tuning_runs_its_generations_as_campaigns(client):
    spec = {"preset": "vsm", "n_realisations": 8, "seed": 2, "simulation": SHORT,
            "criteria": LOOSE, "parameters": RANGES}
    r = client.post(f"{API}/tunings", json={"spec": spec, "budget": 16, "batch": 8},
                    headers=WRITE)
    assert r.status_code == 202, r.text
    tid = r.json()["id"]
    assert r.headers["Location"].endswith(tid) and r.json()["state"] == "running"
    deadline = time.monotonic() + 240
    while (body := client.get(f"{API}/tunings/{tid}", headers=READ).json())["state"] == "running":
        assert time.monotonic() < deadline, body
        time.sleep(0.3)
    assert body["state"] == "completed", body["error"]
    result = body["result"]
    assert result["evaluated"] == 16 and [g["n"] for g in body["generations"]] == [8, 8]
    campaigns = client.get(f"{API}/campaigns", headers=READ).json()["items"]
    generation_ids = {g["campaign"] for g in body["generations"]}
    assert generation_ids <= {c["id"] for c in campaigns}
    one = client.get(f"{API}/campaigns/{body['generations'][0]['campaign']}", headers=READ).json()
    assert one["spec"]["origin"]["kind"] == "tune" and one["spec"]["origin"]["campaign"] == tid
    assert one["state"] == "completed"


def test_bad_tunings_are_refused_by_field(client):
    r = client.post(f"{API}/tunings", json={"spec": {"preset": "vsm"}, "budget": 0},
                    headers=WRITE)
    assert r.status_code == 422 and "budget" in str(r.json()["detail"])
    r = client.post(f"{API}/tunings", json={"spec": {"preset": "nope"}, "budget": 8},
                    headers=WRITE)
    assert r.status_code == 422 and "preset" in str(r.json()["detail"])
    r = client.post(f"{API}/tunings", json={"spec": {"preset": "vsm"}, "budget": 8},
                    headers=READ)
    assert r.status_code == 403
    assert client.get(f"{API}/tunings/{'0' * 32}", headers=READ).status_code == 404


def test_tunings_survive_a_restart_of_the_service(tmp_path):
    """A completed tuning is read back by a new app on the same data folder; one that was
    running when the service stopped is failed, saying so; GET /tunings lists both."""
    settings = ServiceSettings(data_dir=tmp_path / "data", workers=1, max_concurrent=1,
                               api_keys=f"{WRITE_KEY},{READ_KEY}:read", events_poll_s=0.1)
    spec = {"preset": "vsm", "n_realisations": 8, "seed": 3, "simulation": SHORT,
            "criteria": LOOSE, "parameters": RANGES}
    with TestClient(create_app(settings)) as first:
        tid = first.post(f"{API}/tunings", json={"spec": spec, "budget": 8, "batch": 8},
                         headers=WRITE).json()["id"]
        deadline = time.monotonic() + 240
        while (done := first.get(f"{API}/tunings/{tid}", headers=READ).json())["state"] \
                == "running":
            assert time.monotonic() < deadline, done
            time.sleep(0.3)
        assert done["state"] == "completed", done["error"]
        # a second one is still running when the service stops
        busy = first.post(f"{API}/tunings", json={"spec": spec, "budget": 400, "batch": 200},
                          headers=WRITE).json()["id"]
    with TestClient(create_app(settings)) as second:
        again = second.get(f"{API}/tunings/{tid}", headers=READ)
        assert again.status_code == 200
        assert again.json() == done  # generations and result, as they were
        stopped = second.get(f"{API}/tunings/{busy}", headers=READ).json()
        assert stopped["state"] == "failed" and "interrupted" in stopped["error"]
        listed = second.get(f"{API}/tunings", headers=READ).json()
        assert [t["id"] for t in listed["items"]] == [busy, tid] and listed["count"] == 2
        assert second.get(f"{API}/tunings?limit=100000", headers=READ).status_code == 422
