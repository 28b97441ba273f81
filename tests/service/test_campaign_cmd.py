"""``gsc campaign run|list|report|export`` end to end: real clusters, SQLite and Parquet files.

The CLI has no option for the simulated time, so the campaigns come from spec files (YAML)
with a short ``simulation.t_end``; ``--n``, ``--seed`` and ``--chunk-size`` override the file.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from campaigns.spec import load_spec, spec_from_preset
from service.cli import main
from storage import Store

REPO = Path(__file__).resolve().parents[2]
VERDICT = [
    "index",
    "sign",
    "M22",
    "D22",
    "D11",
    "K11",
    "stable",
    "paper_stable",
    "failure_reason",
    "eig_stable",
    "eig_fast_ok",
    "sim_ok",
    "cf_settled",
    "limits_ok",
    "simulated",
]
NUMBERS = [
    "max_real_eig",
    "fastest_decay",
    "mu_ts",
    "final_frequency",
    "frequency_nadir",
    "min_voltage",
]

pytestmark = pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")


def write_spec(path: Path, **overrides) -> Path:
    spec = spec_from_preset("vsm", **overrides)
    path.write_text(yaml.safe_dump(spec.model_dump(mode="json"), sort_keys=False))
    return path


def gsc(*argv: str) -> tuple[int, str, str]:
    """``main(argv)`` with its stdout and stderr captured."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def strict_json(text: str):
    """json.loads that rejects NaN and Infinity (what allow_nan=False promises)."""

    def bad(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=bad)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A 64-realisation campaign run by the CLI: (data dir, stdout, store record)."""
    tmp = tmp_path_factory.mktemp("cli")
    # the file says 32 realisations, seed 1, one chunk: the options override it
    spec = write_spec(
        tmp / "spec.yaml",
        n_realisations=32,
        seed=1,
        chunk_size=256,
        simulation={"t_end": 3.0},
        criteria={"eps_rho": 1e-3, "eps_omega": 1e-3},
    )
    out = tmp / "data"
    options = ["--n", "64", "--seed", "3", "--chunk-size", "16", "--workers", "2", "--quiet"]
    rc, stdout, stderr = gsc("campaign", "run", spec, "--out", out, *options)
    assert rc == 0, stderr
    with Store.open(out) as store:
        rows, count = store.list_campaigns()
    assert count == 1
    return out, stdout, rows[0]


def test_run_writes_report_and_summary(finished):
    out, stdout, rec = finished
    assert rec.state == "completed" and (rec.total, rec.n_chunks, rec.done) == (64, 4, 64)
    spec = load_spec(rec.spec_json)
    assert (spec.seed, spec.chunk_size, spec.simulation.t_end) == (3, 16, 3.0)
    assert f"campaign {rec.id}" in stdout and "completed: 64/64" in stdout
    html = (out / "report.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html") and rec.id in html
    summary = strict_json((out / "summary.json").read_text())
    assert summary["campaign"]["id"] == rec.id and summary["campaign"]["state"] == "completed"
    c = summary["counts"]
    assert c["total"] == 64 and c["stable"] == rec.stable
    assert c["failed_numeric"] == rec.failed and c["unstable"] == rec.unstable + rec.failed
    assert set(summary["parameters"]) == {"M22", "D22", "D11", "K11"}
    for p in summary["parameters"].values():
        assert sum(b["n"] for b in p["bins"]) == 64
        assert all({"low", "high", "n", "unstable", "by_criterion"} <= set(b) for b in p["bins"])


def test_list_shows_the_campaign(finished):
    out, _, rec = finished
    rc, stdout, _ = gsc("campaign", "list", "--out", out)
    assert rc == 0
    assert "1 campaign(s)" in stdout
    line = next(ln for ln in stdout.splitlines() if rec.id in ln)
    assert "completed" in line and "64/64" in line


def test_export_csv_and_parquet(finished, tmp_path):
    out, _, _ = finished
    rc, stdout, _ = gsc("campaign", "export", "--format", "csv", "--out", out)
    assert rc == 0 and "wrote 64 rows" in stdout
    df = pd.read_csv(out / "results.csv")
    assert len(df) == 64 and sorted(df["index"]) == list(range(64))
    rc, _, _ = gsc(
        "campaign", "export", "--format", "parquet", "--to", tmp_path / "r.parquet", "--out", out
    )
    assert rc == 0
    pq = pd.read_parquet(tmp_path / "r.parquet")
    assert len(pq) == 64
    np.testing.assert_array_equal(pq["stable"].to_numpy(), df["stable"].to_numpy())


def test_report_rewrites_the_outputs(finished):
    out, _, rec = finished
    before = strict_json((out / "summary.json").read_text())
    (out / "report.html").unlink()
    (out / "summary.json").unlink()
    rc, _, stderr = gsc("campaign", "report", rec.id, "--out", out)
    assert rc == 0, stderr
    assert rec.id in (out / "report.html").read_text()
    assert strict_json((out / "summary.json").read_text()) == before


def test_report_html_shows_the_written_summary(finished):
    """report.html is rendered from summary.json's summary: its counts, recommended ranges and
    top configurations; a summary of another campaign is refused."""
    from campaigns.products import campaign_report, campaign_summary
    from tests.campaigns.test_report_golden import normalise

    out, _, rec = finished
    summary = strict_json((out / "summary.json").read_text())
    html = (out / "report.html").read_text()
    c = summary["counts"]
    assert f'<td class="k">stable</td><td>{c["stable"]}</td>' in html
    for row in summary["top"]:
        assert f'<td class="k">{row["rank"]}</td><td>{row["index"]}</td>' in html
    with Store.open(out) as store:
        stored = store.get_campaign(rec.id)
        again = campaign_summary(store, stored)
        computed = campaign_report(store, stored)
        assert normalise(campaign_report(store, stored, summary=again)) == normalise(computed)
        other = {**again, "campaign": {**again["campaign"], "id": "another"}}
        with pytest.raises(ValueError, match="summary: not the summary of campaign"):
            campaign_report(store, stored, summary=other)


def test_spec_and_preset_together_is_a_usage_error(tmp_path, capsys):
    spec = write_spec(tmp_path / "spec.yaml", n_realisations=8)
    assert main(["campaign", "run", str(spec), "--preset", "vsm", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gsc: error:") and "--preset" in err and len(err.splitlines()) == 1
    assert main(["campaign", "run", "--out", str(tmp_path)]) == 2  # neither
    assert "--preset" in capsys.readouterr().err


def test_resume_needs_an_unfinished_campaign(finished, capsys):
    out, _, rec = finished
    assert main(["campaign", "run", "--resume", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "no unfinished campaign" in err
    assert main(["campaign", "run", "--resume", rec.id, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "already completed" in err


def test_invalid_spec_file_names_the_field(tmp_path, capsys):
    data = spec_from_preset("vsm").model_dump(mode="json")
    data["parameters"][1].update(low=50.0, high=5.0)  # D22: low >= high
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["campaign", "run", str(path), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert "parameters.1" in err and "low" in err and "high" in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    # nothing was submitted
    with Store.open(tmp_path / "d") as store:
        assert store.list_campaigns()[1] == 0


def test_bad_worker_count_is_rejected_before_submission(tmp_path, capsys):
    spec = write_spec(tmp_path / "spec.yaml", n_realisations=8)
    data = tmp_path / "d"
    assert main(["campaign", "run", str(spec), "--workers", "0", "--out", str(data)]) == 2
    assert "--workers" in capsys.readouterr().err
    with Store.open(data) as store:
        assert store.list_campaigns()[1] == 0


def _wait(condition, timeout: float, what: str, proc: subprocess.Popen, log: Path):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if proc.poll() is not None:
            raise AssertionError(
                f"gsc exited ({proc.returncode}) before {what}:\n{log.read_text()}"
            )
        time.sleep(0.1)
    raise TimeoutError(f"{what}: not within {timeout} s:\n{log.read_text()}")


def test_resume_after_sigkill_gives_the_uninterrupted_table(tmp_path):
    spec = write_spec(
        tmp_path / "spec.yaml", n_realisations=128, seed=7, chunk_size=64, simulation={"t_end": 2.0}
    )
    data, log = tmp_path / "killed", tmp_path / "gsc.log"
    with open(log, "wb") as f:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "service.cli",
                "campaign",
                "run",
                str(spec),
                "--out",
                str(data),
                *["--workers", "1", "--chunk-size", "8", "--quiet"],
            ],
            cwd=REPO,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    try:
        # the campaign is submitted (schema made) before the cluster starts
        _wait(lambda: "realisations in 16 chunks" in log.read_text(), 60, "submission", proc, log)
        with Store.open(data) as store:

            def some_chunks_done():
                rows, _ = store.list_campaigns()
                return rows and rows[0].chunks_done >= 3

            _wait(some_chunks_done, 90, "3 chunks done", proc, log)
            os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its worker processes
            assert proc.wait(timeout=10) == -signal.SIGKILL
            (killed,), _ = store.list_campaigns()
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert killed.state == "running" and 3 <= killed.chunks_done < 16

    rc, stdout, stderr = gsc(
        "campaign", "run", "--resume", "--out", data, "--workers", 1, "--quiet"
    )
    assert rc == 0, stderr
    assert f"resuming campaign {killed.id}" in stdout
    options = ["--workers", "2", "--chunk-size", "8", "--quiet"]
    rc, _, stderr = gsc("campaign", "run", spec, "--out", tmp_path / "whole", *options)
    assert rc == 0, stderr

    with Store.open(data) as a, Store.open(tmp_path / "whole") as b:
        (ra,), _ = a.list_campaigns()
        (rb,), _ = b.list_campaigns()
        assert ra.id == killed.id and ra.state == "completed" and ra.chunks_done == 16
        assert ra.spec_hash == rb.spec_hash
        assert (ra.stable, ra.unstable, ra.failed) == (rb.stable, rb.unstable, rb.failed)
        resumed, whole = a.read_results(ra.id), b.read_results(rb.id)
    assert len(resumed) == 128 and resumed["index"].is_unique
    assert set(resumed["index"]) == set(range(128))
    pd.testing.assert_frame_equal(resumed[VERDICT], whole[VERDICT], check_exact=True)
    for col in NUMBERS:
        np.testing.assert_allclose(resumed[col], whole[col], rtol=1e-9, equal_nan=True, err_msg=col)
