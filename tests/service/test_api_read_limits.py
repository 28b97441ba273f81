"""Reads that could overload the server: event streams (one database reader per campaign, caps
per key and in all), re-simulations (their own bounded pool, a per-key limit) and streamed
CSV / Parquet exports.

The real app on uvicorn (127.0.0.1, a thread of this process, its lifespan: an embedded
one-worker cluster, SQLite under ``tmp_path``), real HTTP with httpx: event streams need a
server that sends while the client reads.
"""

from __future__ import annotations

import io
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pandas as pd
import pytest
import uvicorn

from service.api.app import create_app
from service.api.settings import ServiceSettings
from storage import Store, parquet
from tests.service.api_helpers import API, READ, READ_KEY, WRITE, WRITE_KEY, preset_body
from tests.service.procs import free_port

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
MAX_STREAMS, PER_KEY = 3, 2


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data = tmp_path_factory.mktemp("read-limits")
    app = create_app(ServiceSettings(
        data_dir=data, workers=1, max_concurrent=1, api_keys=f"{WRITE_KEY},{READ_KEY}:read",
        events_poll_s=0.1, max_streams=MAX_STREAMS, max_streams_per_key=PER_KEY,
        resim_workers=1, max_resim_per_key=1))
    port = free_port()
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 120
    while not srv.started:
        assert thread.is_alive() and time.monotonic() < deadline, "the server did not start"
        time.sleep(0.1)
    with httpx.Client(base_url=f"http://127.0.0.1:{port}{API}", timeout=60) as http:
        yield app, http, data
    srv.should_exit = True
    thread.join(60)


def _wait(http, cid: str, states, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        body = http.get(f"/campaigns/{cid}", headers=READ).json()
        if body["state"] in states:
            return body
        assert time.monotonic() < deadline, body
        time.sleep(0.1)


@pytest.fixture(scope="module")
def finished(server):
    _, http, _ = server
    r = http.post("/campaigns", json=preset_body(24, 8, seed=3), headers=WRITE)
    assert r.status_code == 202, r.text
    return _wait(http, r.json()["id"], ("completed",))


@pytest.fixture
def running(server, finished):
    """A campaign that runs for the whole test (cancelled at its end)."""
    _, http, _ = server
    r = http.post("/campaigns", json=preset_body(4000, 8, seed=4), headers=WRITE)
    cid = r.json()["id"]
    _wait(http, cid, ("running",))
    yield cid
    http.post(f"/campaigns/{cid}/cancel", headers=WRITE)
    _wait(http, cid, ("cancelled", "completed"))


def test_event_streams_share_one_reader_and_are_capped(server, running):
    app, http, _ = server
    hub = app.state.services.events
    url = f"/campaigns/{running}/events"
    with http.stream("GET", url, headers=WRITE) as a, http.stream("GET", url, headers=WRITE) as b:
        assert a.status_code == b.status_code == 200
        lines = a.iter_lines(), b.iter_lines()  # kept: a dropped iterator closes its stream
        assert all(next(it).startswith("retry:") for it in lines)
        deadline = time.monotonic() + 10
        while len(hub._feeds) != 1 or hub.open_streams != 2:  # one poller for both streams
            assert time.monotonic() < deadline, (hub._feeds, hub.open_streams)
            time.sleep(0.05)
        third = http.get(url, headers=WRITE)  # a third stream for this key
        assert third.status_code == 429 and "max_streams_per_key" in third.text
        assert third.headers["retry-after"]
        with http.stream("GET", url, headers=READ) as c:  # another key: its own count
            assert c.status_code == 200
            c_lines = c.iter_lines()
            assert next(c_lines).startswith("retry:")
            over = http.get(url, headers=READ)
            assert over.status_code == 429 and "max_streams" in over.text, over.text
    deadline = time.monotonic() + 10
    while hub.open_streams or hub._feeds:  # closed streams give their slots back
        assert time.monotonic() < deadline, (hub.open_streams, hub._feeds)
        time.sleep(0.05)
    with http.stream("GET", url, headers=WRITE) as again:
        assert again.status_code == 200


def test_events_of_a_finished_campaign_end_the_stream(server, finished):
    _, http, _ = server
    r = http.get(f"/campaigns/{finished['id']}/events", headers=READ)
    text = r.text
    assert r.status_code == 200 and text.count("event: progress") == 3
    assert text.rstrip().endswith('"state": "completed"}') and "event: end" in text
    r = http.get(f"/campaigns/{finished['id']}/events",
                 headers={**READ, "Last-Event-ID": "2"})
    assert r.text.count("event: progress") == 1 and "id: 3" in r.text


def test_resimulations_are_limited_per_key(server, finished):
    _, http, _ = server
    url = f"/campaigns/{finished['id']}/realisations"

    def get(i: int, headers: dict) -> int:
        return http.get(f"{url}/{i}", headers=headers, params={"max_points": 50}).status_code

    with ThreadPoolExecutor(4) as pool:
        codes = list(pool.map(lambda i: get(i, WRITE), range(4)))
    assert 200 in codes and 429 in codes and set(codes) <= {200, 429}, codes
    r = http.get(f"{url}/5", headers=WRITE)
    assert r.status_code == 200  # the slot came back
    busy = []
    with ThreadPoolExecutor(2) as pool:
        busy = list(pool.map(lambda h: get(10, h), [WRITE, READ]))  # one per key: both served
    assert busy == [200, 200]


def test_429_of_a_resimulation_names_the_limit(server, finished):
    _, http, _ = server
    url = f"/campaigns/{finished['id']}/realisations"
    with ThreadPoolExecutor(3) as pool:
        responses = list(pool.map(lambda i: http.get(f"{url}/{i}", headers=READ,
                                                     params={"max_points": 20}),
                                  range(11, 14)))
    refused = [r for r in responses if r.status_code == 429]
    assert refused and all("max_resim_per_key" in r.text for r in refused)


def test_csv_and_parquet_exports_are_streamed_and_whole(server, finished):
    _, http, data = server
    cid = finished["id"]
    with Store.open(data) as store:
        df = store.read_results(cid)
    with http.stream("GET", f"/campaigns/{cid}/results", params={"format": "csv"},
                     headers=READ) as r:
        assert r.status_code == 200 and "content-length" not in r.headers  # streamed
        assert r.headers["content-disposition"] == f'attachment; filename="campaign-{cid}.csv"'
        text = r.read().decode()
    assert text == df.to_csv(index=False)
    r = http.get(f"/campaigns/{cid}/results", params={"format": "parquet"}, headers=READ)
    got = pd.read_parquet(io.BytesIO(r.content))
    pd.testing.assert_frame_equal(got, df)
    r = http.get(f"/campaigns/{cid}/results", params={"format": "csv", "verdict": "failed",
                                                       "range": "M22:1e9:"}, headers=READ)
    assert r.text == df.iloc[:0].to_csv(index=False)  # filtered to nothing: the header


def test_iter_results_reads_a_few_files_at_a_time(server, finished):
    _, _, data = server
    cid = finished["id"]
    with Store.open(data) as store:
        whole = store.read_results(cid)
    tables = list(parquet.iter_results(data, cid, files_per_batch=1))
    assert [t.num_rows for t in tables] == [8, 8, 8]
    joined = pd.concat([t.to_pandas() for t in tables], ignore_index=True)
    pd.testing.assert_frame_equal(joined, whole)
