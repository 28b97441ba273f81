"""The campaign service over HTTP: the real app (its lifespan: an embedded dask LocalCluster of
two worker processes, the runner), a real SQLite file and Parquet results under ``tmp_path``.

One app serves the whole module (starting a cluster costs seconds); the campaigns are small
(128 realisations, chunks of 32, t_end = 3 s).
"""

from __future__ import annotations

import io
import json
import time
from importlib import resources
from pathlib import Path

import pandas as pd
import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.settings import ServiceSettings
from storage import Store
from tests.service.api_helpers import (
    API,
    READ,
    READ_KEY,
    WRITE,
    WRITE_KEY,
    parse_sse,
    preset_body,
    wait_for,
)

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
N, CHUNK = 128, 32
MAX_REALISATIONS = 5000


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("service-data")


@pytest.fixture(scope="module")
def client(data_dir):
    settings = ServiceSettings(data_dir=data_dir, workers=2, max_concurrent=2,
                               api_keys=f"{WRITE_KEY},{READ_KEY}:read",
                               max_realisations=MAX_REALISATIONS, max_page_size=500,
                               max_upload_bytes=64 * 1024, max_queued=20, events_poll_s=0.1)
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(scope="module")
def finished(client):
    """A completed campaign (submitted as a preset with overrides)."""
    r = client.post(f"{API}/campaigns", json=preset_body(N, CHUNK), headers=WRITE)
    assert r.status_code == 202, r.text
    return wait_for(client, r.json()["id"])


def test_submit_answers_202_with_location_and_the_campaign(client):
    r = client.post(f"{API}/campaigns", json=preset_body(64, 32, seed=9, name="submit-check"),
                    headers=WRITE)
    assert r.status_code == 202, r.text
    body = r.json()
    assert r.headers["location"] == f"{API}/campaigns/{body['id']}"
    assert len(body["id"]) == 32 and body["state"] in ("queued", "running")
    assert body["name"] == "submit-check"
    assert body["counts"] == {"total": 64, "done": 0, "stable": 0, "unstable": 0, "failed": 0,
                              "simulated": 0} or body["state"] == "running"
    assert body["spec"]["n_realisations"] == 64 and body["spec"]["simulation"]["t_end"] == 3.0
    assert body["spec"]["simulation"]["dt"] == 0.01  # merged, not replaced
    wait_for(client, body["id"])


def test_completed_campaign_shows_counts_rate_and_timestamps(client, finished):
    assert finished["state"] == "completed" and finished["error"] is None
    c = finished["counts"]
    assert c["total"] == c["done"] == N
    # one meaning of unstable everywhere: numerical failures are unstable (and counted apart)
    assert c["stable"] + c["unstable"] == N and c["stable"] > 0 and c["failed"] <= c["unstable"]
    assert finished["chunks"] == {"total": N // CHUNK, "done": N // CHUNK, "failed": 0}
    assert finished["progress"] == 1.0 and finished["eta_s"] is None
    assert finished["realisations_per_s"] > 0
    assert finished["created_at"] <= finished["started_at"] <= finished["finished_at"]


def test_yaml_submission_by_content_type(client):
    text = ("name: yaml-check\nn_realisations: 32\nseed: 4\nchunk_size: 32\n"
            "simulation: {t_end: 3.0}\n")
    r = client.post(f"{API}/campaigns", content=text,
                    headers={**WRITE, "Content-Type": "application/yaml"})
    assert r.status_code == 202, r.text
    assert r.json()["name"] == "yaml-check" and r.json()["spec"]["seed"] == 4
    assert wait_for(client, r.json()["id"])["state"] == "completed"


def test_idempotency_key_returns_the_same_campaign(client):
    body = preset_body(32, 32, seed=77, name="idem-check")
    headers = {**WRITE, "Idempotency-Key": "retry-me-1"}
    first = client.post(f"{API}/campaigns", json=body, headers=headers)
    again = client.post(f"{API}/campaigns", json=body, headers=headers)
    assert first.status_code == again.status_code == 202
    assert first.json()["id"] == again.json()["id"]
    assert again.headers["location"] == first.headers["location"]
    listed = client.get(f"{API}/campaigns", params={"name": "idem-check"}, headers=READ).json()
    assert listed["total"] == 1
    other = client.post(f"{API}/campaigns", json={**body, "seed": 78}, headers=headers)
    assert other.status_code == 409 and "Idempotency-Key" in other.json()["detail"]
    wait_for(client, first.json()["id"])


@pytest.mark.parametrize(
    ("body", "loc", "words"),
    [
        ({"preset": "vsm", "n_realisations": 0}, ["body", "n_realisations"], "greater"),
        ({"preset": "nope"}, ["body", "preset"], "not one of"),
        ({"preset": "vsm", "n_realisations": MAX_REALISATIONS + 1},
         ["body", "n_realisations"], "limit"),
        ({"preset": "vsm", "n_realisations": 8, "simulation": {"t_end": 2.0, "dt": 1e-7}},
         ["body", "simulation", "t_end"], "limit"),
        ({"preset": "vsm", "contingency": [{"type": "load_step", "time": 99}]},
         ["body", "contingency", "0", "time"], "must lie in"),
        ({"preset": "vsm", "grid": {"case": "/etc/passwd"}}, ["body", "grid", "case"],
         "neither a built-in case"),
        ({"name": "x", "seed": 1}, ["body", "n_realisations"], "required"),
        ({"preset": "vsm", "bogus": 1}, ["body", "bogus"], "not permitted"),
        ({"preset": "vsm", "parameters": [{"name": "Q99", "low": 1, "high": 2}]},
         ["body", "parameters", 0, "name"], "not one of"),
    ],
)
def test_invalid_specs_give_422_naming_the_field(client, body, loc, words):
    r = client.post(f"{API}/campaigns", json=body, headers=WRITE)
    assert r.status_code == 422, r.text
    errors = r.json()["detail"]
    assert any(e["loc"] == loc and words in e["msg"] for e in errors), errors


def test_bad_bodies_give_clear_errors(client):
    r = client.post(f"{API}/campaigns", content=b"{not json",
                    headers={**WRITE, "Content-Type": "application/json"})
    assert r.status_code == 422 and "invalid JSON at line 1" in r.json()["detail"][0]["msg"]
    r = client.post(f"{API}/campaigns", content=b"[1, 2]",
                    headers={**WRITE, "Content-Type": "application/json"})
    assert r.status_code == 422 and "mapping" in r.json()["detail"][0]["msg"]
    r = client.post(f"{API}/campaigns", content=b"<spec/>",
                    headers={**WRITE, "Content-Type": "application/xml"})
    assert r.status_code == 415 and "application/yaml" in r.json()["detail"]
    r = client.post(f"{API}/campaigns", content=b"[" * 100_000,
                    headers={**WRITE, "Content-Type": "application/json"})
    assert r.status_code == 422 and "nested too deeply" in r.json()["detail"][0]["msg"]
    bomb = "a: &a [x, x]\nb: &b [*a, *a]\nname: *b\n"  # aliases could expand exponentially
    r = client.post(f"{API}/campaigns", content=bomb,
                    headers={**WRITE, "Content-Type": "application/yaml"})
    assert r.status_code == 422 and "aliases" in r.json()["detail"][0]["msg"]
    big = json.dumps({"preset": "vsm", "name": "x" * (2**20)})
    r = client.post(f"{API}/campaigns", content=big,
                    headers={**WRITE, "Content-Type": "application/json"})
    assert r.status_code == 413 and "max_spec_bytes" in r.json()["detail"]


def test_unknown_ids_give_404_without_a_trace(client):
    for path in ("", "/results", "/summary", "/report", "/events"):
        for cid in ("0" * 32, "..", "NOT-HEX", "../../etc"):
            r = client.get(f"{API}/campaigns/{cid}{path}", headers=READ)
            assert r.status_code == 404, (path, cid, r.text)
            assert "Traceback" not in r.text
            if "/" not in cid and cid != "..":  # the URL resolves these to another route
                assert "no campaign" in r.json()["detail"]
    assert client.post(f"{API}/campaigns/{'0' * 32}/cancel", headers=WRITE).status_code == 404
    assert client.delete(f"{API}/campaigns/{'0' * 32}", headers=WRITE).status_code == 404


def test_list_is_paginated_and_filtered(client, finished):
    page = client.get(f"{API}/campaigns", params={"limit": 1}, headers=READ).json()
    assert len(page["items"]) == 1 and page["total"] >= 2 and page["limit"] == 1
    second = client.get(f"{API}/campaigns", params={"limit": 1, "offset": 1},
                        headers=READ).json()
    assert second["items"][0]["id"] != page["items"][0]["id"]
    done = client.get(f"{API}/campaigns", params={"state": "completed", "name": "vsm"},
                      headers=READ).json()
    assert finished["id"] in [c["id"] for c in done["items"]]
    assert all(c["state"] == "completed" and "vsm" in c["name"] for c in done["items"])
    r = client.get(f"{API}/campaigns", params={"state": "sleeping"}, headers=READ)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "state", 0]
    r = client.get(f"{API}/campaigns", params={"limit": 501}, headers=READ)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "limit"]
    assert "500" in r.json()["detail"][0]["msg"]


def test_results_pages_filters_and_downloads(client, finished, data_dir):
    cid = finished["id"]
    url = f"{API}/campaigns/{cid}/results"
    page = client.get(url, params={"limit": 50, "offset": 100}, headers=READ).json()
    assert page["total"] == N and len(page["items"]) == N - 100
    assert [row["index"] for row in page["items"]] == list(range(100, N))
    assert {"M22", "D22", "stable", "mu_ts"} <= set(page["columns"])
    with Store.open(data_dir) as store:
        table = store.read_results(cid)
    stable = client.get(url, params={"verdict": "stable", "limit": 500}, headers=READ).json()
    assert stable["total"] == int(table["stable"].sum()) > 0
    assert all(row["stable"] for row in stable["items"])
    ranged = client.get(url, params={"range": ["M22:1:", "D22::10"], "limit": 500},
                        headers=READ).json()
    expect = table[(table["M22"] >= 1) & (table["D22"] <= 10)]
    assert [r["index"] for r in ranged["items"]] == expect["index"].tolist()
    for bad in ("M22", "Q1:0:1", "M22:x:1", "M22:0:inf"):
        r = client.get(url, params={"range": bad}, headers=READ)
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "range"], bad
    csv = client.get(url, params={"format": "csv"}, headers=READ)
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    assert f"campaign-{cid}.csv" in csv.headers["content-disposition"]
    assert pd.read_csv(io.StringIO(csv.text))["index"].tolist() == list(range(N))
    pq = client.get(url, params={"format": "parquet", "verdict": "unstable"}, headers=READ)
    assert pq.status_code == 200
    df = pd.read_parquet(io.BytesIO(pq.content))
    assert df["index"].tolist() == table.loc[~table["stable"], "index"].tolist()


def test_summary_and_report(client, finished):
    cid = finished["id"]
    summary = client.get(f"{API}/campaigns/{cid}/summary", headers=READ)
    assert summary.status_code == 200
    s = summary.json()
    assert s["counts"]["total"] == N and s["campaign"]["id"] == cid
    assert set(s["parameters"]) == {"M22", "D22", "D11", "K11"}
    assert len(s["parameters"]["M22"]["bins"]) == 20 and s["top"]
    fewer = client.get(f"{API}/campaigns/{cid}/summary", params={"bins": 5, "top_n": 1},
                       headers=READ).json()
    assert len(fewer["parameters"]["M22"]["bins"]) == 5 and len(fewer["top"]) == 1
    report = client.get(f"{API}/campaigns/{cid}/report", headers=READ)
    assert report.status_code == 200 and report.headers["content-type"].startswith("text/html")
    assert "<html" in report.text.lower() and cid in report.text


def test_events_stream_progress_and_resume_with_last_event_id(client):
    cid = client.post(f"{API}/campaigns", json=preset_body(N, CHUNK, seed=2, name="sse-check"),
                      headers=WRITE).json()["id"]
    with client.stream("GET", f"{API}/campaigns/{cid}/events", headers=READ) as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        events = parse_sse("".join(stream.iter_text()))
    progress = [e for e in events if e["event"] == "progress"]
    assert [e["id"] for e in progress] == ["1", "2", "3", "4"]
    assert progress[-1]["data"]["done"] == N and progress[-1]["data"]["chunks_finished"] == 4
    assert sorted(e["data"]["chunk"] for e in progress) == [0, 1, 2, 3]
    assert events[0]["event"] == "state" and "id" not in events[0]
    assert events[-1] == {"event": "end", "data": {"id": cid, "state": "completed"}}
    states = [e["data"]["state"] for e in events if e["event"] == "state"]
    assert states[-1] == "completed"
    with client.stream("GET", f"{API}/campaigns/{cid}/events",
                       headers={**READ, "Last-Event-ID": "2"}) as stream:
        again = parse_sse("".join(stream.iter_text()))
    assert [e["id"] for e in again if e["event"] == "progress"] == ["3", "4"]
    assert [e["data"] for e in again if e["event"] == "progress"] == [
        e["data"] for e in progress[2:]]


def test_one_chunk_campaign_moves_in_the_campaign_object_and_the_events(client):
    """Progress per realisation: a single chunk of 128 shows more than two values of
    counts.simulated (and of progress) before it ends, in the SSE state events. No eigen
    screening (screened realisations count whole at once) and 20 s each: the chunk takes a few
    seconds even on an idle core, several of the events' 0.5 s polls."""
    n = 128
    body = preset_body(n, n, seed=11, name="one-chunk",
                       simulation={"t_end": 20.0, "screen_eigen": False})
    cid = client.post(f"{API}/campaigns", json=body, headers=WRITE).json()["id"]
    with client.stream("GET", f"{API}/campaigns/{cid}/events", headers=READ) as stream:
        events = parse_sse("".join(stream.iter_text()))
    states = [e["data"] for e in events if e["event"] == "state"]
    before = [s["counts"]["simulated"] for s in states if s["counts"]["done"] == 0]
    assert len(set(before)) > 2, before
    # <= n: the last realisation can be reported simulated before its chunk is stored
    assert before == sorted(before) and all(0 <= v <= n for v in before)
    assert all(s["progress"] == pytest.approx(s["counts"]["simulated"] / n) for s in states)
    end = client.get(f"{API}/campaigns/{cid}", headers=READ).json()
    assert end["state"] == "completed" and end["counts"]["simulated"] == end["counts"]["done"] == n


def test_cancel_keeps_finished_chunks_and_delete_is_refused_while_running(client, data_dir):
    body = preset_body(4000, 50, seed=3, name="cancel-check")
    cid = client.post(f"{API}/campaigns", json=body, headers=WRITE).json()["id"]
    running = wait_for(client, cid, states=("running",), done_at_least=50)
    assert running["realisations_per_s"] > 0 and running["eta_s"] > 0
    refused = client.delete(f"{API}/campaigns/{cid}", headers=WRITE)
    assert refused.status_code == 409 and "cancel it" in refused.json()["detail"]
    r = client.post(f"{API}/campaigns/{cid}/cancel", headers=WRITE)
    assert r.status_code == 202 and r.json()["state"] in ("cancelling", "cancelled")
    t0 = time.monotonic()
    final = wait_for(client, cid, timeout=30)
    assert final["state"] == "cancelled" and time.monotonic() - t0 < 10
    assert 0 < final["counts"]["done"] < 4000
    rows = client.get(f"{API}/campaigns/{cid}/results", params={"limit": 1},
                      headers=READ).json()
    assert rows["total"] == final["counts"]["done"]  # finished chunks are kept
    assert client.post(f"{API}/campaigns/{cid}/cancel", headers=WRITE).status_code == 202
    assert client.delete(f"{API}/campaigns/{cid}", headers=WRITE).status_code == 204
    assert client.get(f"{API}/campaigns/{cid}", headers=READ).status_code == 404
    assert not (data_dir / "results" / cid).exists()


def test_cancel_of_a_completed_campaign_is_a_conflict(client, finished):
    r = client.post(f"{API}/campaigns/{finished['id']}/cancel", headers=WRITE)
    assert r.status_code == 409 and "completed" in r.json()["detail"]


def test_cases_upload_list_and_use(client):
    raw = resources.files("simcore.cases").joinpath("wscc9.json").read_bytes()
    data = json.loads(raw)
    data["name"] = "wscc9-uploaded"
    r = client.post(f"{API}/cases", files={"file": ("my grid.JSON", json.dumps(data))},
                    headers=WRITE)
    assert r.status_code == 201, r.text
    up = r.json()
    assert up["source"] == "uploaded" and up["name"] == "wscc9-uploaded"
    assert up["buses"] == 9 and up["generators"] == 3 and up["filename"] == "my grid.JSON"
    assert r.headers["location"] == f"{API}/cases/{up['id']}"
    listed = client.get(f"{API}/cases", headers=READ).json()
    assert {"wscc9", up["id"]} <= {c["id"] for c in listed["items"]}
    assert ".json" in listed["formats"]
    sub = client.post(f"{API}/campaigns", json=preset_body(32, 32, grid={"case": up["id"]}),
                      headers=WRITE)
    assert sub.status_code == 202, sub.text
    done = wait_for(client, sub.json()["id"])
    assert done["state"] == "completed"
    stored = done["spec"]  # names the case by its id, not by a server path: submit it again
    assert stored["grid"]["case"] == up["id"]
    again = client.post(f"{API}/campaigns", json=stored, headers=WRITE)
    assert again.status_code == 202 and again.json()["spec"]["grid"] == stored["grid"]
    wait_for(client, again.json()["id"])
    elsewhere = {**stored, "grid": {**stored["grid"], "case": f"/tmp/{up['id']}.json"}}
    r = client.post(f"{API}/campaigns", json=elsewhere, headers=WRITE)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "grid", "case"]

    broken = client.post(f"{API}/cases", files={"file": ("bad.json", '{"name": "x"')},
                         headers=WRITE)
    assert broken.status_code == 422 and "bad.json: line 1" in broken.json()["detail"][0]["msg"]
    missing = client.post(f"{API}/cases", files={"file": ("x.json", '{"name": "x"}')},
                          headers=WRITE)
    assert missing.status_code == 422 and "base_mva" in missing.json()["detail"][0]["msg"]
    deep = client.post(f"{API}/cases", files={"file": ("deep.json", "[" * 50_000)},
                       headers=WRITE)
    assert deep.status_code == 422 and "deep.json" in deep.json()["detail"][0]["msg"]
    r = client.post(f"{API}/cases", files={"file": ("grid.xlsx", "x")}, headers=WRITE)
    assert r.status_code == 415 and "unknown case format" in r.json()["detail"], r.text
    for name in ("case9.m", "grid.raw"):  # formats with a loader: their errors name the file
        r = client.post(f"{API}/cases", files={"file": (name, "x")}, headers=WRITE)
        assert r.status_code == 422 and name in r.json()["detail"][0]["msg"], r.text
    big = client.post(f"{API}/cases", files={"file": ("big.json", "x" * (200 * 1024))},
                      headers=WRITE)
    assert big.status_code == 413 and "max_upload_bytes" in big.json()["detail"]
    form = client.post(f"{API}/cases", data={"file": "1"}, headers=WRITE)
    assert form.status_code == 415 and "multipart/form-data" in form.json()["detail"]
    nofile = client.post(f"{API}/cases", files={"other": ("a.json", "{}")}, headers=WRITE)
    assert nofile.status_code == 422 and nofile.json()["detail"][0]["loc"] == ["body", "file"]
    before = {c["id"] for c in client.get(f"{API}/cases", headers=READ).json()["items"]}
    assert before == {c["id"] for c in listed["items"]}  # nothing kept from failed uploads


def test_matpower_and_raw_dyr_uploads_are_read_by_their_loaders(client):
    data = Path(__file__).parents[1] / "data"
    m = client.post(f"{API}/cases", headers=WRITE,
                    files={"file": ("case9.m", (data / "wscc9_matpower.m").read_bytes())})
    assert m.status_code == 201, m.text
    assert m.json()["format"] == "MATPOWER" and m.json()["buses"] == 9
    raw = client.post(f"{API}/cases", headers=WRITE,
                      files={"file": ("wscc9.raw", (data / "wscc9_v33.raw").read_bytes()),
                             "dyr": ("wscc9.dyr", (data / "wscc9.dyr").read_bytes())})
    assert raw.status_code == 201, raw.text
    up = raw.json()
    assert up["format"] == "PSS/E RAW" and up["name"] == "wscc9" and up["generators"] == 3
    listed = client.get(f"{API}/cases", headers=READ).json()
    assert {".m", ".raw"} <= set(listed["formats"])
    sub = client.post(f"{API}/campaigns", json=preset_body(32, 32, grid={"case": up["id"]}),
                      headers=WRITE)
    assert sub.status_code == 202, sub.text
    assert wait_for(client, sub.json()["id"])["state"] == "completed"


def test_presets_and_health(client):
    presets = client.get(f"{API}/presets", headers=READ).json()["items"]
    assert {p["name"] for p in presets} == {"vsm", "vsm_extended", "vsm_coupled", "dvsm",
                                            "activsg2000_vsm", "activsg2000_vsm_coupled",
                                            "activsg2000_dvsm"}
    assert all(p["spec"]["n_realisations"] > 0 for p in presets)
    health = client.get(f"{API}/health")  # no key needed
    assert health.status_code == 200
    h = health.json()
    assert h["status"] == "ok" and h["database"]["ok"] and h["scheduler"]["ok"]
    assert h["scheduler"]["workers"] == 2
    assert isinstance(h["running"], int)  # a count: ids are not shown without a key
