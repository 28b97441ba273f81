"""Specs submitted to the service: uploaded cases named by content (the same hash on every
server), the check against the case done once at submission, its facts stored, and readers
(``GET /results``, the dashboard's points) that never open the case again; databases written
before (a server path in the spec, no stored facts) still read."""

from __future__ import annotations

import json
import shutil
import uuid
from importlib import resources
from types import SimpleNamespace

import pandas as pd
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import text

import campaigns.spec as spec_mod
from campaigns.cases import upload_case
from campaigns.orchestrate import submit_campaign
from campaigns.spec import parse_spec, spec_hash
from campaigns.stored import campaign_facts, campaign_spec
from campaigns.views import sample_points
from service.api import routes_results
from service.api.auth import read_access
from service.api.deps import ProductCache
from service.api.settings import ServiceSettings
from service.api.submit import BodyError, build_spec
from storage import Store
from storage.casefiles import content_id, write_case_files

API = "/api/v1"
CASE = resources.files("simcore.cases").joinpath("wscc9.json").read_bytes()
BODY = {"name": "by-content", "n_realisations": 4, "seed": 3, "chunk_size": 2,
        "parameters": [{"name": "M22", "low": 0.1, "high": 10.0},
                       {"name": "D12", "low": 0.1, "high": 10.0, "devices": [2, 3]}],
        "ties": {"D21": "D12"}, "simulation": {"t_end": 3.0}}


def _settings(data_dir) -> ServiceSettings:
    return ServiceSettings(data_dir=data_dir)


def _submit(store: Store, body: dict):
    spec = build_spec(body, store, _settings(store.data_dir))
    return submit_campaign(store, spec, code_version="test")


def _results_app(store: Store) -> TestClient:
    """The results router alone, on ``store`` (no cluster, no keys)."""
    app = FastAPI()
    app.include_router(routes_results.router, prefix=API)
    app.dependency_overrides[read_access] = lambda: None
    app.state.services = SimpleNamespace(store=store, settings=_settings(store.data_dir),
                                         cache=ProductCache())
    return TestClient(app)


def _finish(store: Store, rec) -> None:
    """Two done chunks of made-up rows (the results routes read whatever the rows hold)."""
    for index in range(rec.n_chunks):
        rows = list(rec.chunk_range(index))
        df = pd.DataFrame({"index": rows, "M22": [0.5 + i for i in rows],
                           "D12@bus2": 1.0, "D12@bus3": 2.0, "D21@bus2": 1.0, "D21@bus3": 2.0,
                           "sign": 1.0, "stable": [i % 2 == 0 for i in rows], "sim_ok": True,
                           "failure_reason": None,
                           "mu_ts": [0.1 * i for i in rows], "wall_time_s": 0.01})
        store.mark_chunk_running(rec.id, index)
        store.write_chunk(rec.id, index, df)
        store.record_chunk(rec.id, index, wall_s=0.02, rows=len(rows), stable=1, unstable=1,
                           failed=0)


@pytest.fixture
def counted_loads(monkeypatch):
    """The case files the spec layer loads, by path (caches emptied before and after)."""
    calls: list[str] = []
    real = spec_mod.load_case
    monkeypatch.setattr(spec_mod, "load_case", lambda p, *a: calls.append(str(p)) or real(p, *a))
    spec_mod._file_case.cache_clear()
    yield calls
    spec_mod._file_case.cache_clear()


def test_the_same_case_and_spec_get_the_same_id_and_hash_on_two_servers(tmp_path):
    a, b = Store.open(tmp_path / "server-a"), Store.open(tmp_path / "elsewhere" / "server-b")
    up_a = upload_case(a, "grid.json", CASE)
    up_b = upload_case(b, "another name.json", CASE)
    assert up_a.id == up_b.id == content_id({".json": CASE})
    rec_a = _submit(a, {**BODY, "grid": {"case": up_a.id}})
    rec_b = _submit(b, {**BODY, "grid": {"case": up_b.id}})
    assert rec_a.spec_hash == rec_b.spec_hash
    assert str(tmp_path) not in rec_a.spec_json and json.loads(rec_a.spec_json)["grid"][
        "case"] == up_a.id
    exported = json.loads(rec_a.spec_json)  # GET /campaigns/{id} shows it so
    assert _submit(b, exported).spec_hash == rec_a.spec_hash
    # a spec stored before ids replaced paths names this server's file: read as the id
    legacy = {**exported, "grid": {**exported["grid"], "case": str(b.case_path(up_b.id))}}
    assert _submit(b, legacy).spec_hash == rec_a.spec_hash
    with pytest.raises(BodyError) as exc:
        _submit(b, {**exported, "grid": {"case": "0" * 32}})
    assert exc.value.detail[0]["loc"] == ["body", "grid", "case"]
    # the built-in cases keep their names
    assert json.loads(_submit(a, BODY).spec_json)["grid"]["case"] == "wscc9"


def test_uploading_the_same_files_again_gives_the_recorded_case(tmp_path):
    store = Store.open(tmp_path)
    first = upload_case(store, "a.json", CASE)
    again = upload_case(store, "b.json", CASE)
    assert again == first and len(store.list_cases()) == 1
    store.discard_case(first.id, [".json"])  # a failed twin upload never removes its files
    assert store.case_path(first.id).read_bytes() == CASE
    other = json.loads(CASE) | {"name": "renamed"}
    assert upload_case(store, "a.json", json.dumps(other).encode()).id != first.id


def test_the_check_runs_at_submission_and_readers_never_open_the_case(tmp_path, counted_loads):
    store = Store.open(tmp_path / "data")
    up = upload_case(store, "grid.json", CASE)
    bad = {**BODY, "grid": {"case": up.id},
           "contingency": [{"type": "load_step", "bus": 42, "p": 0.1, "q": 0.0}]}
    with pytest.raises(BodyError) as exc:
        _submit(store, bad)
    assert exc.value.detail[0]["loc"] == ["body", "contingency", "0", "bus"]
    counted_loads.clear()
    spec_mod._file_case.cache_clear()
    rec = _submit(store, {**BODY, "grid": {"case": up.id}})
    assert counted_loads == [str(store.case_path(up.id))]  # the check: once
    facts = json.loads(store.get_spec_facts(rec.spec_hash))
    assert facts["device_buses"] == [1, 2, 3] and facts["case"] == up.id
    read = campaign_spec(store, rec)  # what runs, reports and derived campaigns start from
    assert read.case_file == str(store.case_path(up.id))
    assert read.model_dump(mode="json")["grid"]["case"] == up.id  # derived specs keep the id
    _finish(store, rec)
    counted_loads.clear()
    store.case_path(up.id).rename(tmp_path / "moved-away.json")
    http = _results_app(store)
    r = http.get(f"{API}/campaigns/{rec.id}/results",
                 params={"range": ["M22:1:", "D21@bus3::5", "sign:0:"], "verdict": "unstable"})
    assert r.status_code == 200, r.text
    assert [row["index"] for row in r.json()["items"]] == [1, 3]
    bad_range = http.get(f"{API}/campaigns/{rec.id}/results", params={"range": "M33:1:2"})
    assert bad_range.status_code == 422 and "D21@bus2" in bad_range.text
    points = sample_points(store, store.get_campaign(rec.id))
    assert points["parameters"] == ["M22", "D12@bus2", "D12@bus3"] and points["total"] == 4
    assert counted_loads == []


def _old_database(data_dir) -> tuple[str, str]:
    """A data directory as the code before content ids wrote it: a case under a uuid4 id, a
    spec naming it by its server path (hashed so), schema version 2 without stored facts.
    Returns (campaign id, case file path)."""
    store = Store.open(data_dir)
    case_id = uuid.uuid4().hex
    write_case_files(data_dir, case_id, {".json": CASE})
    store.add_case(case_id, name="wscc9", filename="grid.json", suffixes=[".json"],
                   size=len(CASE), info_json=json.dumps({"buses": 9, "generators": 3,
                                                         "branches": 9, "loads": 3}))
    path = str(store.case_path(case_id))
    spec = parse_spec({**BODY, "grid": {"case": path}})
    rec = store.create_campaign(name=spec.name, spec_json=spec.to_json(),
                                spec_hash=spec_hash(spec), code_version="0.old",
                                total=spec.n_realisations, chunk_size=spec.chunk_size)
    _finish(store, rec)
    with store.engine.connect() as conn:
        conn.execute(text("DROP TABLE spec_facts"))
        conn.exec_driver_sql("PRAGMA user_version=2")
        conn.commit()
    store.close()
    return rec.id, path


def test_a_database_written_before_reads_and_gets_its_facts_once(tmp_path, counted_loads):
    old_dir = tmp_path / "old"
    cid, old_path = _old_database(old_dir)
    moved = tmp_path / "moved"  # the data directory moved since: the spec's path is stale
    shutil.copytree(old_dir, moved)
    shutil.rmtree(old_dir)
    store = Store.open(moved)
    rec = store.get_campaign(cid)
    assert store.get_spec_facts(rec.spec_hash) is None
    spec = campaign_spec(store, rec)  # the stored path's id, bound to this store's file
    assert spec.grid.case == old_path and spec.case_file == str(moved / "cases" /
                                                                  old_path.rsplit("/", 1)[1])
    counted_loads.clear()
    http = _results_app(store)
    first = http.get(f"{API}/campaigns/{cid}/results", params={"range": "D21@bus2:0:"})
    assert first.status_code == 200 and first.json()["total"] == 4
    assert counted_loads == [spec.case_file]  # once, for the facts, stored now
    assert campaign_facts(store, rec).case == old_path
    (moved / "cases" / old_path.rsplit("/", 1)[1]).unlink()
    again = http.get(f"{API}/campaigns/{cid}/results", params={"range": "M22::2"})
    assert again.status_code == 200 and again.json()["total"] == 2
    assert len(counted_loads) == 1
