"""The one JSON-safe rule (campaigns.jsonsafe.jsonable), shared by every layer."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from campaigns import analysis
from campaigns.jsonsafe import jsonable
from service import summary


@pytest.mark.parametrize(
    "missing",
    [None, math.nan, math.inf, -math.inf, np.float32("nan"), np.float64("-inf"),
     np.float16("inf"), pd.NA, pd.NaT, np.datetime64("NaT"), np.timedelta64("NaT")],
    ids=repr,
)
def test_every_missing_value_becomes_none(missing):
    assert jsonable(missing) is None
    assert jsonable({"x": [missing]}) == {"x": [None]}


def test_plain_types_and_containers():
    value = {
        1: np.int64(3),
        "b": np.bool_(True),
        "f": np.float32(0.5),
        "s": "text",
        "t": (1, 2.0),
        "a": np.array([[1.0, np.nan], [np.inf, 2.0]]),
        "nested": {"i": np.int8(-1), "na": pd.NA},
        "masked": pd.array([True, None], dtype="boolean").tolist(),
    }
    out = jsonable(value)
    assert out == {"1": 3, "b": True, "f": 0.5, "s": "text", "t": [1, 2.0],
                   "a": [[1.0, None], [None, 2.0]], "nested": {"i": -1, "na": None},
                   "masked": [True, None]}
    assert type(out["1"]) is int and type(out["b"]) is bool and type(out["f"]) is float
    assert json.loads(json.dumps(out, allow_nan=False)) == out


def test_other_objects_become_their_text():
    assert jsonable(pd.Timestamp("2026-12-24T01:00")) == "2026-12-24 01:00:00"
    assert jsonable(1 + 2j) == "(1+2j)"


def test_one_definition_everywhere():
    """The campaign summary and the simulate summary use the same function (one NA rule)."""
    assert analysis.jsonable is jsonable
    assert summary.jsonable is jsonable
    assert summary.to_json({"x": pd.NA, "y": np.float64("nan"), "z": np.int32(2)}) == (
        '{"x": null, "y": null, "z": 2}')
