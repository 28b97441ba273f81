"""``gsc simulate`` with synchronous machines: options, JSON (``machines[]``), files, errors."""

from __future__ import annotations

import pandas as pd
import pytest

from tests.service.test_cli import SHORT, _strict_json, run_cli, run_json, run_json_module

MACHINE_KEYS = {"bus", "model", "delta_deg", "ed1", "eq1", "efd"}


@pytest.fixture(scope="module")
def two_axis() -> dict:
    return run_json_module(*SHORT, "--generators", "two-axis", "--exciter", "dc1",
                           "--damping", "0")


def test_machine_initial_conditions_in_json(two_axis):
    machines = two_axis["machines"]
    assert [m["bus"] for m in machines] == [1, 2, 3]
    assert all(set(m) == MACHINE_KEYS for m in machines)
    assert [round(m["delta_deg"], 1) for m in machines] == [3.6, 61.1, 54.1]
    assert [round(m["efd"], 3) for m in machines] == [1.082, 1.789, 1.403]
    st = two_axis["settings"]
    assert (st["generators"], st["exciter"], st["governor"], st["pss"]) == (
        "two-axis", "dc1", "none", "none")
    assert st["damping"] == 0.0
    assert two_axis["qep"] == []  # the per-converter QEP does not apply
    assert two_axis["active_limits"] == []
    assert two_axis["zero_mode_removed"] is True
    assert two_axis["n_modes"] == 20
    # frequency of a machine = its rotor speed
    assert len(two_axis["final"]["omega"]) == 3
    assert all(w < 1.0 for w in two_axis["final"]["omega"])


def test_gsc_runs_report_no_machines(capsys):
    s = run_json(capsys, *SHORT, "--no-event")
    assert s["machines"] == [] and s["settings"]["generators"] == "gsc"
    assert len(s["qep"]) == 3


@pytest.mark.parametrize("model", ["classical", "sixth"])
def test_other_machine_models_run(capsys, model):
    extra = [] if model == "classical" else ["--exciter", "dc1", "--governor", "tg1", "--pss",
                                             "pss2"]
    s = run_json(capsys, *SHORT, "--generators", model, *extra, "--damping", "1",
                 "--load-model", "z")
    assert s["criteria"]["sim_ok"] is True
    assert {m["model"] for m in s["machines"]} == {model}
    assert s["settings"]["load_model"] == "z"


def test_text_summary_and_files(capsys, tmp_path):
    rc, out, err = run_cli(capsys, "simulate", *SHORT, "--generators", "two-axis", "--exciter",
                           "dc1", "--out", str(tmp_path))
    assert rc == 0, err
    assert "3 synchronous machines (two-axis), exciter dc1" in out
    assert "machine initial conditions:" in out and "rotor speed" in out
    frame = pd.read_csv(tmp_path / "timeseries.csv")
    assert {"omega_1", "omega_2", "omega_3", "v_5"} <= set(frame.columns)
    assert not any(c.startswith("rho_") for c in frame.columns)
    summary = _strict_json((tmp_path / "summary.json").read_text())
    assert frame["omega_2"].iloc[-1] == pytest.approx(summary["final"]["omega"][1], abs=1e-12)
    assert (tmp_path / "plot.png").stat().st_size > 1000


@pytest.mark.parametrize(
    ("args", "option", "text"),
    [
        (["--exciter", "dc1"], "--exciter", "synchronous machines only"),
        (["--damping", "1"], "--damping", "synchronous machines only"),
        (["--generators", "two-axis", "--pss", "pss2"], "--pss", "add --exciter dc1"),
        (["--generators", "classical", "--exciter", "dc1"], "--exciter", "no field dynamics"),
        (["--generators", "two-axis", "--param", "M22=3"], "--param", "GSC matrices"),
        (["--generators", "from-dyr"], "--generators", "needs --dyr PATH"),
        (["--generators", "two-axis", "--damping", "-1"], "--damping", "must be >= 0"),
        (["--generators", "fourth"], "--generators", "invalid choice"),
    ],
)
def test_bad_machine_options(capsys, args, option, text):
    rc, out, err = run_cli(capsys, "simulate", *SHORT, *args)
    assert rc == 2 and out == ""
    assert err.startswith("gsc: error: ") and option in err and text in err
    assert err.count("\n") == 1


def test_from_dyr(capsys):
    from tests.simcore.test_dyr_dynamics import DATA

    # a case other than the built-in wscc9 names its event (no silent default load step)
    rc, out, err = run_cli(capsys, "simulate", *SHORT, "--case", str(DATA / "wscc9_v33.raw"),
                           "--dyr", str(DATA / "wscc9.dyr"), "--generators", "from-dyr",
                           "--step-bus", "5", "--json")
    assert rc == 0, err
    s = _strict_json(out)
    assert [m["model"] for m in s["machines"]] == ["classical", "sixth", "sixth"]
    assert s["settings"]["dyr"].endswith("wscc9.dyr")
    lines = err.splitlines()
    assert all(line.startswith("gsc: warning: ") for line in lines)
    assert any("GENROU" in line and "sixth-order" in line for line in lines)
    assert any("stabiliser at bus 3 is not used" in line for line in lines)
    assert any("HYGOV record ignored" in line for line in lines)  # unknown records too


def test_dyr_with_gsc_is_an_error(capsys):
    from tests.simcore.test_dyr_dynamics import DATA

    rc, _, err = run_cli(capsys, "simulate", *SHORT, "--dyr", str(DATA / "wscc9.dyr"))
    assert rc == 2 and "--dyr" in err and "synchronous machines only" in err
