"""``gsc study run``: option errors name the option (exit 2, one line), and a short run on
WSCC 9-bus RAW + DYR writes study.json and report.html and prints the table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from service.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"
RAW, DYR = str(DATA / "wscc9_v33.raw"), str(DATA / "wscc9.dyr")


@pytest.mark.parametrize(("args", "needle"), [
    (["--match", "fast"], "argument --match: expected rocof,steady-state"),
    (["--trip-import", "5"], "argument --trip-import: expected BUS:MW"),
    (["--trip-largest", "0"], "argument --trip-largest"),
    (["--case", "nope.raw"], "argument --case"),
    (["--case", RAW, "--dyr", DYR, "--trip-time", "30"], "argument --trip-time"),
    (["--case", RAW, "--dyr", DYR, "--units", "4"], "argument --units: bus 4 has no generator"),
])
def test_option_errors(args, needle, tmp_path, capsys):
    assert main(["study", "run", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gsc: error: ") and needle in err and err.count("\n") == 1


def test_study_run_writes_the_files(tmp_path, capsys):
    out = tmp_path / "study"
    code = main(["study", "run", "--case", RAW, "--dyr", DYR, "--trip-import", "5:20",
                 "--match", "none", "--t-end", "0.9", "--dt", "0.02", "--trip-time", "0.2",
                 "--out", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    for name in ("sm", "vsm", "vsm_coupled", "dvsm"):
        assert f"\n{name} " in text
    s = json.loads((out / "study.json").read_text())
    assert s["settings"]["match"] == [] and s["event"]["mw_lost"] == pytest.approx(20.0)
    assert s["scenarios"]["vsm"]["parameters"]["matching"]["enabled"] is False
    assert (out / "report.html").stat().st_size > 10_000


def test_renewables_default_to_grid_following():
    """``--renewables`` defaults to ``gfl``: constant-power renewables leave ACTIVSg2000's
    synchronous base unstable (docs/models.md); ``constant-power`` is still accepted."""
    from service.cli import build_parser
    from service.study_cmd import options

    parse = build_parser().parse_args
    assert options(parse(["study", "run", "--out", "x"])).renewables == "gfl"
    chosen = parse(["study", "run", "--out", "x", "--renewables", "constant-power"])
    assert options(chosen).renewables == "constant-power"


def test_load_model_option(capsys):
    """``--load-model`` defaults to ``z``; ``p`` and ``i`` are accepted, others refused."""
    from service.cli import build_parser
    from service.study_cmd import options

    parse = build_parser().parse_args
    assert options(parse(["study", "run", "--out", "x"])).load_model == "z"
    assert options(parse(["study", "run", "--out", "x", "--load-model", "p"])).load_model == "p"
    with pytest.raises(SystemExit):
        parse(["study", "run", "--out", "x", "--load-model", "zip"])
    assert "--load-model" in capsys.readouterr().err


def test_filter_options():
    """The study's converters default to the per-unit filter; ``--filter paper`` and the
    per-unit values are options; contradictory or zero values name the option."""
    from service.cli import build_parser
    from service.errors import CLIError
    from service.study_cmd import options

    parse = build_parser().parse_args
    flt = options(parse(["study", "run", "--out", "x"])).filter
    assert flt.per_unit and (flt.x_pu, flt.b_pu) == (0.05, 1.5e-4)
    assert not options(parse(["study", "run", "--out", "x", "--filter", "paper"])).filter.per_unit
    flt = options(parse(["study", "run", "--out", "x", "--filter-x-pu", "0.1"])).filter
    assert flt.per_unit and flt.x_pu == 0.1 and flt.b_pu == 1.5e-4
    with pytest.raises(CLIError, match="sets the per-unit filter"):
        options(parse(["study", "run", "--out", "x", "--filter", "paper", "--filter-b-pu", "0"]))
    with pytest.raises(CLIError, match="must be > 0") as exc:
        options(parse(["study", "run", "--out", "x", "--filter-x-pu", "0"]))
    assert exc.value.option == "--filter-x-pu"
