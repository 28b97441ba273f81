"""JSON-safe values: the one rule, shared by the campaign summaries, the REST pages and the
``gsc simulate`` summary. A leaf module (numpy and pandas only), light enough for any layer.

The rule (``jsonable``):

- mappings -> ``dict`` with ``str`` keys; lists, tuples and numpy arrays (any shape) -> lists;
- numpy/pandas scalars -> plain ``bool`` / ``int`` / ``float``; ``str`` unchanged;
- *missing* -> ``None``: ``None``, NaN and +-inf (of any float type), ``pd.NA``, ``pd.NaT``,
  ``numpy.datetime64("NaT")`` and anything else ``pd.isna`` calls missing;
- any other object -> ``str(value)`` (e.g. a ``pd.Timestamp``).

So ``json.dumps(jsonable(x), allow_nan=False)`` never fails on a value of ``x``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["jsonable"]


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON types, missing values (NaN, +-inf, NA, NaT, None) as ``None``."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [jsonable(v) for v in value]
    if value is None or value is pd.NA or value is pd.NaT:
        return None
    if isinstance(value, np.datetime64 | np.timedelta64) and np.isnat(value):
        return None  # before the integers: numpy's timedelta64 is an integer type
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, str):
        return value
    try:
        if pd.isna(value):
            return None
    except (TypeError, ValueError):
        pass
    return str(value)
