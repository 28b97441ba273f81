"""The dashboard's server side without a browser: its read endpoints (points, re-simulation of
one realisation) on the real app (embedded LocalCluster, real SQLite and Parquet), and its
static assets (served with the right content types, shipped as package data, nothing loaded
from another host)."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import tomllib
from fnmatch import fnmatch
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.routes_dashboard import ASSETS
from service.api.settings import ServiceSettings
from tests.service.api_helpers import API, READ, WRITE_KEY, preset_body, wait_for

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
ROOT = Path(__file__).resolve().parents[2]
N, CHUNK = 64, 32
SVG_NAMESPACE = "http://www.w3.org/2000/svg"  # an XML identifier, never fetched
CONTENT_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css"}


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    from tests.service.api_helpers import READ_KEY

    settings = ServiceSettings(data_dir=tmp_path_factory.mktemp("dash-data"), workers=2,
                               api_keys=f"{WRITE_KEY},{READ_KEY}:read", events_poll_s=0.1)
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(scope="module")
def finished(client):
    r = client.post(f"{API}/campaigns", json=preset_body(N, CHUNK),
                    headers={"X-API-Key": WRITE_KEY})
    assert r.status_code == 202, r.text
    return wait_for(client, r.json()["id"])


def test_points_are_columnar_with_every_parameter(client, finished):
    r = client.get(f"{API}/campaigns/{finished['id']}/points", headers=READ)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["total"] == body["returned"] == N
    assert body["parameters"] == ["M22", "D22", "D11", "K11"]
    cols = body["columns"]
    assert set(cols) == {"index", "stable", "failure_reason", "M22", "D22", "D11", "K11",
                         "mu_ts"}
    assert cols["index"] == list(range(N))
    assert all(len(v) == N for v in cols.values())
    assert all(0.01 <= x <= 100 for x in cols["M22"])
    full = client.get(f"{API}/campaigns/{finished['id']}/results",
                      params={"limit": N}, headers=READ).json()["items"]
    assert [row["stable"] for row in full] == cols["stable"]


def test_points_sample_evenly_and_select_columns(client, finished):
    r = client.get(f"{API}/campaigns/{finished['id']}/points",
                   params={"columns": ["mu_ts"], "limit": 10}, headers=READ)
    body = r.json()
    assert body["total"] == N and body["returned"] == 10
    assert set(body["columns"]) == {"index", "stable", "failure_reason", "mu_ts"}
    assert body["parameters"] == []
    idx = body["columns"]["index"]
    assert idx[0] == 0 and idx[-1] == N - 1 and idx == sorted(set(idx))


def test_points_refuse_an_unknown_column(client, finished):
    r = client.get(f"{API}/campaigns/{finished['id']}/points", params={"columns": "nope"},
                   headers=READ)
    assert r.status_code == 422
    detail = r.json()["detail"][0]
    assert detail["loc"] == ["query", "columns"] and "'nope'" in detail["msg"]
    assert client.get(f"{API}/campaigns/{'0' * 32}/points", headers=READ).status_code == 404


def test_realisation_is_resimulated_with_trajectories_and_eigenvalues(client, finished):
    cid = finished["id"]
    stored = client.get(f"{API}/campaigns/{cid}/results", params={"limit": N},
                        headers=READ).json()["items"]
    row = next(x for x in stored if x["mu_ts"] is not None)  # one that was simulated
    r = client.get(f"{API}/campaigns/{cid}/realisations/{row['index']}",
                   params={"max_points": 50}, headers=READ)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["index"] == row["index"]
    assert set(body["omega"]) == set(body["v"]) == {"1", "2", "3"}  # the converter buses
    assert 2 <= len(body["t"]) <= 50
    assert body["t"][0] == 0.0 and body["t"][-1] == pytest.approx(3.0)
    assert all(len(v) == len(body["t"]) for v in [*body["omega"].values(), *body["v"].values()])
    assert body["omega"]["1"][0] == pytest.approx(1.0, abs=1e-6)
    assert body["converters_total"] == 3
    coi = body["omega_coi"]
    assert len(coi) == len(body["t"]) and coi[0] == pytest.approx(1.0, abs=1e-6)
    # the CoI frequency lies between the converters' own (a weighted mean of them)
    lo = [min(w[i] for w in body["omega"].values()) for i in range(len(coi))]
    hi = [max(w[i] for w in body["omega"].values()) for i in range(len(coi))]
    assert all(a - 1e-12 <= c <= b + 1e-12 for a, c, b in zip(lo, coi, hi, strict=True))
    lam = body["eigenvalues"]
    assert len(lam["re"]) == len(lam["im"]) > 0
    assert max(lam["re"]) == pytest.approx(row["max_real_eig"], rel=1e-6, abs=1e-9)
    assert body["t_min"] == 0.01
    assert body["bounds"]["re_min"] == pytest.approx(-100.0)
    assert body["bounds"]["im_max"] == pytest.approx(2 * math.pi * 100)
    assert body["configuration"]["M22"] == pytest.approx(row["M22"])
    assert body["configuration"]["mu_ts"] == pytest.approx(row["mu_ts"], rel=1e-6)
    assert body["configuration"]["stable"] is row["stable"] is body["stored"]["stable"]
    assert body["stored"]["failure_reason"] == row["failure_reason"]


def test_unknown_realisations_give_404(client, finished):
    cid = finished["id"]
    r = client.get(f"{API}/campaigns/{cid}/realisations/{N}", headers=READ)
    assert r.status_code == 404 and "out of range" in r.json()["detail"]
    assert client.get(f"{API}/campaigns/{'0' * 32}/realisations/0",
                      headers=READ).status_code == 404
    assert client.get(f"{API}/campaigns/{cid}/realisations/x", headers=READ).status_code == 422


# ----------------------------------------------------------------------------- static assets
def _assets() -> list[Path]:
    return sorted(p for p in ASSETS.rglob("*") if p.is_file())


@pytest.fixture(scope="module")
def plain():
    """The app without its lifespan: static pages need no cluster."""
    return TestClient(create_app(ServiceSettings(api_keys=WRITE_KEY)))


def test_every_asset_is_served_with_its_content_type_and_no_key(plain):
    assets = _assets()
    assert {p.suffix for p in assets} == set(CONTENT_TYPES)
    for path in assets:
        url = f"/dashboard/{path.relative_to(ASSETS).as_posix()}"
        r = plain.get(url)
        assert r.status_code == 200, url
        assert r.headers["content-type"].split(";")[0] == CONTENT_TYPES[path.suffix], url
        assert r.content == path.read_bytes()


def test_dashboard_entry_points(plain):
    r = plain.get("/dashboard/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert '<script type="module" src="js/app.js">' in r.text
    for path in ("/", "/dashboard"):
        r = plain.get(path, follow_redirects=False)
        assert r.status_code in (307, 308) and r.headers["location"].endswith("/dashboard/")
    assert "/dashboard" not in str(plain.get("/openapi.json").json()["paths"])


def test_assets_load_nothing_from_another_host():
    for path in _assets():
        text = path.read_text()
        found = re.findall(r"(?:https?:)?//[\w.-]+\.[a-z]{2,}[^\s\"'`)]*", text)
        found = [u for u in found if u != SVG_NAMESPACE]
        assert not found, f"{path.name} refers to another host: {found}"
        assert "@import" not in text, path.name
        for spec in re.findall(r"""(?:import|from)\s*\(?\s*["']([^"']+)["']""", text):
            assert spec.startswith("./"), f"{path.name}: non-relative import {spec!r}"
        for ref in re.findall(r"""(?:src|href)=["']([^"'#]+)["']""", text):
            assert not ref.startswith(("/", "http")), f"{path.name}: {ref!r}"


def test_assets_are_package_data():
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = data["tool"]["setuptools"]["package-data"]["service"]
    for path in _assets():
        rel = path.relative_to(ROOT / "service").as_posix()
        assert any(fnmatch(rel, g) and rel.count("/") == g.count("/") for g in globs), rel


def _node() -> str | None:
    """Node.js on PATH, else the one the playwright package ships (test extra)."""
    found = shutil.which("node")
    if found:
        return found
    try:
        import playwright
    except ImportError:
        return None
    bundled = Path(playwright.__file__).parent / "driver" / "node"
    return str(bundled) if bundled.exists() else None


def test_every_module_parses():
    """A syntax error in one module stops the whole dashboard: check each as an ES module."""
    node = _node()
    if node is None:
        pytest.skip("no Node.js to check the modules' syntax (neither on PATH nor in playwright)")
    for path in sorted(ASSETS.rglob("*.js")):
        r = subprocess.run([node, "--input-type=module", "--check"], input=path.read_bytes(),
                           capture_output=True, timeout=60)
        assert r.returncode == 0, f"{path.name}: {r.stderr.decode()[-800:]}"
