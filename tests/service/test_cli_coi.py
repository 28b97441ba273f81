"""``gsc simulate``: the ``coi``, ``grid_code``, ``power_balance`` and ``monitored`` keys, the
``--gc-*`` bands and ``--monitor-*`` options, and the time-series columns they add."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from service.cli import main

SHORT = ["--t-end", "3", "--dt", "0.02"]


def run(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_json_keys_and_the_dvsm_rocof_fails_the_windowed_check(capsys):
    rc, out, err = run(capsys, "simulate", "--preset", "dvsm", *SHORT, "--json")
    assert rc == 0, err
    s = json.loads(out)
    c = s["coi"]
    assert {"nadir_hz", "nadir_time_s", "zenith_hz", "final_hz", "rocof_hz_s",
            "rocof_time_s", "rocof_instant_hz_s", "rocof_window_s", "units"} <= set(c)
    assert [u["bus"] for u in c["units"]] == [1, 2, 3]
    assert c["units"][0]["h_s"] == pytest.approx(0.08 / 2)  # dvsm M22 = 0.08: H = M22 / 2
    assert 57.6 < c["nadir_hz"] < 60.0 and c["zenith_hz"] > 60.0
    assert c["final_hz"] == pytest.approx(60.0 * s["metrics"]["final_frequency"], rel=1e-14)
    gc = s["grid_code"]
    assert gc["part_of_verdict"] is False
    assert gc["frequency"]["band_hz"] == pytest.approx([57.6, 62.4])  # 48-52 on 60 Hz
    assert gc["voltage"]["band_kv"] == [200.0, 245.0] and gc["voltage"]["bus"] in range(1, 10)
    assert gc["rocof"]["worst_hz_s"] == c["rocof_hz_s"] > 1.0 and gc["rocof"]["ok"] is False
    assert gc["ok"] is False
    pb = s["power_balance"]
    assert pb["ok"] is True and pb["load_change_mw"] == pytest.approx(50.0)
    assert s["monitored"]["buses"] == [{"bus": 4, "area": 0, "base_kv": 230.0}]
    assert s["settings"]["grid_code"]["rocof_window_s"] == 0.5


def test_bands_change_the_checks(capsys):
    rc, out, err = run(capsys, "simulate", "--preset", "dvsm", *SHORT, "--json",
                       "--gc-frequency-hz", "59.5,60.5", "--gc-rocof-hz-s", "5",
                       "--gc-rocof-window-s", "1", "--gc-voltage-kv", "225,245")
    assert rc == 0, err
    gc = json.loads(out)["grid_code"]
    assert gc["frequency"]["band_hz"] == [59.5, 60.5] and gc["frequency"]["ok"] is False
    assert gc["rocof"]["window_s"] == 1.0 and gc["rocof"]["ok"] is True
    assert gc["voltage"]["band_pu"][0] == pytest.approx(225 / 220)
    assert gc["voltage"]["ok"] is False


@pytest.mark.parametrize(("args", "option"), [
    (["--gc-frequency-hz", "52,48"], "--gc-frequency-hz"),
    (["--gc-frequency-hz", "48"], "--gc-frequency-hz"),
    (["--gc-rocof-window-s", "0"], "--gc-rocof-window-s"),
    (["--monitor-buses", "4,99"], "--monitor-buses"),
    (["--monitor-units", "5"], "--monitor-units"),
])
def test_bad_options_exit_2_naming_the_option(capsys, args, option):
    rc, out, err = run(capsys, "simulate", *SHORT, *args)
    assert rc == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gsc: error: ") and option in lines[0]


def test_out_series_match_the_summary(capsys, tmp_path):
    out = tmp_path / "run"
    rc, stdout, err = run(capsys, "simulate", *SHORT, "--out", str(out), "--json",
                          "--monitor-buses", "5,7", "--monitor-units", "2",
                          "--trip-generator", "3")
    assert rc == 0, err
    s = json.loads(stdout)
    frame = pd.read_csv(out / "timeseries.csv")
    for col in ("omega_coi", "v_kv_5", "v_kv_7", "p_gsc", "q_gsc", "p_gen_2", "q_gen_2"):
        assert col in frame.columns
    assert "p_gen_1" not in frame.columns
    assert frame["v_kv_5"].iloc[0] == pytest.approx(frame["v_5"].iloc[0] * 230.0)
    assert 60.0 * frame["omega_coi"].iloc[-1] == pytest.approx(s["coi"]["final_hz"], abs=1e-12)
    post = frame[frame["t"] >= 1.0]
    assert 60.0 * post["omega_coi"].min() == pytest.approx(s["coi"]["nadir_hz"], abs=1e-12)
    # total converter P: the power-flow generation before, less the tripped unit's after
    gens = s["power_flow"]["generators"]
    assert frame["p_gsc"].iloc[0] == pytest.approx(sum(g["p"] for g in gens), abs=1e-9)
    tripped = next(g["p"] for g in gens if g["bus"] == 3)
    assert s["power_balance"]["lost_infeed_mw"] == pytest.approx(100 * tripped)
    assert frame["p_gen_2"].iloc[0] == pytest.approx(
        next(g["p"] for g in gens if g["bus"] == 2), abs=1e-9)
    assert s["monitored"]["unit_buses"] == [2]
    assert [b["bus"] for b in s["monitored"]["buses"]] == [5, 7]
