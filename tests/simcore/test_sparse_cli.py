"""``gsc simulate --linear-solver auto|dense|sparse``: the choice reaches the integrator, is
reported under ``settings``, gives the dense results, and a bad value is one clear error."""

from __future__ import annotations

import json

import numpy as np

from service.cli import main


def _summary(capsys, *args: str) -> dict:
    rc = main(["simulate", "--t-end", "3", *args, "--json"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    return json.loads(out.out)


def test_linear_solver_flag_runs_sparse_with_the_dense_results(capsys):
    sparse = _summary(capsys, "--linear-solver", "sparse")
    dense = _summary(capsys, "--linear-solver", "dense")
    auto = _summary(capsys)
    assert sparse["settings"]["linear_solver"] == "sparse"
    assert dense["settings"]["linear_solver"] == "dense"
    assert auto["settings"]["linear_solver"] == "auto"
    for key in ("stable", "failure_reason", "criteria"):
        assert sparse[key] == dense[key], key
    for key in ("metrics", "mu"):
        a, b = sparse[key], dense[key]
        assert a.keys() == b.keys()
        for name, value in a.items():
            assert np.isclose(value, b[name], rtol=1e-7, atol=1e-9), name
    for key in ("omega", "v"):
        np.testing.assert_allclose(sparse["final"][key], dense["final"][key], rtol=0, atol=1e-9)


def test_linear_solver_flag_rejects_an_unknown_value(capsys):
    rc = main(["simulate", "--linear-solver", "klu"])
    out = capsys.readouterr()
    assert rc == 2 and out.out == ""
    lines = out.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("gsc: error: argument --linear-solver: invalid choice: 'klu'")
