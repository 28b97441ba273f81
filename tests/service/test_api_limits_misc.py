"""The smaller hardening items: per-key queue and submission-rate limits, DELETE /cases/{id}
and the total upload size, /health hiding the scheduler address without a key, keys from a
file, query strings redacted in the access log, and a data directory that cannot be written
(one line, exit 2).

The real app with its lifespan (SQLite under ``tmp_path``, an embedded one-worker cluster),
``max_concurrent=0``: nothing is simulated.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import sqlite3
import subprocess
from importlib import resources

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.middleware import RedactKeysInAccessLog, redact_query
from service.api.settings import ServiceSettings
from service.cli import main
from storage import Store
from storage.db import SCHEMA_VERSION
from tests.service.api_helpers import API, READ, READ_KEY, WRITE, WRITE_KEY

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
OTHER_KEY = "test-other-write-key-0123456789"
OTHER = {"X-API-Key": OTHER_KEY}
THIRD_KEY = "test-third-write-key-0123456789"
THIRD = {"X-API-Key": THIRD_KEY}
CASE = resources.files("simcore.cases").joinpath("wscc9.json").read_bytes()
BODY = {"preset": "vsm", "n_realisations": 8, "chunk_size": 8, "seed": 1}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    keys = tmp_path_factory.mktemp("keys") / "keys.txt"
    keys.write_text(f"# the test keys\n{WRITE_KEY}\n{READ_KEY}:read, {OTHER_KEY}\n"
                    f"{THIRD_KEY}:write  # another\n")
    settings = ServiceSettings(
        data_dir=tmp_path_factory.mktemp("misc-data"), workers=1, max_concurrent=0,
        api_key_file=keys, max_queued_per_key=2, max_submissions_per_hour=3,
        max_uploads_total_bytes=int(1.5 * len(CASE)))
    with TestClient(create_app(settings)) as c:
        yield c


def test_keys_come_from_the_key_file(client):
    assert client.get(f"{API}/campaigns", headers=READ).status_code == 200
    assert client.post(f"{API}/campaigns", json=BODY, headers=READ).status_code == 403
    assert client.get(f"{API}/campaigns", headers={"X-API-Key": "nope"}).status_code == 401


def test_queued_campaigns_are_limited_per_key(client):
    for _ in range(2):
        assert client.post(f"{API}/campaigns", json=BODY, headers=WRITE).status_code == 202
    r = client.post(f"{API}/campaigns", json=BODY, headers=WRITE)
    assert r.status_code == 429 and "max_queued_per_key" in r.text, r.text
    assert r.headers["retry-after"] == "30"
    assert client.post(f"{API}/campaigns", json=BODY, headers=OTHER).status_code == 202


def test_cancelled_campaigns_count_against_the_submission_rate(client):
    for _ in range(3):  # submit and cancel at once: never more than one queued
        r = client.post(f"{API}/campaigns", json=BODY, headers=THIRD)
        assert r.status_code == 202, r.text
        c = client.post(f"{API}/campaigns/{r.json()['id']}/cancel", headers=THIRD)
        assert c.json()["state"] == "cancelled"
    r = client.post(f"{API}/campaigns", json=BODY, headers=THIRD)
    assert r.status_code == 429 and "cancelled ones included" in r.text, r.text


def _upload(client, name: str):
    data = json.loads(CASE)
    data["name"] = name
    return client.post(f"{API}/cases", files={"file": (f"{name}.json", json.dumps(data))},
                       headers=OTHER)


def test_delete_case_is_refused_while_a_campaign_uses_it(client):
    up = _upload(client, "grid-a")
    assert up.status_code == 201, up.text
    case_id = up.json()["id"]
    assert _upload(client, "grid-b").status_code == 413  # over max_uploads_total_bytes
    assert "max_uploads_total_bytes" in _upload(client, "grid-b").text
    sub = client.post(f"{API}/campaigns", json={**BODY, "grid": {"case": case_id}},
                      headers=OTHER)
    assert sub.status_code == 202, sub.text
    r = client.delete(f"{API}/cases/{case_id}", headers=OTHER)
    assert r.status_code == 409 and sub.json()["id"] in r.text, r.text
    assert client.delete(f"{API}/cases/{case_id}", headers=READ).status_code == 403
    client.post(f"{API}/campaigns/{sub.json()['id']}/cancel", headers=OTHER)
    assert client.delete(f"{API}/campaigns/{sub.json()['id']}", headers=OTHER).status_code == 204
    assert client.delete(f"{API}/cases/{case_id}", headers=OTHER).status_code == 204
    assert client.get(f"{API}/cases/{case_id}", headers=READ).status_code == 404
    assert client.delete(f"{API}/cases/{case_id}", headers=OTHER).status_code == 404
    assert _upload(client, "grid-b").status_code == 201  # the space came back


def test_health_shows_the_scheduler_address_only_with_a_key(client):
    anonymous = client.get(f"{API}/health").json()
    assert anonymous["scheduler"]["address"] is None and anonymous["scheduler"]["workers"] == 1
    assert anonymous["status"] == "ok" and anonymous["database"]["writable"] is True
    keyed = client.get(f"{API}/health", headers=READ).json()
    assert keyed["scheduler"]["address"].startswith("tcp://127.0.0.1:")
    assert client.get(f"{API}/health", headers={"X-API-Key": "wrong"}).json()[
        "scheduler"]["address"] is None


def test_query_strings_with_keys_are_redacted_in_the_access_log():
    assert redact_query("/api/v1/campaigns?api_key=SECRET&limit=5") == \
        "/api/v1/campaigns?api_key=REDACTED&limit=5"
    assert redact_query("/x?Token=a%20b&X-Api-Key=k&key=&q=1") == \
        "/x?Token=REDACTED&X-Api-Key=REDACTED&key=REDACTED&q=1"
    assert redact_query("/x?name=key") == "/x?name=key"
    record = logging.LogRecord("uvicorn.access", logging.INFO, "", 0, '%s - "%s %s HTTP/%s" %d',
                               ("127.0.0.1:1", "GET", "/a?access_token=SECRET", "1.1", 200),
                               None)
    assert RedactKeysInAccessLog().filter(record)
    assert "SECRET" not in record.getMessage() and "access_token=REDACTED" in record.getMessage()


def _one_line_error(capsys, *argv) -> str:
    assert main(["serve", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gsc: error: ") and err.count("\n") == 1, err
    return err


def test_a_key_file_that_cannot_be_read_is_one_line(tmp_path, capsys):
    err = _one_line_error(capsys, "--api-key-file", str(tmp_path / "missing"))
    assert "--api-key-file" in err and "cannot read" in err
    bad = tmp_path / "bad"
    bad.write_text("has space\n")
    err = _one_line_error(capsys, "--api-key-file", str(bad))
    assert "entry 1" in err and "has space" not in err  # never the key itself


def test_a_data_dir_that_cannot_be_created_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    err = _one_line_error(capsys, "--data-dir", str(blocker / "data"))
    assert "--data-dir" in err and str(blocker / "data") in err and "Traceback" not in err


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("mount"), reason="needs root, mount")
def test_a_read_only_data_dir_is_one_line(tmp_path, capsys):
    data = tmp_path / "ro"
    data.mkdir()
    with Store.open(data):
        pass  # a database exists
    subprocess.run(["mount", "--bind", "-o", "ro", str(data), str(data)], check=True)
    try:
        err = _one_line_error(capsys, "--data-dir", str(data))
    finally:
        subprocess.run(["umount", str(data)], check=False)
    assert "--data-dir" in err and str(data) in err and "sqlalchemy" not in err.lower()


def test_an_old_database_gets_the_submitter_column(tmp_path):
    with Store.open(tmp_path):
        pass
    db = tmp_path / "campaigns.sqlite"
    with sqlite3.connect(db) as conn:  # what schema version 1 had
        conn.execute("ALTER TABLE campaigns DROP COLUMN submitter")
        conn.execute("PRAGMA user_version=1")
    with Store.open(tmp_path) as store:
        rec = store.create_campaign(name="x", spec_json="{}", spec_hash="h", code_version="v",
                                    total=2, chunk_size=1, submitter="key:abc")
        assert store.count_submitted("key:abc") == 1 and rec.state == "queued"
    with sqlite3.connect(db) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION


def test_a_retry_with_its_idempotency_key_is_answered_over_the_limits(client):
    """OTHER has one campaign queued (of its limit of 2): one more with a key fills it."""
    key = {**OTHER, "Idempotency-Key": "retry-0001"}
    first = client.post(f"{API}/campaigns", json={**BODY, "seed": 77}, headers=key)
    assert first.status_code == 202, first.text
    over = client.post(f"{API}/campaigns", json=BODY, headers=OTHER)
    assert over.status_code == 429 and "max_queued_per_key" in over.text  # the limit ...
    again = client.post(f"{API}/campaigns", json={**BODY, "seed": 77}, headers=key)
    assert again.status_code == 202 and again.json()["id"] == first.json()["id"]  # ... a retry
