"""The ``gsc`` command line, called in-process through ``main([...])`` (and once as the installed
console script): JSON summary, output files, option validation."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pandas as pd
import pytest

from service.cli import main
from simcore.metrics import MU_KEYS

SHORT = ["--t-end", "3", "--dt", "0.02"]  # keeps each run well under a second
CRITERIA_KEYS = {"cf_settled", "eig_stable", "eig_fast_ok", "sim_ok", "limits_ok"}
BUSES = list(range(1, 10))
IBR_BUSES = [1, 2, 3]


def _strict_json(text: str) -> dict:
    def reject(token: str):
        raise ValueError(f"non-JSON constant {token}")

    return json.loads(text, parse_constant=reject)


def run_cli(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def run_json(capsys, *args: str) -> dict:
    rc, out, err = run_cli(capsys, "simulate", *args, "--json")
    assert rc == 0, err
    return _strict_json(out)  # the whole of stdout is one JSON object


def run_json_module(*args: str) -> dict:
    """``run_json`` for module-scoped fixtures (``capsys`` is function-scoped)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["simulate", *args, "--json"]) == 0
    return _strict_json(buf.getvalue())


@pytest.fixture(scope="module")
def default_summary() -> dict:
    """The full default job (20 s), run once for the module."""
    return run_json_module()


@pytest.fixture(scope="module")
def short_summary() -> dict:
    return run_json_module(*SHORT)


def test_default_job_is_stable_and_reports_everything(default_summary):
    s = default_summary
    assert s["stable"] is True and s["paper_stable"] is True
    assert s["failure_reason"] == ""
    assert s["criteria"] == {k: True for k in CRITERIA_KEYS}
    st = s["settings"]
    assert st["preset"] == "vsm" and st["dual"] is False
    assert st["event"] == {"type": "load_step", "time": 1.0, "bus": 5, "p": 0.5, "q": 0.5}
    assert (st["t_end"], st["dt"]) == (20.0, 0.01)
    assert st["M"] == [[0.0, 0.0], [0.0, 10.0]]
    assert s["mu"]["ts"] > 0


def test_json_power_flow_matches_reference(short_summary):
    pf = short_summary["power_flow"]
    assert [b["bus"] for b in pf["buses"]] == BUSES
    by_bus = {b["bus"]: b for b in pf["buses"]}
    assert by_bus[5]["v"] == pytest.approx(0.99563, abs=1e-4)
    assert by_bus[1]["theta_deg"] == pytest.approx(0.0, abs=1e-12)
    assert by_bus[2]["theta_deg"] == pytest.approx(9.28, abs=1e-2)
    assert [g["bus"] for g in pf["generators"]] == IBR_BUSES
    assert {"bus", "p", "q"} <= set(pf["generators"][0])
    assert pf["generators"][1]["p"] == pytest.approx(1.63)


def test_json_keys_and_shapes(short_summary):
    s = short_summary
    assert set(s["criteria"]) == CRITERIA_KEYS
    assert isinstance(s["stable"], bool) and isinstance(s["paper_stable"], bool)
    assert s["zero_mode_removed"] is True  # vsm has no angle stiffness
    eig = s["eigenvalues"]
    assert len(eig) == s["n_modes"] == 8 and all(len(e) == 2 for e in eig)
    assert max(e[0] for e in eig) == pytest.approx(s["max_real_eig"])
    assert min(abs(complex(*e)) for e in eig) > 1e-3  # the structural zero is gone
    assert set(s["mu"]) == set(MU_KEYS)
    assert [r["bus"] for r in s["mu_per_bus"]] == IBR_BUSES
    assert all(set(r) == {"bus", *MU_KEYS} for r in s["mu_per_bus"])
    assert sum(r["ts"] for r in s["mu_per_bus"]) == pytest.approx(s["mu"]["ts"])
    assert {"final_frequency", "frequency_nadir", "max_rocof_hz_s", "min_voltage"} <= set(
        s["metrics"]
    )
    final = s["final"]
    assert final["buses"] == IBR_BUSES
    assert len(final["omega"]) == len(final["v"]) == 3
    assert all(abs(w - 1) < 0.01 for w in final["omega"])
    assert [q["bus"] for q in s["qep"]] == IBR_BUSES
    for q in s["qep"]:
        assert len(q["coefficients"]) == 5
        assert all(len(r) == 2 for r in q["roots"])
    # vsm: det M = 0 and det K = 0, so a4 = a0 = 0 and the roots are 0, -2, -20 (1/s)
    assert s["qep"][0]["coefficients"] == pytest.approx([0.0, 400.0, 220.0, 10.0, 0.0])
    assert sorted(r[0] for r in s["qep"][0]["roots"]) == pytest.approx([-20.0, -2.0, 0.0])
    assert {"M", "D", "K", "dual", "event", "t_end", "dt"} <= set(s["settings"])
    assert s["settings"]["t_end"] == 3.0 and s["settings"]["dt"] == 0.02
    assert {"setup", "eigen", "simulation", "total"} <= set(s["wall_s"])


def test_param_changes_settings_and_results(capsys, short_summary):
    s = run_json(capsys, *SHORT, "--param", "M22=5", "--param", "D12=0.5")
    assert s["settings"]["M"] == [[0.0, 0.0], [0.0, 5.0]]
    assert s["settings"]["D"] == [[1.0, 0.5], [0.0, 20.0]]
    assert s["settings"]["params"] == {"M22": 5.0, "D12": 0.5}
    assert s["max_real_eig"] != pytest.approx(short_summary["max_real_eig"], rel=1e-3)
    assert s["mu"]["ts"] != pytest.approx(short_summary["mu"]["ts"], rel=1e-6)
    assert s["qep"][0]["coefficients"] != short_summary["qep"][0]["coefficients"]


def test_tied_parameter_follows_its_leader(capsys):
    s = run_json(capsys, *SHORT, "--preset", "vsm_coupled", "--param", "D12=0.3", "--no-event")
    assert s["settings"]["D"] == [[1.0, 0.3], [0.3, 20.0]]


def test_no_event_leaves_the_operating_point(capsys):
    s = run_json(capsys, *SHORT, "--no-event")
    assert s["settings"]["event"] is None
    assert abs(s["mu"]["ts"]) < 1e-12
    assert all(abs(r["ts"]) < 1e-12 for r in s["mu_per_bus"])


def test_failed_run_gives_null_not_nan(capsys):
    # vsm matrices with the dual ordering diverge: mu is NaN in simcore, null in the JSON
    s = run_json(capsys, *SHORT, "--dual")
    assert s["settings"]["dual"] is True
    assert s["stable"] is False and s["criteria"]["sim_ok"] is False
    assert s["failure_reason"] == "newton_divergence"
    assert s["mu"]["ts"] is None and s["metrics"]["final_frequency"] is None
    assert s["integration"]["fail_time"] > 1.0


def test_out_writes_csv_summary_and_plot(capsys, tmp_path):
    out = tmp_path / "run"
    rc, stdout, err = run_cli(capsys, "simulate", *SHORT, "--out", str(out), "--json")
    assert rc == 0, err
    files = sorted(p.name for p in out.iterdir())
    assert files == ["plot.png", "summary.json", "timeseries.csv"]
    assert _strict_json((out / "summary.json").read_text()) == _strict_json(stdout)
    assert (out / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    frame = pd.read_csv(out / "timeseries.csv")
    expected = ["t"]
    for bus in BUSES:
        expected += [f"v_{bus}", f"theta_{bus}"]
    for bus in IBR_BUSES:
        expected += [f"omega_{bus}", f"rho_{bus}"]
    expected += ["omega_coi", "v_kv_4", "p_gsc", "q_gsc"]  # CoI, monitored bus and units
    for bus in IBR_BUSES:
        expected += [f"p_gen_{bus}", f"q_gen_{bus}"]
    assert list(frame.columns) == expected
    first = frame.iloc[0]
    assert first["t"] == 0.0
    assert first["theta_1"] == pytest.approx(0.0, abs=1e-12)  # degrees
    assert first["theta_2"] == pytest.approx(9.28, abs=1e-2)
    assert first["v_5"] == pytest.approx(0.99563, abs=1e-4)
    assert first["omega_1"] == 1.0 and first["rho_1"] == 0.0
    assert frame["t"].iloc[-1] == pytest.approx(3.0)
    assert (frame["t"] == 1.0).sum() == 2  # the load step: before and after the jump
    assert len(frame) == 3 / 0.02 + 2
    final = _strict_json(stdout)["final"]
    assert frame["omega_2"].iloc[-1] == pytest.approx(final["omega"][1], abs=1e-12)
    assert frame["v_3"].iloc[-1] == pytest.approx(final["v"][2], abs=1e-12)


def test_out_parquet(capsys, tmp_path):
    rc, stdout, err = run_cli(
        capsys, "simulate", *SHORT, "--no-event", "--out", str(tmp_path), "--format", "parquet"
    )
    assert rc == 0, err
    assert "wrote" in stdout and "verdict:" in stdout
    frame = pd.read_parquet(tmp_path / "timeseries.parquet")
    assert frame.columns[0] == "t" and "rho_3" in frame.columns
    assert not (tmp_path / "timeseries.csv").exists()
    assert (tmp_path / "plot.png").exists() and (tmp_path / "summary.json").exists()


def test_text_output(capsys):
    rc, out, err = run_cli(capsys, "simulate", *SHORT)
    assert rc == 0 and err == ""
    for needle in (
        "verdict: UNSTABLE (cf_not_settled)",
        "cf_settled",
        "limits_ok",
        "power flow",
        "0.99563",
        "eigenvalues: 8 modes",
        "least damped",
        "mu (post-disturbance)",
        "ts =",
        "wall time",
    ):
        assert needle in out, needle


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--param", "X9=1"], "--param"),
        (["--param", "M22=abc"], "--param"),
        (["--param", "M22"], "--param"),
        (["--param", "M11=-1"], "--param"),  # M not positive semi-definite
        (["--step-bus", "42"], "--step-bus"),
        (["--step-bus", "five"], "--step-bus"),
        (["--t-end", "0"], "--t-end"),
        (["--t-end", "-3"], "--t-end"),
        (["--dt", "0"], "--dt"),
        (["--dt", "5", "--t-end", "3"], "--dt"),
        (["--step-time", "3", "--t-end", "3"], "--step-time"),
        (["--step-time", "0"], "--step-time"),
        (["--case", "no-such-case"], "--case"),
        (["--preset", "nope"], "--preset"),
        (["--load-model", "x"], "--load-model"),
        (["--format", "xlsx"], "--format"),
        (["--format", "csv"], "--format"),  # without --out
        (["--no-event", "--step-p", "1"], "--no-event"),
    ],
)
def test_bad_options_exit_2_naming_the_option(capsys, args, option):
    rc, out, err = run_cli(capsys, "simulate", *args)
    assert rc == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gsc: error: ")
    assert option in lines[0]
    assert "Traceback" not in err


def test_case_from_a_file(capsys, tmp_path):
    path = tmp_path / "nine.json"
    path.write_text(resources.files("simcore.cases").joinpath("wscc9.json").read_text())
    s = run_json(capsys, "--case", str(path), *SHORT, "--no-event")
    assert s["settings"]["case_arg"] == str(path)
    assert len(s["power_flow"]["buses"]) == 9
    broken = tmp_path / "broken.json"
    broken.write_text("{ not json")
    rc, out, err = run_cli(capsys, "simulate", "--case", str(broken))
    assert rc == 2 and out == "" and err.startswith("gsc: error: argument --case: ")


def test_missing_subcommand_and_version(capsys):
    rc, _, err = run_cli(capsys)
    assert rc == 2 and err.startswith("gsc: error: ")
    rc, out, _ = run_cli(capsys, "--version")
    assert rc == 0 and out.strip() == "gsc 0.1.0"


def test_installed_console_script(tmp_path):
    exe = Path(sys.executable).with_name("gsc")
    script = str(exe) if exe.exists() else shutil.which("gsc")
    assert script, "the gsc console script is not installed (pip install .)"
    proc = subprocess.run(
        [script, "simulate", "--t-end", "1", "--dt", "0.05", "--no-event", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    s = _strict_json(proc.stdout)
    assert s["case"] == "wscc9" and s["settings"]["event"] is None
    assert s["stable"] is True  # without an event the run stays at its equilibrium
