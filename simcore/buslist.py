"""Bus numbers in error messages, sized for large grids.

A message that names a wrong bus lists the valid ones in full only when they are few
(:data:`SHOW_ALL`); otherwise it gives their count and range and the few nearest numbers, so
that a 10,000-bus case does not print 10,000 numbers in one line.
"""

from __future__ import annotations

from collections.abc import Iterable

SHOW_ALL = 12  # lists up to this long are printed in full
NEAREST = 5  # otherwise: this many nearest numbers


def bus_choices(buses: Iterable[int], near: int | None = None, what: str = "buses") -> str:
    """``"buses 1, 2, 3"`` for a short list; else ``"10000 buses, 1..10000; nearest to 0: 1,
    2, 3, 4, 5"`` (the nearest to ``near``, ties to the lower number; without ``near`` the
    first few). ``what`` names the list (``"generator buses"``). Duplicates count once."""
    numbers = sorted(set(int(b) for b in buses))
    if not numbers:
        return f"no {what}"
    if len(numbers) <= SHOW_ALL:
        return f"{what} {', '.join(map(str, numbers))}"
    head = f"{len(numbers)} {what}, {numbers[0]}..{numbers[-1]}"
    if near is None:
        return f"{head}; first: {', '.join(map(str, numbers[:NEAREST]))}"
    nearest = sorted(numbers, key=lambda b: (abs(b - near), b))[:NEAREST]
    return f"{head}; nearest to {near}: {', '.join(map(str, sorted(nearest)))}"
