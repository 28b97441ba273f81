"""The dashboard in a real browser: Debian's headless Chromium driven by playwright, against
``gsc serve`` as a subprocess (embedded dask LocalCluster of two workers, real SQLite and
Parquet).

One test walks the pages in order: see the reads refused without a key, enter the API key,
submit a campaign through the form (first with two wrong fields, whose errors must show next
to them), watch it run to 100 %, check the unstable-rate chart (one bar group per sampled
parameter), open a realisation view (re-simulation, trajectories at the three converter
buses, eigenvalues with the T_min bounds), check the list, compare two campaigns, watch a
large campaign's chart grow while it runs and cancel it from its page, then check every page
at 1280x800 and 390x844 for horizontal scrolling.
Screenshots go to ``$GSC_TEST_ARTIFACTS`` (default: the test's tmp dir); their paths are
printed. No request may leave the service's origin.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.service.procs import ROOT, free_port, kill_group, start

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip("Debian's chromium is not installed (/usr/bin/chromium; apt-get install "
                "chromium); .ci/run installs it", allow_module_level=True)
try:
    from playwright import sync_api
except ImportError:  # a failure, not a skip: the test extra includes playwright
    sync_api = None

KEY = "browser-test-key-0123456789"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
DESKTOP = {"width": 1280, "height": 800}
PHONE = {"width": 390, "height": 844}
SAMPLED = ["M22", "D22", "D11", "K11"]  # the vsm preset's
N = 64
RUN_TIMEOUT_MS = 180_000


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dash-browser")
    port = free_port()
    procs: list = []
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GSC_EVENTS_POLL_S": "0.2",
           "GSC_MAX_CONCURRENT": "2"}
    log = folder / "service.log"
    proc = start([sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1",
                  "--port", str(port), "--data-dir", str(folder / "data"), "--workers", "2",
                  "--api-key", KEY], log, procs, env=env)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        if proc.poll() is not None:
            pytest.fail(f"service exited ({proc.returncode}):\n{log.read_text()}")
        try:
            if httpx.get(f"{base}/api/v1/health", timeout=2).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            pytest.fail(f"service not healthy:\n{log.read_text()}")
        time.sleep(0.3)
    yield base
    for p in procs:  # the service and its LocalCluster share one process group
        kill_group(p)


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory) -> Path:
    folder = os.environ.get("GSC_TEST_ARTIFACTS")
    path = Path(folder) if folder else tmp_path_factory.mktemp("dashboard-screenshots")
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="module")
def browser_page(tmp_path_factory):
    if sync_api is None:
        pytest.fail("the playwright package is missing: pip install '.[test]'")
    profile = tmp_path_factory.mktemp("chromium-profile")  # a new, empty user-data-dir
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(profile), executable_path=str(CHROMIUM), args=ARGS, headless=True,
            viewport=DESKTOP)
        page = context.new_page()
        page.set_default_timeout(30_000)
        yield page
        context.close()


def _no_horizontal_scroll(page) -> None:
    width, inner = page.evaluate(
        "[document.documentElement.scrollWidth, window.innerWidth]")
    assert width <= inner, f"{page.url}: horizontal scroll ({width} px > {inner} px)"


def test_dashboard_end_to_end(service, browser_page, artifacts):
    page = browser_page
    shots: list[Path] = []
    requests: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))

    def shot(name: str) -> None:
        path = artifacts / f"{name}.png"
        page.screenshot(path=str(path), full_page=True)
        shots.append(path)

    # without a key the API refuses the reads and the page says so
    page.goto(f"{service}/dashboard/#/campaigns")
    refused = page.locator(".error-box")
    refused.wait_for()
    assert "401" in refused.inner_text() and "API key" in refused.inner_text()

    # the key, kept in sessionStorage
    page.goto(f"{service}/dashboard/#/submit")
    page.fill("#api-key", KEY)
    page.click("#key-form button")
    assert page.evaluate("sessionStorage.getItem('gsc-api-key')") == KEY
    page.wait_for_selector("form.submit-form[data-ready]")
    assert page.input_value('[data-loc="preset"]') == "vsm"
    names = [page.input_value(f'[data-loc="parameters.{i}.name"]') for i in range(4)]
    assert names == SAMPLED

    # two wrong fields: each error shows next to its field
    page.fill('[data-loc="parameters.0.low"]', "0")
    page.fill('[data-loc="n_realisations"]', "0")
    page.click("form.submit-form button[type=submit]")
    low_error = page.locator('.field[data-field="parameters.0.low"] .field-error')
    low_error.wait_for()
    assert "must be > 0" in low_error.inner_text()
    n_error = page.locator('.field[data-field="n_realisations"] .field-error')
    assert "greater than or equal to 1" in n_error.inner_text()
    assert page.get_attribute('[data-loc="parameters.0.low"]', "aria-invalid") == "true"
    assert "campaign" not in page.url.split("#")[-1]  # nothing submitted
    shot("submit-errors-1280")

    # a small, fast campaign: 64 realisations in chunks of 16, 3 s runs, loose settling
    for loc, value in [("parameters.0.low", "0.01"), ("n_realisations", str(N)),
                       ("chunk_size", "16"), ("simulation.t_end", "3"),
                       ("criteria.eps_rho", "0.001"), ("criteria.eps_omega", "0.001"),
                       ("name", "browser-vsm")]:
        page.fill(f'[data-loc="{loc}"]', value)
    started = time.monotonic()
    page.click("form.submit-form button[type=submit]")
    page.wait_for_url("**/dashboard/#/campaign/*")
    campaign_id = page.url.rsplit("/", 1)[-1]
    assert page.locator(".field-error").count() == 0
    # a second campaign over REST, for the compare view
    other = httpx.post(f"{service}/api/v1/campaigns", headers={"X-API-Key": KEY}, json={
        "preset": "vsm_coupled", "n_realisations": 32, "chunk_size": 16, "seed": 2,
        "simulation": {"t_end": 3.0}, "criteria": {"eps_rho": 1e-3, "eps_omega": 1e-3}})
    assert other.status_code == 202, other.text
    other_id = other.json()["id"]

    bar = page.locator(".campaign-page > .progress")
    page.wait_for_selector(".campaign-page > .progress[data-progress]")
    shot("campaign-running-1280")
    page.wait_for_function(
        "document.querySelector('.campaign-page > .progress').getAttribute('aria-valuenow')"
        " === '100'", timeout=RUN_TIMEOUT_MS)
    print(f"\ncampaign of {N} realisations: 100 % after {time.monotonic() - started:.1f} s")
    assert bar.inner_text().strip() == "100 %"
    page.wait_for_selector(".campaign-page[data-ended=completed]")
    assert page.inner_text("#campaign-state") == "completed"

    # the unstable-rate chart: one bar group per sampled parameter, with bars and bands
    page.wait_for_function(
        "document.querySelectorAll('.rate-chart g.bar-group').length > 0 && "
        "document.querySelector('[data-fact=done]').textContent.startsWith('64 /')")
    groups = page.locator(".rate-chart g.bar-group")
    assert groups.count() == len(SAMPLED)
    assert [groups.nth(i).get_attribute("data-param") for i in range(len(SAMPLED))] == SAMPLED
    assert page.locator(".rate-chart g.bar-group rect.bar").count() > 0
    assert page.locator(".rate-chart polygon.ci-band").count() == len(SAMPLED)
    page.wait_for_selector(".scatter-grid[data-points='64']")
    assert page.locator(".scatter-grid svg").count() == len(SAMPLED)
    assert page.locator(".criteria .crit-row").count() == 6
    assert page.locator(".rec-table tbody tr").count() == len(SAMPLED)
    # the stability maps: one panel per pair of sampled parameters, every cell drawn
    pairs = len(SAMPLED) * (len(SAMPLED) - 1) // 2
    assert page.locator(".map-grid g.map-cells").count() == pairs
    assert page.locator(".map-grid g.map-cells").first.locator("rect").count() == 100
    assert page.locator(".region").count() + page.get_by_text("No box reaches").count() >= 1
    assert page.inner_text("[data-fact='numerical failures']").endswith("(in unstable)")
    for label in ("HTML report", "CSV", "Parquet"):
        assert page.locator(f'[data-link="{label}"]').count() == 1
    _no_horizontal_scroll(page)
    shot("campaign-1280")

    # a realisation: click a point (a top-N one when there is a stable realisation)
    top = page.locator(".scatter-grid .pt-top")
    point = top.first if top.count() else page.locator(".scatter-grid circle.pt").first
    index = point.get_attribute("data-index")
    point.click()
    page.wait_for_url(f"**/campaign/{campaign_id}/realisation/{index}")
    page.wait_for_selector(".realisation-page[data-ready]", timeout=60_000)
    assert page.locator(".traj-omega polyline.series").count() == 3  # the IBR buses 1, 2, 3
    assert page.locator(".traj-v polyline.series").count() == 3
    assert page.locator(".traj-coi polyline.series").count() == 1  # the CoI frequency
    eig = page.locator(".eigen-panel svg").first
    assert eig.locator("circle.eig").count() > 0
    assert eig.locator("line.bound-tmin").count() == 3  # Re = -1/T_min, Im = +-2 pi/T_min
    _no_horizontal_scroll(page)
    shot("realisation-1280")

    # the list: the campaign at 100 %
    page.goto(f"{service}/dashboard/#/campaigns")
    row = page.locator(f'tr.campaign-row[data-id="{campaign_id}"]')
    row.wait_for()
    assert row.locator(".progress").get_attribute("aria-valuenow") == "100"
    assert row.locator('td[data-label="preset"]').inner_text().strip() == "vsm"
    page.select_option("#state-filter", "completed")
    page.wait_for_url("**state=completed")
    _no_horizontal_scroll(page)
    shot("list-1280")

    # compare the two campaigns (the other one must have finished too)
    deadline = time.monotonic() + RUN_TIMEOUT_MS / 1000
    while httpx.get(f"{service}/api/v1/campaigns/{other_id}",
                    headers={"X-API-Key": KEY}).json()["state"] != "completed":
        assert time.monotonic() < deadline, "second campaign did not finish"
        time.sleep(0.5)
    compare = f"{service}/dashboard/#/compare?ids={campaign_id},{other_id}"
    page.goto(compare)
    page.wait_for_selector(".compare-out[data-ready]")
    assert page.locator(".rate-compare-grid g.bar-group").count() == len(SAMPLED) + 1  # + D12
    assert page.locator(".mu-compare polyline.hist").count() == 2
    _no_horizontal_scroll(page)
    shot("compare-1280")

    # cancel from the campaign page: a campaign too large to finish soon
    big = httpx.post(f"{service}/api/v1/campaigns", headers={"X-API-Key": KEY}, json={
        "preset": "vsm", "n_realisations": 20000, "chunk_size": 64, "seed": 3,
        "simulation": {"t_end": 3.0}})
    assert big.status_code == 202, big.text
    page.goto(f"{service}/dashboard/#/campaign/{big.json()['id']}")
    # live: the chart is drawn while the campaign runs and grows as chunks land
    binned = ("[...document.querySelectorAll('.rate-chart g.bar-group')[0]?.querySelectorAll("
              "'rect.bar') ?? []].reduce((n, r) => n + Number(r.dataset.n), 0)")
    page.wait_for_function(f"({binned}) > 0", timeout=60_000)
    first = page.evaluate(binned)
    page.wait_for_function(f"({binned}) > {first}", timeout=60_000)
    assert page.inner_text("#campaign-state") == "running"
    shot("campaign-live-1280")
    page.click("#cancel")
    page.wait_for_selector(".campaign-page[data-ended=cancelled]", timeout=60_000)
    assert page.inner_text("#campaign-state") == "cancelled"
    assert page.locator("#cancel").count() == 0

    # a phone: every page without horizontal scrolling
    page.set_viewport_size(PHONE)
    for name, path in [("list", "#/campaigns"), ("submit", "#/submit"),
                       ("campaign", f"#/campaign/{campaign_id}"),
                       ("realisation", f"#/campaign/{campaign_id}/realisation/{index}"),
                       ("compare", f"#/compare?ids={campaign_id},{other_id}")]:
        page.goto(f"{service}/dashboard/{path}")
        ready = {"list": ".campaign-row", "submit": "form.submit-form[data-ready]",
                 "campaign": ".scatter-grid[data-points]",
                 "realisation": ".realisation-page[data-ready]",
                 "compare": ".compare-out[data-ready]"}[name]
        page.wait_for_selector(ready, timeout=60_000)
        _no_horizontal_scroll(page)
        shot(f"{name}-390")

    outside = [u for u in requests if not u.startswith((service, "blob:", "data:"))]
    assert not outside, f"requests to other hosts: {outside}"
    assert not errors, f"script errors: {errors}"
    print("screenshots:\n" + "\n".join(f"  {p}" for p in shots))
