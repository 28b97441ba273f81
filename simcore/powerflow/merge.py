"""Zero-impedance branches (``r = x = 0``): their buses are merged before the power flow.

PSS/E treats a line below its threshold ``THRSHZ`` as a jumper and solves the network with
the buses it joins taken as one; the RAW reader turns such lines into ``r = x = 0`` branches
(:mod:`simcore.cases.psse_raw`). Each group of buses joined by in-service jumpers becomes one
bus (the group's slack bus if it has one, else a PV bus, else its first bus); loads, shunts,
generators and the other branches move to it, the jumpers' charging stays as a shunt, and a
branch with both ends in one group becomes the shunt it is at equal end voltages.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from simcore.case import Branch, Bus, Case, Shunt
from simcore.network import branch_admittances

_RANK = {"slack": 0, "pv": 1, "pq": 2}


@dataclass(frozen=True)
class MergedCase:
    """The reduced case and, per bus of the original case, its bus position in it."""

    case: Case
    position: np.ndarray  # (n_bus_original,) int


def jumper_mask(case: Case) -> np.ndarray:
    """``(n_branch,)`` bool: the in-service branches with ``r = x = 0``."""
    arrays = case.arrays
    return arrays.in_service & (arrays.branch[:, 0] == 0.0) & (arrays.branch[:, 1] == 0.0)


def merge_zero_impedance(case: Case) -> MergedCase | None:
    """``case`` with the buses of its jumpers merged, or None when it has none."""
    jumper = jumper_mask(case)
    if not np.any(jumper):
        return None
    jumpers = np.nonzero(jumper)[0].tolist()
    parent = list(range(case.n_bus))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for k in jumpers:
        a = root(case.bus_index(case.branches[k].from_bus))
        b = root(case.bus_index(case.branches[k].to_bus))
        if a != b:
            parent[max(a, b)] = min(a, b)
    groups: dict[int, list[int]] = {}
    for i in range(case.n_bus):
        groups.setdefault(root(i), []).append(i)
    keep: dict[int, int] = {}  # group root -> position of the bus that represents it
    for members in groups.values():
        best = min(members, key=lambda i: (_RANK[case.buses[i].kind], i))
        for i in members:
            keep[i] = best
    kept = sorted(set(keep.values()))
    new_pos = {old: new for new, old in enumerate(kept)}
    position = np.array([new_pos[keep[i]] for i in range(case.n_bus)], dtype=int)
    number = [case.buses[keep[i]].number for i in range(case.n_bus)]

    def to(bus: int) -> int:
        return number[case.bus_index(bus)]

    buses: list[Bus] = []
    for i in kept:
        members = groups[root(i)]
        kind = min((case.buses[m].kind for m in members), key=_RANK.__getitem__)
        buses.append(replace(case.buses[i], kind=kind))
    shunts = [replace(sh, bus=to(sh.bus)) for sh in case.shunts]
    branches: list[Branch] = []
    _, _, yff, yft, ytf, ytt = branch_admittances(case)
    for k, br in enumerate(case.branches):
        if not br.in_service:
            continue
        a, b = to(br.from_bus), to(br.to_bus)
        if a != b:
            branches.append(replace(br, from_bus=a, to_bus=b))
            continue
        # both ends in one group: equal voltages, the branch is a shunt (jumpers: charging)
        y = 1j * br.b if jumper[k] else yff[k] + yft[k] + ytf[k] + ytt[k]
        if y != 0:
            shunts.append(Shunt(a, float(y.real), float(y.imag)))
    gens = tuple(replace(g, bus=to(g.bus), reg_bus=to(g.reg_bus) if g.reg_bus else 0)
                 for g in case.generators)
    reduced = replace(
        case, buses=tuple(buses), loads=tuple(replace(ld, bus=to(ld.bus)) for ld in case.loads),
        shunts=tuple(shunts), generators=gens, branches=tuple(branches), dynamics=None)
    return MergedCase(reduced, position)
