"""``gsc simulate --trip-generator``: the trip event, its summary (MW lost, share of the load),
the event choice on cases other than wscc9, and output sized for large grids."""

from __future__ import annotations

import json
from importlib import resources

import pytest

from tests.service.test_cli import SHORT, run_cli, run_json

N_CHAIN = 35  # buses hung off bus 5 of wscc9: 44 buses in all, more than the full-table limit


@pytest.fixture(scope="module")
def big_case(tmp_path_factory):
    """wscc9 with a radial chain of 35 lightly loaded buses (101..135) from bus 5."""
    data = json.loads(resources.files("simcore.cases").joinpath("wscc9.json").read_text())
    data["name"] = "wscc9-chain"
    prev = 5
    for k in range(N_CHAIN):
        number = 101 + k
        data["buses"].append({"number": number, "kind": "pq", "base_kv": 230.0})
        data["loads"].append({"bus": number, "p": 0.002, "q": 0.001})
        data["branches"].append({"from_bus": prev, "to_bus": number, "r": 0.001, "x": 0.01,
                                 "b": 0.002})
        prev = number
    path = tmp_path_factory.mktemp("cases") / "chain.json"
    path.write_text(json.dumps(data))
    return path


def test_trip_of_a_converter_reports_the_lost_infeed(capsys):
    s = run_json(capsys, *SHORT, "--trip-generator", "3")
    ev = s["event"]
    assert ev["kind"] == "generator_trip" and ev["bus"] == 3 and ev["id"] is None
    assert ev["time_s"] == 1.0
    assert ev["mw_lost"] == pytest.approx(85.0, abs=1e-9)  # wscc9: G3 at 85 MW
    assert ev["share_of_load"] == pytest.approx(100 * 85.0 / 315.0, abs=1e-9)
    assert s["events"] == [ev]
    assert s["settings"]["event"] is None  # no load step
    assert s["settings"]["trips"] == [{"bus": 3, "id": None, "time": 1.0}]
    assert s["integration"]["fail_time"] is None
    # the remaining converters pull the frequency down (droop), the tripped one is not counted
    assert s["metrics"]["final_frequency"] < 1.0 - 1e-3


def test_trip_and_load_step_together(capsys):
    rc, out, err = run_cli(capsys, "simulate", *SHORT, "--trip-generator", "2",
                           "--trip-time", "1.5", "--step-bus", "6", "--step-p", "0.2")
    assert rc == 0, err
    lines = out.splitlines()
    assert lines[1] == "event: load step +0.2 pu P +0.5 pu Q (system base) at bus 6, t = 1.0 s"
    assert lines[2] == ("event: generator trip at bus 2, t = 1.5 s: 163.00 MW lost, 51.75 % of "
                        "the load")
    s = run_json(capsys, *SHORT, "--trip-generator", "2", "--trip-time", "1.5",
                 "--step-bus", "6", "--step-p", "0.2")
    assert [e["kind"] for e in s["events"]] == ["load_step", "generator_trip"]
    assert s["events"][0] == {"kind": "load_step", "bus": 6, "time_s": 1.0, "p": 0.2, "q": 0.5}
    assert s["event"]["kind"] == "generator_trip" and s["event"]["time_s"] == 1.5
    # the text lists the events in time order
    rc, out, _ = run_cli(capsys, "simulate", *SHORT, "--trip-generator", "2", "--trip-time",
                         "1", "--step-bus", "6", "--step-time", "2")
    assert rc == 0
    assert out.splitlines()[1].startswith("event: generator trip at bus 2, t = 1.0 s")
    assert out.splitlines()[2].startswith("event: load step +0.5 pu P +0.5 pu Q")


def test_two_trips(capsys):
    """--trip-generator repeats; both units trip at --trip-time (the run's verdict may be
    anything: the exit code is 0 either way)."""
    s = run_json(capsys, *SHORT, "--trip-generator", "3", "--trip-generator", "1",
                 "--trip-time", "2")
    assert [(e["kind"], e["bus"], e["time_s"]) for e in s["events"]] == [
        ("generator_trip", 3, 2.0), ("generator_trip", 1, 2.0)]
    assert s["event"]["bus"] == 3
    assert sum(e["mw_lost"] for e in s["events"]) == pytest.approx(85.0 + 71.641, abs=1e-2)


@pytest.mark.parametrize(
    ("args", "option", "text"),
    [
        (["--trip-generator", "4"], "--trip-generator", "bus 4 has no generator"),
        (["--trip-generator", "x"], "--trip-generator", "BUS[:ID]"),
        (["--trip-generator", "2:"], "--trip-generator", "empty ID"),
        (["--trip-generator", "3:1"], "--trip-generator", "no IDs"),
        (["--trip-generator", "99"], "--trip-generator", "not a bus"),
        (["--trip-generator", "3", "--trip-generator", "3"], "--trip-generator", "same"),
        (["--trip-time", "2"], "--trip-time", "needs --trip-generator"),
        (["--trip-generator", "3", "--trip-time", "3"], "--trip-time", "(0, t_end"),
        (["--trip-generator", "3", "--no-event"], "--no-event", "--trip-generator"),
    ],
)
def test_bad_trip_options(capsys, args, option, text):
    rc, out, err = run_cli(capsys, "simulate", *SHORT, *args)
    assert rc == 2 and out == ""
    assert err.startswith(f"gsc: error: argument {option}: ") and text in err
    assert err.count("\n") == 1


def test_machine_trip_from_the_command_line(capsys):
    s = run_json(capsys, *SHORT, "--generators", "classical", "--damping", "2",
                 "--trip-generator", "3")
    assert s["event"]["mw_lost"] == pytest.approx(85.0, abs=1e-9)
    assert s["integration"]["fail_time"] is None
    assert s["final"]["buses"] == [1, 2, 3]
    # the two machines left slow down; the centre of inertia ignores the tripped one
    assert s["final"]["omega"][0] < 1.0 and s["final"]["omega"][1] < 1.0
    assert s["metrics"]["final_frequency"] < 1.0 - 1e-3


# ------------------------------------------------------------------ other cases, large grids
def test_other_cases_must_choose_their_event(capsys, big_case):
    rc, out, err = run_cli(capsys, "simulate", *SHORT, "--case", str(big_case))
    assert rc == 2 and out == ""
    assert err.startswith("gsc: error: argument --case: case 'wscc9-chain' needs an event")
    for option in ("--step-bus", "--trip-generator", "--no-event"):
        assert option in err
    rc, _, err = run_cli(capsys, "simulate", *SHORT, "--case", str(big_case), "--step-p", "0.1")
    assert rc == 2 and err.startswith("gsc: error: argument --step-bus: required with case")
    for event in (["--no-event"], ["--trip-generator", "3", "--trip-time", "0.2"],
                  ["--step-bus", "120", "--step-time", "0.2"]):
        s = run_json(capsys, "--t-end", "0.4", "--dt", "0.05", "--case", str(big_case), *event)
        assert len(s["power_flow"]["buses"]) == 9 + N_CHAIN


def test_wrong_bus_on_a_large_grid_names_a_few_candidates(capsys, big_case):
    rc, _, err = run_cli(capsys, "simulate", *SHORT, "--case", str(big_case),
                         "--step-bus", "200")
    assert rc == 2
    assert err == ("gsc: error: argument --step-bus: bus 200 is not in case 'wscc9-chain' "
                   "(44 buses, 1..135; nearest to 200: 131, 132, 133, 134, 135)\n")


def test_text_summary_of_a_large_grid_shows_extremes(capsys, big_case):
    rc, out, err = run_cli(capsys, "simulate", "--t-end", "0.4", "--dt", "0.05", "--case",
                           str(big_case), "--step-bus", "135", "--step-p", "0.01",
                           "--step-time", "0.2")
    assert rc == 0, err
    assert "  44 buses (more than 30: extremes only; every row is in --json)" in out
    assert "  bus   v [pu]   theta [deg]" not in out  # no row per bus
    assert not any(line.startswith("  135 ") for line in out.splitlines())
    v_line = next(line for line in out.splitlines() if line.startswith("  v: min "))
    s = run_json(capsys, "--t-end", "0.4", "--dt", "0.05", "--case", str(big_case),
                 "--step-bus", "135", "--step-p", "0.01", "--step-time", "0.2")
    buses = s["power_flow"]["buses"]
    lo, hi = min(buses, key=lambda r: r["v"]), max(buses, key=lambda r: r["v"])
    assert v_line == (f"  v: min {lo['v']:.5f} pu (bus {lo['bus']}), "
                      f"max {hi['v']:.5f} pu (bus {hi['bus']})")
    assert "generator bus   p [pu]" in out  # 3 generators: the full table stays


def test_text_summary_of_a_small_grid_keeps_the_full_table(capsys):
    rc, out, _ = run_cli(capsys, "simulate", *SHORT)
    assert rc == 0
    assert "  bus   v [pu]   theta [deg]" in out and "extremes only" not in out
    rows = [line for line in out.splitlines() if line.startswith("    5  ")]
    assert len(rows) == 1
