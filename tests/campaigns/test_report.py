"""campaigns.report: a self-contained HTML page with the expected figures, escaped text."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest

from campaigns.report import render_report, trajectory_figure, unstable_rate_figure, write_report
from tests.campaigns.test_analysis import synthetic_table

IMG = re.compile(r'<img [^>]*src="data:image/png;base64,([A-Za-z0-9+/=]+)"')
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PARAMS = ("M22", "D22", "D11", "K11")
RANGES = {p: (0.01, 100.0, "log") for p in PARAMS}
SPEC = json.dumps(
    {
        "name": "vsm <script>alert('x')</script>",
        "n": 3000,
        "seed": 7,
        "parameters": {p: {"dist": "log-uniform", "low": 0.01, "high": 100} for p in PARAMS},
    },
    indent=2,
)
PROVENANCE = {
    "campaign_id": "c-0001",
    "code_version": "0.1.0+g496cb30",
    "seed": 7,
    "started": "2025-01-01T10:00:00Z",
    "finished": "2025-01-01T10:00:30Z",
    "wall_time_s": 30.0,
    "note": "<b>bold</b> & co",
}


def _resimulation():
    t = np.linspace(0, 20, 401)
    step = t >= 1
    omega = {
        1: 1 - 0.004 * step * np.exp(-(t - 1).clip(0)) * np.cos(3 * t),
        2: 1 - 0.003 * step * np.exp(-(t - 1).clip(0)),
    }
    v = {
        1: 1.02 - 0.02 * step * np.exp(-2 * (t - 1).clip(0)),
        5: 0.98 - 0.04 * step * np.exp(-2 * (t - 1).clip(0)),
    }
    return {
        "t": t.tolist(),
        "omega": {k: x.tolist() for k, x in omega.items()},
        "v": {k: x.tolist() for k, x in v.items()},
        "configuration": {"M22": 3.2, "D22": 41.0, "D11": 0.5, "K11": 25.0},
    }


@pytest.fixture(scope="module")
def table():
    return synthetic_table(n=3000, seed=7)


@pytest.fixture(scope="module")
def page(table):
    return render_report(table, SPEC, PROVENANCE, ranges=RANGES)


def _images(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in IMG.findall(page)]


def test_one_png_per_expected_figure(page):
    images = _images(page)
    assert len(images) == 2 * len(PARAMS)  # unstable rate + mu_ts per parameter
    assert all(img.startswith(PNG_MAGIC) and len(img) > 5000 for img in images)
    assert page.count("<img ") == len(images)
    for p in PARAMS:
        assert f'alt="unstable rate vs {p}"' in page and f'alt="mu_ts vs {p}"' in page


def test_self_contained(page):
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "http://" not in page and "https://" not in page
    assert "<link" not in page and "<script" not in page.lower()
    assert "<style>" in page


def test_user_text_is_escaped(page):
    assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in page
    assert "&lt;b&gt;bold&lt;/b&gt; &amp; co" in page
    assert "<b>" not in page


def test_sections_and_tables(page, table):
    for heading in (
        "Provenance",
        "Counts",
        "Unstable simulation rate per parameter",
        "Top 5 configurations",
        "Recommended ranges",
        "Campaign spec",
    ):
        assert f"<h2>{heading}" in page
    for value in ("c-0001", "0.1.0+g496cb30", "2025-01-01T10:00:30Z"):
        assert value in page
    assert "realisations_per_s (derived)</td><td>100</td>" in page  # 3000 rows / 30 s
    assert "trajectories" not in page
    # the top table lists the planted best rows, rank 1 first
    best = table.attrs["best"]
    top = page.split("<h2>Top 5")[1].split("<h2>")[0]
    positions = [top.index(f"<td>{i}</td>") for i in best]
    assert positions == sorted(positions)
    rec = page.split("<h2>Recommended ranges")[1].split("<h2>")[0]
    assert '<td class="k">D22</td>' in rec


def test_report_with_resimulation(table, tmp_path):
    page = render_report(table, SPEC, PROVENANCE, ranges=RANGES, resimulation=_resimulation())
    assert len(_images(page)) == 2 * len(PARAMS) + 1
    assert "Best configuration: trajectories" in page
    assert "<td>41</td>" in page  # the configuration table
    out = write_report(tmp_path / "out" / "report.html", page)
    assert out.read_text(encoding="utf-8") == page
    assert out.stat().st_mode & 0o644 == 0o644
    assert [p.name for p in out.parent.iterdir()] == ["report.html"]  # no temporary left
    (tmp_path / "trajectory.png").write_bytes(_images(page)[-1])


def test_report_without_ranges_and_without_stable_rows(table):
    worst = table.assign(stable=False, **{"M22@bus3": table["M22"].to_numpy()})
    page = render_report(worst, "name: all unstable\n", {})
    assert len(_images(page)) == 2 * 5
    assert "No stable realisation." in page
    assert "M22@bus3" in page
    assert "none" in page.split("<h2>Recommended ranges")[1]


def test_figure_png_is_saved(table, tmp_path):
    fig = unstable_rate_figure(table, "M22", 0.01, 100.0, "log")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_ylim() == (0, 105)
    path = tmp_path / "rate_M22.png"
    fig.savefig(path, dpi=80)
    assert path.read_bytes().startswith(PNG_MAGIC)
    traj = trajectory_figure(_resimulation())
    assert [len(a.lines) for a in traj.axes] == [2, 2]
