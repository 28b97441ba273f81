"""Inputs that once gave a 500: huge integers, non-finite floats, long names, booleans for
numbers, repeated keys, bodies over the limit; and a property-based test of the spec schema
(hypothesis, with strategies for exactly those values) that asserts no 5xx.

The real app with its lifespan (SQLite under ``tmp_path``, an embedded one-worker cluster);
``max_concurrent=0`` keeps the submitted campaigns queued, so nothing gets simulated.
"""

from __future__ import annotations

import contextlib
import json
import logging
import socket
import threading
import time

import pytest
import uvicorn
import yaml
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from campaigns.spec import spec_from_preset
from service.api.app import create_app
from service.api.settings import ServiceSettings
from tests.service.api_helpers import API, READ_KEY, WRITE, WRITE_KEY
from tests.service.procs import free_port

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
MAX_SPEC_BYTES = 256 * 1024
JSON = {**WRITE, "Content-Type": "application/json"}
YAML = {**WRITE, "Content-Type": "application/yaml"}
HUGE = "9" * 5000  # over Python's 4,300-digit int-string limit


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    return create_app(ServiceSettings(
        data_dir=tmp_path_factory.mktemp("inputs-data"), workers=1, max_concurrent=0,
        api_keys=f"{WRITE_KEY},{READ_KEY}:read", max_realisations=1000, max_queued=100_000,
        max_queued_per_key=100_000, max_submissions_per_hour=100_000,
        max_spec_bytes=MAX_SPEC_BYTES))


@pytest.fixture(scope="module")
def client(app):
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def _spec(**over) -> dict:
    """A valid full spec (the vsm preset, 10 realisations) as JSON-ready data."""
    data = json.loads(spec_from_preset("vsm", n_realisations=10, chunk_size=5).to_json())
    for path, value in over.items():
        node = data
        *head, last = path.split(".")
        for key in head:
            node = node[key]
        node[last] = value
    return data


def _locs(r) -> list[list]:
    return [e["loc"] for e in r.json()["detail"]]


# --------------------------------------------------------------------------- huge integers
@pytest.mark.parametrize("field", ["n_realisations", "seed", "chunk_size"])
def test_integers_over_the_int_string_limit_give_422(client, field):
    text = json.dumps(_spec()).replace(f'"{field}":', f'"{field}":{HUGE},"_x":', 1)
    r = client.post(f"{API}/campaigns", content=text, headers=JSON)
    assert r.status_code == 422, r.text
    assert "digits" in r.json()["detail"][0]["msg"]
    r = client.post(f"{API}/campaigns", content=f"{yaml.safe_dump(_spec())}{field}: {HUGE}\n",
                    headers=YAML)
    assert r.status_code == 422, r.text
    assert "digits" in r.json()["detail"][0]["msg"] or "duplicate" in r.text


def test_a_large_integer_under_the_limit_is_a_field_error(client):
    r = client.post(f"{API}/campaigns", content=json.dumps(_spec(n_realisations=10**4000)),
                    headers=JSON)
    assert r.status_code == 422 and _locs(r) == [["body", "n_realisations"]], r.text[:300]
    assert len(r.text) < 1000  # the number is not echoed


# --------------------------------------------------------------------------- non-finite floats
NON_FINITE = ["criteria.t_min", "criteria.eps_rho", "criteria.eps_omega", "criteria.window_s",
              "weights.t_omega", "weights.t_rho", "weights.s_omega", "weights.s_v",
              "simulation.t_end", "simulation.dt"]


@pytest.mark.parametrize("path", NON_FINITE)
@pytest.mark.parametrize("literal", ["Infinity", "1e999", "NaN", "-Infinity"])
def test_non_finite_floats_in_json_give_422_naming_the_field(client, path, literal):
    text = json.dumps(_spec(**{path: "@@"})).replace('"@@"', literal)
    r = client.post(f"{API}/campaigns", content=text, headers=JSON)
    assert r.status_code == 422, r.text
    assert ["body", *path.split(".")] in _locs(r), r.text


@pytest.mark.parametrize("path", ["criteria.t_min", "criteria.eps_rho", "weights.s_v"])
@pytest.mark.parametrize("literal", [".inf", "-.inf", ".nan", "1e999"])
def test_non_finite_floats_in_yaml_give_422_naming_the_field(client, path, literal):
    text = yaml.safe_dump(_spec(**{path: "@@"})).replace("'@@'", literal)
    r = client.post(f"{API}/campaigns", content=text, headers=YAML)
    assert r.status_code == 422, r.text
    assert ["body", *path.split(".")] in _locs(r), r.text


# --------------------------------------------------------------------------- names, types, keys
def test_a_long_name_gives_422_and_the_log_stays_short(client, caplog):
    with caplog.at_level(logging.INFO):
        r = client.post(f"{API}/campaigns", json=_spec(name="n" * 100_000), headers=WRITE)
    assert r.status_code == 422 and _locs(r) == [["body", "name"]], r.text[:300]
    assert "200" in r.json()["detail"][0]["msg"]
    assert len(r.text) < 1000
    assert sum(len(rec.getMessage()) for rec in caplog.records) < 10_000
    ok = client.post(f"{API}/campaigns", json=_spec(name="n" * 200), headers=WRITE)
    assert ok.status_code == 202, ok.text


@pytest.mark.parametrize(("path", "value"), [
    ("n_realisations", True), ("seed", False), ("chunk_size", True), ("n_realisations", 10.0),
    ("n_realisations", "10"), ("criteria.t_min", True), ("weights.s_v", False),
    ("simulation.adaptive", 1), ("simulation.screen_eigen", "yes"),
    ("contingency.0.bus", True), ("contingency.0.time", True),
])
def test_booleans_and_strings_are_not_numbers(client, path, value):
    data = _spec()
    if path.startswith("contingency"):
        data["contingency"][0][path.rsplit(".", 1)[1]] = value
    else:
        data = _spec(**{path: value})
    r = client.post(f"{API}/campaigns", json=data, headers=WRITE)
    assert r.status_code == 422, r.text
    want = ["body", *path.split(".")]
    locs = [[str(x) for x in loc if x != "load_step"] for loc in _locs(r)]  # union tag
    assert want in locs, r.text


def test_numbers_that_are_numbers_are_still_accepted(client):
    # an int where a float goes, and PyYAML's 1e-9 (a string to PyYAML) as a float
    r = client.post(f"{API}/campaigns", json=_spec(**{"criteria.t_min": 1}), headers=WRITE)
    assert r.status_code == 202, r.text
    text = yaml.safe_dump(_spec()) + "criteria_extra: 0\n"
    text = text.replace("criteria_extra: 0\n", "").replace("eps_rho: 1.0e-10", "eps_rho: 1e-9")
    r = client.post(f"{API}/campaigns", content=text, headers=YAML)
    assert r.status_code == 202, r.text
    assert r.json()["spec"]["criteria"]["eps_rho"] == 1e-9


def test_repeated_keys_are_refused(client):
    r = client.post(f"{API}/campaigns", content="name: a\nname: b\nn_realisations: 3\nseed: 1\n",
                    headers=YAML)
    assert r.status_code == 422 and "duplicate key 'name'" in r.text, r.text
    r = client.post(f"{API}/campaigns",
                    content="name: a\nn_realisations: 3\nseed: 1\ncriteria: {t_min: 1, t_min: 2}",
                    headers=YAML)
    assert r.status_code == 422 and "duplicate key 't_min'" in r.text, r.text
    r = client.post(f"{API}/campaigns", content='{"name": "a", "seed": 1, "seed": 2, '
                                                '"n_realisations": 3}', headers=JSON)
    assert r.status_code == 422 and "duplicate key 'seed'" in r.text, r.text


# --------------------------------------------------------------------------- 5xx and body size
def test_a_500_closes_the_connection_and_logs_a_short_message(app, client, caplog):
    def boom():
        raise RuntimeError("x" * 100_000)

    app.add_api_route("/test-only/boom", boom)  # an extra route on the real app
    with caplog.at_level(logging.ERROR, logger="gsc.service"):
        r = client.get("/test-only/boom")
    assert r.status_code == 500 and r.headers["connection"] == "close"
    assert r.json() == {"detail": "internal server error (the service log has the details)"}
    logged = [rec.getMessage() for rec in caplog.records if rec.name == "gsc.service"]
    assert len(logged) == 1 and "RuntimeError" in logged[0] and "Traceback" not in r.text
    assert len(logged[0]) < 5000


def test_a_body_over_the_limit_is_refused_on_its_content_length(client):
    r = client.post(f"{API}/campaigns", content=b"{" + b" " * MAX_SPEC_BYTES + b"}",
                    headers=JSON)
    assert r.status_code == 413 and "max_spec_bytes" in r.text


@pytest.fixture
def live_server(app, client):
    """The module's app (its lifespan held by ``client``) also on uvicorn, 127.0.0.1."""
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, lifespan="off",
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    yield port
    server.should_exit = True
    thread.join(10)


def test_a_chunked_body_is_not_read_past_the_limit(live_server):
    """Over real HTTP: a chunked body (no Content-Length) gets its 413 while the client is
    still sending, and the server closes the connection."""
    head = (f"POST {API}/campaigns HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            f"Authorization: Bearer {WRITE_KEY}\r\nContent-Type: application/json\r\n"
            "Transfer-Encoding: chunked\r\n\r\n").encode()
    piece = b" " * 65536
    chunk = f"{len(piece):x}\r\n".encode() + piece + b"\r\n"
    sent = 0
    reply = b""
    with socket.create_connection(("127.0.0.1", live_server), timeout=10) as sock:
        sock.sendall(head)
        sock.settimeout(0.05)
        deadline = time.monotonic() + 20
        while b"\r\n\r\n" not in reply and time.monotonic() < deadline \
                and sent < 64 * 2**20:
            try:
                sock.sendall(chunk)
                sent += len(piece)
            except OSError:
                pass  # the server closed its side
            with contextlib.suppress(TimeoutError):
                reply += sock.recv(65536)
        sock.settimeout(5)
        with contextlib.suppress(OSError):
            while data := sock.recv(65536):
                reply += data
    status_line, _, rest = reply.partition(b"\r\n")
    assert status_line.startswith(b"HTTP/1.1 413"), reply[:300]
    assert b"connection: close" in rest.lower() and b"max_spec_bytes" in rest
    assert sent < 8 * MAX_SPEC_BYTES, sent  # reading stopped near the limit (256 KiB)


# --------------------------------------------------------------------------- property-based
def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(node, list) and node:
        for i, v in enumerate(node):
            yield from _leaves(v, (*path, i))
    yield path


PATHS = sorted(set(_leaves(_spec())), key=str)
BAD_LITERALS = st.one_of(
    st.integers(min_value=4301, max_value=6000).map(lambda n: "9" * n),  # int-string limit
    st.integers(min_value=20, max_value=4300).map(lambda n: "-" + "9" * n),
    st.sampled_from(["Infinity", "-Infinity", "NaN", "1e999", "-1e999", "1e-999"]),
)
BAD_VALUES = st.one_of(
    st.text(min_size=201, max_size=3000),  # long strings
    st.integers(min_value=2**63, max_value=10**400),  # big ints (Python can hold them)
    st.integers(max_value=-(2**63)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.none(),
    st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=5), st.integers(),
                                                         max_size=2),
)


@st.composite
def mutated_bodies(draw):
    """``(content type, text)``: a valid spec with one to three leaves replaced by a bad
    value (or a bad literal spliced into the text), sometimes in the preset form."""
    data = _spec()
    if draw(st.booleans()):
        data = {"preset": "vsm", "n_realisations": 10, "chunk_size": 5, "seed": 1}
    literals = []
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in set(_leaves(data)) if p]
        path = draw(st.sampled_from(sorted(paths, key=str)))
        node = data
        for key in path[:-1]:
            node = node[key]
        if draw(st.booleans()):
            node[path[-1]] = f"@@{len(literals)}@@"
            literals.append(draw(BAD_LITERALS))
        else:
            node[path[-1]] = draw(BAD_VALUES)
    if draw(st.booleans()):
        text = json.dumps(data)
        for i, lit in enumerate(literals):
            text = text.replace(f'"@@{i}@@"', lit)
        return "application/json", text
    text = yaml.safe_dump(data, allow_unicode=True)
    for i, lit in enumerate(literals):
        lit = {"Infinity": ".inf", "-Infinity": "-.inf", "NaN": ".nan"}.get(lit, lit)
        text = text.replace(f"'@@{i}@@'", lit)
    return "application/yaml", text


@given(mutated_bodies())
@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                 HealthCheck.data_too_large])
def test_no_spec_gets_a_server_error(client, body):
    media, text = body
    r = client.post(f"{API}/campaigns", content=text.encode("utf-8", "surrogatepass"),
                    headers={**WRITE, "Content-Type": media})
    assert r.status_code < 500, (media, text[:300], r.text[:500])
    assert r.status_code in (202, 413, 422), r.text[:500]
    if r.status_code == 422:
        detail = r.json()["detail"]
        assert all("loc" in e and e["loc"][0] == "body" for e in detail), detail
        assert len(r.text) < 20_000  # bad values are not echoed
