"""Contingencies: changes applied to a dynamic system at a given time.

Each event mutates the system's parameters at ``time`` (s); the integrator then re-solves the
algebraic variables (and the state components that a singular ``M`` makes algebraic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.system import DynamicSystem


class EventError(ValueError):
    """Invalid event; the message names the field."""


@dataclass(frozen=True)
class LoadStep:
    """Sustained constant-power step ``sign * (p + jq)`` (pu system base) at bus ``bus``.

    ``p``, ``q`` and ``sign`` are scalars or one value per realisation ``(B,)`` (the paper draws
    the sign at random and keeps the size)."""

    time: float
    bus: int
    p: float | np.ndarray
    q: float | np.ndarray
    sign: float | np.ndarray = 1.0

    def apply(self, system: DynamicSystem) -> None:
        k = system.case.bus_index(self.bus)
        parts = {}
        for name in ("p", "q", "sign"):
            value = np.asarray(getattr(self, name), dtype=float)
            try:
                parts[name] = np.broadcast_to(value, (system.B,))
            except ValueError:
                raise EventError(f"{name}: shape {value.shape} is neither scalar nor "
                                 f"(B,) = ({system.B},)") from None
            if not np.all(np.isfinite(parts[name])):
                raise EventError(f"{name}: must be finite")
        step = parts["sign"] * (parts["p"] + 1j * parts["q"])
        system.model("zip_load").add_extra(k, step)


@dataclass(frozen=True)
class BranchOutage:
    """Line or transformer ``branch`` (0-based position in ``case.branches``) opens."""

    time: float
    branch: int

    def apply(self, system: DynamicSystem) -> None:
        n = len(system.case.branches)
        if not 0 <= self.branch < n:
            raise EventError(f"branch: {self.branch} is not a branch position (0..{n - 1})")
        status = system.branch_status.copy()
        status[self.branch] = False
        system.set_branch_status(status)


@dataclass(frozen=True)
class DeviceTrip:
    """Converter number ``device`` (0-based, in model order) disconnects: its injection and
    its power mismatch drop to zero; it leaves the criteria and the metrics."""

    time: float
    device: int
    model: str = "gsc"

    def apply(self, system: DynamicSystem) -> None:
        model = system.model(self.model)
        if not 0 <= self.device < model.n:
            raise EventError(f"device: {self.device} is not a {self.model} position "
                             f"(0..{model.n - 1})")
        model.status[:, self.device] = 0.0


Event = LoadStep | BranchOutage | DeviceTrip


def validate_events(events: list[Event], t_end: float) -> list[Event]:
    for i, ev in enumerate(events):
        if not 0.0 < ev.time < t_end:
            raise EventError(f"events[{i}].time: {ev.time} s must lie in (0, t_end={t_end})")
    return sorted(events, key=lambda e: e.time)
