"""``gsc simulate --replace/--renewables/--controls`` and ``--trip-largest/--trip-import``:
the fleet in the settings, the events' MW lost and share of load, and each option's errors
(exit 2, one line naming the option and the bad unit)."""

from __future__ import annotations

import pytest

from tests.service.test_cli import SHORT, run_cli, run_json


def _error(capsys, *args: str) -> str:
    rc, out, err = run_cli(capsys, "simulate", *args)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gsc: error: "), err
    return lines[0].removeprefix("gsc: error: ")


def test_mixed_fleet_settings_and_notes(capsys):
    s = run_json(capsys, *SHORT, "--replace", "2,3", "--step-p", "0.1", "--step-q", "0.05")
    st = s["settings"]
    assert st["replace"] == "2,3" and st["renewables"] == "constant-power"
    assert st["controls"] == "paper"
    assert st["fleet"] == {"gsc": {"count": 2, "mva": 320.0, "buses": "buses 2, 3"},
                           "machine": {"count": 1, "mva": 247.5, "buses": "buses 1"}}
    assert any(n.startswith("controls paper: the paper's DC1 exciter on 1 of 1") for n in
               st["notes"])
    assert s["mu_per_bus"][0]["bus"] == 2 and [q["bus"] for q in s["qep"]] == [2, 3]
    assert s["integration"]["fail_time"] is None


def test_default_is_unchanged(capsys):
    s = run_json(capsys, *SHORT)
    assert s["settings"]["replace"] == "all" and s["settings"]["fleet"]["gsc"]["count"] == 3
    assert s["settings"]["notes"] == [] and s["settings"]["controls"] is None


def test_trip_largest_and_import_report_mw_lost(capsys):
    s = run_json(capsys, *SHORT, "--trip-largest")
    ev = s["event"]
    assert (ev["kind"], ev["bus"]) == ("generator_trip", 2)  # G2, 163 MW
    assert ev["mw_lost"] == pytest.approx(163.0) and ev["mw_lost_total"] == pytest.approx(163.0)
    assert ev["share_of_load"] == pytest.approx(100 * 163 / 315)
    assert s["settings"]["trips"] == [{"bus": 2, "id": None, "time": 1.0, "largest": True}]
    s = run_json(capsys, *SHORT, "--trip-import", "7:40", "--trip-largest", "2",
                 "--trip-time", "0.5")
    kinds = [(e["kind"], e["bus"]) for e in s["events"]]
    assert kinds == [("import_trip", 7), ("generator_trip", 2), ("generator_trip", 3)]
    imp = s["events"][0]
    assert imp["mw_lost"] == pytest.approx(40.0, abs=1e-9)  # MW lost = the injection
    assert imp["id"] == "IMP" and imp["time_s"] == 0.5
    assert s["event"]["mw_lost_total"] == pytest.approx(40.0 + 163.0 + 85.0)
    assert s["event"]["share_of_load_total"] == pytest.approx(100 * 288.0 / 315.0)
    assert s["settings"]["imports"] == [{"bus": 7, "id": "IMP", "mw": 40.0, "time": 0.5}]
    gens = s["power_flow"]["generators"]
    assert len(gens) == 4  # the import is in the operating point
    rc, out, err = run_cli(capsys, "simulate", *SHORT, "--trip-import", "7:40")
    assert rc == 0, err
    assert "event: import trip at bus 7 (ID 'IMP'), t = 1.0 s: 40.00 MW lost, 12.70 % of " \
           "the load" in out


@pytest.mark.parametrize(("args", "message"), [
    (["--replace", "4"], "--replace: 4: bus: bus 4 has no generator in case 'wscc9'"),
    (["--replace", "2,2"], "--replace: 2 names the same generator as 2"),
    (["--replace", "2:"], "--replace: '2:': expected BUS[:ID], got '2:' (empty ID)"),
    (["--replace", "x"], "argument --replace"),
    (["--replace", "all", "--generators", "sixth"], "--replace: all makes every generator"),
    (["--renewables", "gfl"], "--renewables: gfl: the grid-following converter model is not "
                              "available yet"),
    (["--controls", "paper"], "--controls: applies to synchronous machines only"),
    (["--replace", "none", "--controls", "paper", "--exciter", "dc1"],
     "--controls: not with --exciter"),
    (["--trip-import", "1:50"], "--trip-import: 1:50: bus: 1 is the slack bus"),
    (["--trip-import", "99:50"], "--trip-import: 99:50: bus: 99 is not a bus"),
    (["--trip-import", "7"], "argument --trip-import: expected BUS:MW"),
    (["--trip-import", "7:-1"], "argument --trip-import: MW must be > 0"),
    (["--trip-largest", "0"], "argument --trip-largest: expected a number of units >= 1"),
    (["--trip-largest", "4"], "--trip-largest: n: 4 units asked for"),
    (["--trip-largest", "--no-event"], "--no-event: not allowed with --trip-largest"),
    (["--trip-time", "2"], "--trip-time: needs --trip-generator or --trip-largest or "
                           "--trip-import"),
])
def test_option_errors(capsys, args, message):
    if message.startswith("--renewables"):
        try:
            import simcore.build_gfl  # noqa: F401
            pytest.skip("the grid-following model exists")
        except ImportError:
            pass
    assert message in _error(capsys, *SHORT, *args)


def test_replace_errors_are_sized_for_large_grids(capsys):
    text = _error(capsys, "--case", "activsg2000", "--replace", "1004:1,123456",
                  "--trip-largest")
    assert "--replace: 123456: bus: 123456 is not a bus of case" in text
    assert "2000 buses" in text and len(text) < 300


def test_controls_from_dyr_on_the_builtin_data(capsys):
    """wscc9's built-in data hold a DC1, TG1 and PSS2 record per machine: from-dyr uses them
    all, and says so; the per-control options are then not reported."""
    s = run_json(capsys, *SHORT, "--replace", "none", "--controls", "from-dyr")
    st = s["settings"]
    assert st["controls"] == "from-dyr" and st["exciter"] is None and st["pss"] is None
    assert st["fleet"] == {"machine": {"count": 3, "mva": 567.5, "buses": "buses 1, 2, 3"}}
    assert st["notes"][-1] == ("controls from-dyr: the paper's DC1 exciter on 0 of 3 machines, "
                               "the paper's TG1 governor on 0 of 3 machines, the paper's PSS2 "
                               "on 0 of 3 machines")
    assert s["integration"]["fail_time"] is None and len(s["machines"]) == 3
