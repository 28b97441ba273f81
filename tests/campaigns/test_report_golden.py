"""campaigns.report: the templated page says what the string-built one said (saved copies in
``tests/campaigns/data/report_golden_*.html``, written by the renderer before the templates),
compared after collapsing whitespace and dropping the base64 PNG payloads; and the page rendered
from a given summary equals the one that computes it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from campaigns import analysis
from campaigns.report import render_report
from tests.campaigns.test_analysis import synthetic_table
from tests.campaigns.test_report import PROVENANCE, RANGES, SPEC, _resimulation

DATA = Path(__file__).resolve().parent / "data"
_PNG = re.compile(r"data:image/png;base64,[A-Za-z0-9+/=]+")


def normalise(page: str) -> str:
    """``page`` with the PNG payloads replaced by ``PNG``, whitespace runs collapsed to one
    space and the whitespace next to a tag dropped."""
    page = _PNG.sub("data:image/png;base64,PNG", page)
    page = re.sub(r"\s+", " ", page)
    return re.sub(r"\s*([<>])\s*", r"\1", page).strip() + "\n"


def _small():
    return synthetic_table(n=400, seed=3)


def _ranged():
    df = _small()
    return df, (SPEC, PROVENANCE), {"ranges": RANGES, "resimulation": _resimulation(),
                                    "bins": 8, "top_n": 4, "threshold": 0.2}


def _unranged():
    df = _small()
    df = df.assign(**{"M22@bus3": df["M22"].to_numpy(), "K11": np.where(
        np.arange(len(df)) % 7 == 0, np.nan, df["K11"].to_numpy())})
    return df, ("name: unranged\n", {"name": "u <i>1</i>", "wall_s": 4.0}), {
        "bins": 5, "insight": {"sensitivity": {"available": False, "reason": "no <saltelli>"}}}


def _unstable():
    df = _small().assign(stable=False)
    return df, ("name: all unstable\n", {}), {}


CASES = {"ranged": _ranged, "unranged": _unranged, "unstable": _unstable}


@pytest.mark.parametrize("name", sorted(CASES))
def test_page_matches_saved_copy(name):
    df, args, kwargs = CASES[name]()
    saved = (DATA / f"report_golden_{name}.html").read_text()
    assert normalise(render_report(df, *args, **kwargs)) == saved


def test_page_from_a_given_summary_does_not_recompute(monkeypatch):
    df, args, kwargs = _ranged()
    summary = analysis.summarise(df, ranges=RANGES, bins=8, top_n=4, threshold=0.2)
    expected = normalise(render_report(df, *args, **kwargs))

    def recomputed(*_a, **_k):
        raise AssertionError("render_report recomputed what the summary holds")

    for name in ("summarise", "top_configurations", "recommended_ranges"):
        monkeypatch.setattr(analysis, name, recomputed)
    given = {k: v for k, v in kwargs.items() if k in ("resimulation",)}
    assert normalise(render_report(df, *args, summary=summary, **given)) == expected


def test_page_shows_the_summary_it_is_given():
    df, args, _ = _ranged()
    summary = analysis.summarise(df, ranges=RANGES, bins=8, top_n=4, threshold=0.2)
    summary["counts"]["stable"] = 123456789
    summary["parameters"]["D22"]["recommended"] = [[0.5, 7.25]]
    summary["top"][0]["mu_ts"] = 0.000123456
    page = render_report(df, *args, summary=summary)
    assert "<td>123456789</td>" in page
    assert "[0.5, 7.25]" in page.split("<h2>Recommended ranges")[1]
    assert "<td>0.0001235</td>" in page.split("<h2>Top 4")[1]


@pytest.mark.parametrize(("given", "field"), [({"bins": 20}, "bins"), ({"top_n": 5}, "top_n"),
                                              ({"confidence": 0.9}, "confidence")])
def test_settings_contradicting_the_summary_are_refused(given, field):
    df = _small()
    summary = analysis.summarise(df, ranges=RANGES, bins=8, top_n=4)
    with pytest.raises(ValueError, match=f"^{field}: .*differs from the summary"):
        render_report(df, SPEC, {}, summary=summary, **given)


def test_summary_of_another_table_is_refused():
    df = _small()
    summary = analysis.summarise(df.assign(X9=1.0), ranges=RANGES)
    with pytest.raises(ValueError, match=r"summary: parameters \['X9'\]"):
        render_report(df, SPEC, {}, summary=summary)
    with pytest.raises(ValueError, match="summary: expected schema 1"):
        render_report(df, SPEC, {}, summary={"settings": {}})
