"""API keys on the real app: every mutating route (taken from the app's route table, as its
OpenAPI document lists it, so a new one is covered without editing this file) refuses a request
without a key (401), with a wrong key (401) and with a read-only key (403). Reads need a key
unless ``open_reads`` is set.

Auth is decided before the service's resources are touched, so these tests use the app without
its lifespan (no dask cluster): a request that passes auth gets 503 (service not started) where
it needs them.
"""

from __future__ import annotations

import logging
import re

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.auth import KeyRing
from service.api.settings import ServiceSettings, parse_api_keys
from tests.service.api_helpers import READ, READ_KEY, WRITE, WRITE_KEY

MUTATING = {"POST", "PUT", "PATCH", "DELETE"}
OPEN = {"/api/v1/health"}
FAKE_ID = "0" * 32


def _app(**settings):
    return create_app(ServiceSettings(api_keys=f"{WRITE_KEY},{READ_KEY}:read", **settings))


def _routes(methods: set[str], negate: bool = False) -> list[tuple[str, str]]:
    """``(METHOD, path)`` of every route of the app (its route table, as its OpenAPI document
    lists it), path parameters filled in."""
    out = []
    for path, operations in _app().openapi()["paths"].items():
        for method in sorted(m.upper() for m in operations):
            if (method in methods) != negate:
                out.append((method, re.sub(r"\{[^}]+\}", FAKE_ID, path)))
    return out


WRITE_ROUTES = _routes(MUTATING)
READ_ROUTES = [r for r in _routes(MUTATING, negate=True) if r[1] not in OPEN]


def test_the_route_table_has_the_mutating_routes():
    assert {("POST", "/api/v1/campaigns"), ("POST", f"/api/v1/campaigns/{FAKE_ID}/cancel"),
            ("DELETE", f"/api/v1/campaigns/{FAKE_ID}"), ("POST", "/api/v1/cases")} <= set(
        WRITE_ROUTES)
    assert ("GET", "/api/v1/campaigns") in READ_ROUTES


@pytest.fixture(scope="module")
def client():
    return TestClient(_app(), raise_server_exceptions=False)


@pytest.mark.parametrize(("method", "path"), WRITE_ROUTES)
@pytest.mark.parametrize(
    ("headers", "status", "words"),
    [
        ({}, 401, "API key is required"),
        ({"Authorization": "Bearer wrong-key"}, 401, "not valid"),
        ({"X-API-Key": "wrong-key"}, 401, "not valid"),
        ({"Authorization": f"Bearer {WRITE_KEY}x"}, 401, "not valid"),
        (READ, 403, "only read"),
        ({"Authorization": f"Bearer {READ_KEY}"}, 403, "only read"),
    ],
    ids=["missing", "wrong-bearer", "wrong-header", "longer", "read-only", "read-bearer"],
)
def test_mutating_routes_refuse_without_the_write_right(client, method, path, headers, status,
                                                        words):
    r = client.request(method, path, headers=headers, json={"preset": "vsm"})
    assert r.status_code == status, r.text
    assert words in r.json()["detail"]
    if status == 401:
        assert r.headers["www-authenticate"] == "Bearer"


@pytest.mark.parametrize(("method", "path"), WRITE_ROUTES)
@pytest.mark.parametrize("headers", [WRITE, {"X-API-Key": WRITE_KEY}], ids=["bearer", "header"])
def test_a_write_key_passes_auth(client, method, path, headers):
    r = client.request(method, path, headers=headers, json={"preset": "vsm"})
    assert r.status_code == 503  # past auth; the app was not started


@pytest.mark.parametrize(("method", "path"), READ_ROUTES)
def test_reads_need_a_key_unless_open(client, method, path):
    assert client.request(method, path).status_code == 401
    assert client.request(method, path, headers={"X-API-Key": "nope"}).status_code == 401
    assert client.request(method, path, headers=READ).status_code not in (401, 403)
    opened = TestClient(_app(open_reads=True))
    assert opened.request(method, path).status_code not in (401, 403)


def test_health_needs_no_key(client):
    assert client.get("/api/v1/health").status_code == 503  # not started, but not 401


def test_openapi_declares_both_key_schemes(client):
    schemes = client.get("/openapi.json").json()["components"]["securitySchemes"]
    assert {s["type"] for s in schemes.values()} == {"http", "apiKey"}


def test_keys_are_parsed_with_roles_and_never_shown():
    assert parse_api_keys("a, b:read ,c:write,d:x:read") == {
        "a": "write", "b": "read", "c": "write", "d:x": "read"}
    with pytest.raises(ValueError, match="entry 1"):
        parse_api_keys("has space")
    settings = ServiceSettings(api_keys="s3cret-value")
    assert "s3cret-value" not in repr(settings) and "s3cret-value" not in str(settings)
    assert "s3cret-value" not in settings.model_dump_json()
    ring = KeyRing(settings.keys())
    assert ring.role("s3cret-value") == "write" and ring.role("s3cret") is None


def test_keys_come_from_the_environment(monkeypatch):
    monkeypatch.setenv("GSC_API_KEYS", "env-key:read")
    monkeypatch.setenv("GSC_OPEN_READS", "true")
    monkeypatch.setenv("GSC_MAX_CONCURRENT", "5")
    s = ServiceSettings()
    assert s.keys() == {"env-key": "read"} and s.open_reads and s.max_concurrent == 5


def test_keys_are_not_logged(caplog):
    caplog.set_level(logging.DEBUG)
    c = TestClient(_app(), raise_server_exceptions=False)
    c.post("/api/v1/campaigns", headers={"Authorization": "Bearer leaked-key-123"})
    c.post("/api/v1/campaigns", headers=WRITE)
    assert "leaked-key-123" not in caplog.text and WRITE_KEY not in caplog.text
