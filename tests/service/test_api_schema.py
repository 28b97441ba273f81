"""Bad input, property-based: schemathesis generates requests for every operation of the app's
OpenAPI document (valid and invalid bodies, queries, headers, ids) and none may get a 5xx.

The real app with its lifespan (SQLite under ``tmp_path``, an embedded one-worker cluster);
``max_concurrent=0`` keeps the generated campaigns queued, so nothing random gets simulated.
The example count is modest to stay well under a minute.
"""

from __future__ import annotations

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings

from service.api.app import create_app
from service.api.settings import ServiceSettings
from tests.service.api_helpers import READ_KEY, WRITE, WRITE_KEY

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
EXAMPLES = 25  # per operation


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    app = create_app(ServiceSettings(
        data_dir=tmp_path_factory.mktemp("schema-data"), workers=1, max_concurrent=0,
        api_keys=f"{WRITE_KEY},{READ_KEY}:read", max_realisations=1000, max_queued=1000,
        events_poll_s=0.05))
    return app  # schemathesis runs its lifespan (and ends it after the test)


@pytest.fixture(scope="module")
def api_schema(app):
    return schemathesis.openapi.from_asgi("/openapi.json", app)


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.function_scoped_fixture])
def test_no_request_gets_a_server_error(case):
    response = case.call(headers=WRITE)
    assert response.status_code < 500, (case.method, case.formatted_path, response.text[:500])
    assert "Traceback" not in response.text


def test_queue_limit_and_zero_concurrency(app):
    """``max_concurrent=0`` runs nothing; a full queue refuses with 429 and Retry-After."""
    with TestClient(app) as client:  # its own run of the lifespan
        _queue_limit(app, client)


def _queue_limit(app, client) -> None:
    body = {"preset": "vsm", "n_realisations": 8, "chunk_size": 8, "seed": 1}
    first = client.post("/api/v1/campaigns", json=body, headers=WRITE)
    assert first.status_code == 202
    queued = client.get("/api/v1/campaigns", params={"state": "queued", "limit": 1},
                        headers=WRITE).json()["total"]
    svc = app.state.services
    settings = svc.settings
    svc.settings = settings.model_copy(update={"max_queued": queued})
    try:
        r = client.post("/api/v1/campaigns", json=body, headers=WRITE)
    finally:
        svc.settings = settings
    assert r.status_code == 429 and r.headers["retry-after"] == "30"
    assert f"{queued} campaigns are queued already" in r.json()["detail"]
    assert client.get(f"/api/v1/campaigns/{first.json()['id']}",
                      headers=WRITE).json()["state"] == "queued"
