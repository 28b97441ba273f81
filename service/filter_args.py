"""The converters' LC filter on the command line (``gsc simulate``, ``gsc study run``):
``--filter paper|per-unit``, ``--filter-x-pu``, ``--filter-b-pu`` (simcore.build.FilterSpec)."""

from __future__ import annotations

import argparse
import math

from service.errors import CLIError
from simcore.build import FilterSpec

FILTER_CHOICES = ("paper", "per-unit")
_PER_UNIT = FilterSpec(per_unit=True)


def non_negative_number(text: str) -> float:
    """argparse type: a finite float >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def add_filter_arguments(group: argparse._ArgumentGroup, default: str) -> None:
    """``--filter`` (default ``default``), ``--filter-x-pu``, ``--filter-b-pu``."""
    group.add_argument(
        "--filter", choices=FILTER_CHOICES, default=None,
        help="LC filter of every converter: paper (0.2 mH, 0.265 uF, converted with the "
        "bus's kV and the unit's rating: the paper's WSCC set-up) or per-unit (x_f, b_f in pu "
        "of each converter's rating, sized to the unit wherever it connects; default "
        f"{_PER_UNIT.x_pu:g} and {_PER_UNIT.b_pu:g}, the paper's filter on WSCC's 128 MVA, "
        f"13.8 kV converter); default {default}")
    group.add_argument("--filter-x-pu", type=non_negative_number, default=None, metavar="X",
                       help="series reactance of the per-unit filter, pu of the converter's "
                       "rating (implies --filter per-unit)")
    group.add_argument("--filter-b-pu", type=non_negative_number, default=None, metavar="B",
                       help="shunt susceptance of the per-unit filter, pu of the converter's "
                       "rating (implies --filter per-unit)")


def filter_spec(args: argparse.Namespace, default: str) -> FilterSpec:
    """The :class:`FilterSpec` of parsed ``--filter*`` options; raises :class:`CLIError`."""
    choice = getattr(args, "filter", None)
    x, b = getattr(args, "filter_x_pu", None), getattr(args, "filter_b_pu", None)
    given = "--filter-x-pu" if x is not None else "--filter-b-pu" if b is not None else None
    if choice == "paper" and given:
        raise CLIError(given, "sets the per-unit filter, which --filter paper turns off")
    if (choice or ("per-unit" if given else default)) == "paper":
        return FilterSpec()
    if x is not None and x == 0:
        raise CLIError("--filter-x-pu", "must be > 0 (x_f = 0 would fix the bus voltage, "
                       "which a phasor model cannot represent)")
    return FilterSpec(per_unit=True, x_pu=_PER_UNIT.x_pu if x is None else x,
                      b_pu=_PER_UNIT.b_pu if b is None else b)
