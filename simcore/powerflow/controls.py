"""Voltage control by generators: which bus each unit regulates, reactive limits, sharing.

Every in-service generator at a PV or slack bus regulates one bus (its own, or a remote one:
``Generator.reg_bus``) at the ``v_set`` of the last unit that regulates it. The units that
regulate one bus share the reactive power it needs in proportion to ``rmpct``; the power
flow sees each plant's free reactive power ``F_b`` (its generators' Q less the fixed part) and,
per regulated bus with several plants, the sharing equations ``F_b - (w_b / w_0) F_0 = 0``
(``w_b``: the plant's free ``rmpct``). A unit at a limit (``limit = +1`` at ``q_max``,
``-1`` at ``q_min``) injects that Q; once every unit of a regulated bus is at a limit, the
bus's voltage is free. Units at a slack bus regulate the slack and are never limited;
generators at PQ buses are fixed injections ``p + jq``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simcore.case import Case

Q_EPS = 1e-8  # pu: a unit counts as over its limit beyond this
V_EPS = 1e-8  # pu: a regulated voltage counts as off its set-point beyond this


@dataclass(frozen=True)
class Units:
    """Per generator (case order): bus positions and data, pu system base."""

    bus: np.ndarray  # (n_gen,) int
    reg: np.ndarray  # (n_gen,) int regulated bus position; -1: fixed injection (PQ bus)
    at_slack: np.ndarray  # (n_gen,) bool
    p: np.ndarray
    q: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    rmpct: np.ndarray
    mbase: np.ndarray
    v_set: np.ndarray  # (n_bus,) set-point of each regulated bus, NaN elsewhere

    @classmethod
    def of(cls, case: Case) -> Units:
        arrays = case.arrays
        bus = arrays.gen_pos
        kind = arrays.bus_kind[bus]
        at_slack = kind == "slack"
        reg = np.where(at_slack, bus, np.where(kind == "pq", -1, arrays.gen_reg_pos))
        # the last unit of a regulated bus sets its voltage (as importers note)
        v_set = np.full(case.n_bus, np.nan)
        regulating = np.nonzero(reg >= 0)[0]
        last = regulating[::-1][np.unique(reg[regulating][::-1], return_index=True)[1]]
        v_set[reg[last]] = arrays.gen[last, 6]
        p, q, q_min, q_max, rmpct, mbase = (arrays.gen[:, k].copy() for k in range(6))
        return cls(bus, reg, at_slack, p, q, q_min, q_max, rmpct, mbase, v_set=v_set)

    @property
    def n(self) -> int:
        return self.bus.size


@dataclass(frozen=True)
class Structure:
    """Equations and unknowns of the Newton iteration for one state of the limits.

    Equations: P at ``p_rows``, Q at ``q_rows``, then the sharing rows ``F_b - ratio F_0``
    (``share_bus``, ``share_ref``, ``share_ratio``); unknowns: angles at ``theta_cols``,
    magnitudes at ``v_cols`` (bus positions)."""

    p_rows: np.ndarray
    q_rows: np.ndarray
    theta_cols: np.ndarray
    v_cols: np.ndarray
    share_bus: np.ndarray
    share_ref: np.ndarray
    share_ratio: np.ndarray
    free: np.ndarray  # (n_gen,) bool: units whose Q the network sets
    w_bus: np.ndarray  # (n_bus,) free rmpct per plant
    q_fixed: np.ndarray  # (n_bus,) generator Q that is fixed (PQ-bus units, units at limits)
    held: np.ndarray  # (n_bus,) bool: voltage held at v_set

    @property
    def n_unknowns(self) -> int:
        return self.theta_cols.size + self.v_cols.size


def structure(kinds: np.ndarray, units: Units, limit: np.ndarray) -> Structure:
    """The equations for the limit state ``limit`` ``(n_gen,)`` (0 free, +-1 at a limit)."""
    n = kinds.size
    slack = kinds == "slack"
    free = (units.reg >= 0) & (limit == 0)
    w_bus = np.zeros(n)
    np.add.at(w_bus, units.bus[free], units.rmpct[free])
    q_gen = np.where(units.reg < 0, units.q,
                     np.where(limit > 0, units.q_max, np.where(limit < 0, units.q_min, 0.0)))
    q_fixed = np.zeros(n)
    np.add.at(q_fixed, units.bus, np.where(free, 0.0, q_gen))
    plant = np.zeros(n, dtype=bool)
    plant[units.bus[free]] = True
    plant |= slack
    held = np.zeros(n, dtype=bool)
    held[units.reg[free]] = True
    held |= slack
    plant_reg = np.full(n, -1)
    plant_reg[units.bus[free]] = units.reg[free]
    plant_reg[slack] = np.nonzero(slack)[0]
    # plants grouped by regulated bus: each plant after the first of its group shares
    plants = np.nonzero(plant)[0]
    order = plants[np.lexsort((plants, plant_reg[plants]))]
    group = plant_reg[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = group[1:] != group[:-1]
    ref_of = order[np.maximum.accumulate(np.where(first, np.arange(order.size), 0))]
    share_bus, share_ref = order[~first], ref_of[~first]
    w_ref = w_bus[share_ref]
    share_ratio = np.divide(w_bus[share_bus], w_ref, out=np.zeros(share_bus.size),
                            where=w_ref > 0)
    return Structure(
        p_rows=np.nonzero(~slack)[0], q_rows=np.nonzero(~plant)[0],
        theta_cols=np.nonzero(~slack)[0], v_cols=np.nonzero(~held)[0],
        share_bus=share_bus, share_ref=share_ref, share_ratio=share_ratio,
        free=free, w_bus=w_bus, q_fixed=q_fixed, held=held)


def unit_q(units: Units, st: Structure, free_q: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """Reactive output of each unit ``(n_gen,)``: free units share their plant's free Q
    ``free_q (n_bus,)`` by ``rmpct``; the others as fixed."""
    w = st.w_bus[units.bus]
    share = np.divide(units.rmpct, w, out=np.zeros_like(w), where=w > 0)
    fixed = np.where(units.reg < 0, units.q,
                     np.where(limit > 0, units.q_max, np.where(limit < 0, units.q_min, 0.0)))
    return np.where(st.free, free_q[units.bus] * share, fixed)


def switch_limits(units: Units, st: Structure, limit: np.ndarray, free_q: np.ndarray,
                  v: np.ndarray, release: bool) -> np.ndarray:
    """The next limit state: free units beyond a limit are held at it; with ``release``, a
    held unit is freed where it would come back inside its range (its share of its regulated
    bus's reactive power, or, if no unit holds that bus, the voltage on the side that a unit
    moving off the limit corrects)."""
    new = limit.copy()
    q = unit_q(units, st, free_q, limit)
    can = st.free & ~units.at_slack
    new[can & (q > units.q_max + Q_EPS)] = 1
    new[can & (q < units.q_min - Q_EPS)] = -1
    if not release:
        return new
    n = v.size
    free = st.free
    w_reg = np.zeros(n)  # free rmpct per regulated bus
    np.add.at(w_reg, units.reg[free], units.rmpct[free])
    t_reg = np.zeros(n)  # free Q per regulated bus
    np.add.at(t_reg, units.reg[free], q[free])
    ranged = units.q_max - units.q_min > Q_EPS  # a unit without a range stays where it is
    for k in np.nonzero((limit != 0) & (units.reg >= 0) & ranged)[0]:
        r = units.reg[k]
        if w_reg[r] > 0:
            share = units.rmpct[k] / (w_reg[r] + units.rmpct[k]) * (t_reg[r] + q[k])
            back = share < units.q_max[k] - Q_EPS if limit[k] > 0 else \
                share > units.q_min[k] + Q_EPS
        else:
            back = v[r] > units.v_set[r] + V_EPS if limit[k] > 0 else \
                v[r] < units.v_set[r] - V_EPS
        if back:
            new[k] = 0
    return new
