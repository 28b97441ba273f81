"""Typed, validated steady-state case data (buses, loads, shunts, generators, branches).

All powers and impedances are pu on the case's system base ``base_mva``; angles in degrees;
bus numbers are the user's own and are kept in every output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from operator import attrgetter
from typing import Any, Literal

import numpy as np

from simcore.dynamic_records import DynamicRecords

BusKind = Literal["slack", "pv", "pq"]


class CaseError(ValueError):
    """Invalid case data; the message names the element and the field."""


@dataclass(frozen=True)
class Bus:
    number: int
    kind: BusKind = "pq"
    base_kv: float = 1.0
    vm: float = 1.0
    va_deg: float = 0.0
    name: str = ""
    area: int = 0  # the control area number of the case file (0: none given)


@dataclass(frozen=True)
class Load:
    """Load demand, pu system base, drawn from the bus (positive = consumed).

    ``p, q`` are the constant-power part; ``p_i, q_i`` the constant-current part and
    ``p_z, q_z`` the constant-impedance part, each given as its power at 1 pu voltage, so the
    power-flow demand is ``p + p_i v + p_z v**2`` (same for ``q``). Only the PSS/E importer sets
    the current and impedance parts (RAW ``IP, IQ, YP, -YQ``).
    """

    bus: int
    p: float
    q: float
    p_i: float = 0.0
    q_i: float = 0.0
    p_z: float = 0.0
    q_z: float = 0.0

    def demand(self, v: float) -> complex:
        """Demand ``P + jQ`` (pu system base) at voltage magnitude ``v`` (pu)."""
        return complex(self.p + self.p_i * v + self.p_z * v * v,
                       self.q + self.q_i * v + self.q_z * v * v)


@dataclass(frozen=True)
class Shunt:
    bus: int
    g: float
    b: float


@dataclass(frozen=True)
class Generator:
    """Generator: ``p``, ``q``, limits pu system base; ``mbase`` MVA; ``v_set`` pu.

    ``q`` is the scheduled reactive output: it counts only at a PQ bus (at PV and slack buses
    the power flow sets it). ``machine_id`` is the PSS/E machine ID (``""`` where the format has
    none; DYR records refer to a machine by bus and ID). ``r_source, x_source`` are the PSS/E
    ``ZSORCE`` (pu on ``mbase``; 0 = not given).

    Voltage control: the machine holds bus ``reg_bus`` at ``v_set`` (0 = its own bus; another
    bus = remote regulation, PSS/E ``IREG``). All machines that regulate one bus, at one or
    several plants, share the reactive power needed in proportion to ``rmpct`` (PSS/E
    ``RMPCT``, percent, > 0), each within its own ``[q_min, q_max]``.
    """

    bus: int
    p: float
    v_set: float
    mbase: float
    q_min: float = -99.0
    q_max: float = 99.0
    name: str = ""
    q: float = 0.0
    machine_id: str = ""
    r_source: float = 0.0
    x_source: float = 0.0
    reg_bus: int = 0
    rmpct: float = 100.0


@dataclass(frozen=True)
class Branch:
    """Pi-section line or transformer; ``ratio`` (0 means 1) and ``shift_deg`` at the from side.

    ``r = x = 0`` is a zero-impedance branch (a jumper): the power flow merges its two buses
    (:mod:`simcore.powerflow.merge`), the network model uses ``x = ZERO_IMPEDANCE_X``
    (:mod:`simcore.network`).
    """

    from_bus: int
    to_bus: int
    r: float
    x: float
    b: float = 0.0
    ratio: float = 0.0
    shift_deg: float = 0.0
    in_service: bool = True
    name: str = ""

    @property
    def tap(self) -> float:
        return self.ratio if self.ratio != 0.0 else 1.0


@dataclass(frozen=True)
class Case:
    name: str
    base_mva: float
    f_hz: float
    buses: tuple[Bus, ...]
    loads: tuple[Load, ...] = ()
    shunts: tuple[Shunt, ...] = ()
    generators: tuple[Generator, ...] = ()
    branches: tuple[Branch, ...] = ()
    notes: tuple[str, ...] = field(default=(), compare=False)
    """What an importer skipped, converted or assumed (one sentence each, file and line)."""
    dynamics: DynamicRecords[Any] | None = field(default=None, compare=False, repr=False)
    """Dynamic data records (e.g. of a PSS/E DYR file, ``load_case(path, dyr=...)``), else None."""
    _index: dict[int, int] = field(default_factory=dict, compare=False, repr=False)
    _columns: dict[str, np.ndarray] = field(default_factory=dict, init=False, compare=False,
                                            repr=False)
    """Every numeric field (float) and bus reference (int64) as an array, ``"group.field"``:
    made by the validation, read by :attr:`arrays`."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_columns", _check_numbers(self))
        self._validate()
        object.__setattr__(self, "_index", {b.number: i for i, b in enumerate(self.buses)})

    @property
    def n_bus(self) -> int:
        return len(self.buses)

    @property
    def bus_numbers(self) -> list[int]:
        return [b.number for b in self.buses]

    def bus_index(self, number: int) -> int:
        """Position of bus ``number`` in the bus arrays."""
        try:
            return self._index[number]
        except KeyError:
            raise CaseError(f"bus {number}: not in case {self.name!r}") from None

    @cached_property
    def arrays(self) -> CaseArrays:
        """The case's elements as read-only numpy arrays, made at first use and kept (a
        ``Case`` is frozen: :func:`dataclasses.replace` makes a new one, with its own)."""
        return CaseArrays.of(self)

    def lossless(self) -> Case:
        """The same case with every branch resistance and shunt conductance set to zero."""
        return replace(
            self,
            name=f"{self.name}-lossless",
            branches=tuple(replace(br, r=0.0) for br in self.branches),
            shunts=tuple(replace(sh, g=0.0) for sh in self.shunts),
        )

    def without_branch(self, position: int) -> Case:
        """The same case with branch ``position`` (0-based) out of service."""
        branches = list(self.branches)
        branches[position] = replace(branches[position], in_service=False)
        return replace(self, branches=tuple(branches))

    def _validate(self) -> None:
        if not self.base_mva > 0:
            raise CaseError(f"case {self.name!r}: base_mva must be > 0, got {self.base_mva}")
        if not self.f_hz > 0:
            raise CaseError(f"case {self.name!r}: f_hz must be > 0, got {self.f_hz}")
        numbers = [b.number for b in self.buses]
        if len(set(numbers)) != len(numbers):
            dup = sorted({n for n in numbers if numbers.count(n) > 1})
            raise CaseError(f"case {self.name!r}: duplicate bus numbers {dup}")
        known = set(numbers)
        for i, bus in enumerate(self.buses):
            if bus.kind not in ("slack", "pv", "pq"):
                raise CaseError(
                    f"buses[{i}] (bus {bus.number}): kind {bus.kind!r} is not slack/pv/pq"
                )
            if not bus.base_kv > 0:
                raise CaseError(f"buses[{i}] (bus {bus.number}): base_kv must be > 0")
            if not bus.vm > 0:
                raise CaseError(f"buses[{i}] (bus {bus.number}): vm must be > 0")
            if isinstance(bus.area, bool) or not isinstance(bus.area, int) or bus.area < 0:
                raise CaseError(f"buses[{i}] (bus {bus.number}): area must be an integer >= 0, "
                                f"got {bus.area!r}")
        if sum(b.kind == "slack" for b in self.buses) < 1:
            raise CaseError(f"case {self.name!r}: needs at least one slack bus")
        for group, items in (
            ("loads", self.loads),
            ("shunts", self.shunts),
            ("generators", self.generators),
        ):
            for i, item in enumerate(items):
                if item.bus not in known:
                    raise CaseError(f"{group}[{i}].bus: bus {item.bus} is not in the case")
        regulated: dict[int, tuple[int, int]] = {}  # plant bus -> (first machine, reg bus)
        for i, gen in enumerate(self.generators):
            if not gen.mbase > 0:
                raise CaseError(f"generators[{i}].mbase: must be > 0, got {gen.mbase}")
            if not gen.v_set > 0:
                raise CaseError(f"generators[{i}].v_set: must be > 0, got {gen.v_set}")
            if not gen.rmpct > 0:
                raise CaseError(f"generators[{i}].rmpct: must be > 0 (percent), got "
                                f"{gen.rmpct}")
            if gen.q_min > gen.q_max:
                raise CaseError(f"generators[{i}].q_min: {gen.q_min} is above q_max "
                                f"{gen.q_max}")
            if gen.reg_bus != 0 and gen.reg_bus not in known:
                raise CaseError(f"generators[{i}].reg_bus: bus {gen.reg_bus} is not in the case")
            target = gen.reg_bus or gen.bus
            first = regulated.setdefault(gen.bus, (i, target))
            if first[1] != target:
                raise CaseError(f"generators[{i}].reg_bus: regulates bus {target}, but "
                                f"generators[{first[0]}] at the same bus {gen.bus} regulates "
                                f"bus {first[1]} (one plant, one regulated bus)")
        gen_buses = {g.bus for g in self.generators}
        for bus in self.buses:
            if bus.kind in ("slack", "pv") and bus.number not in gen_buses:
                raise CaseError(f"bus {bus.number}: a {bus.kind} bus needs a generator")
        for i, br in enumerate(self.branches):
            for end in ("from_bus", "to_bus"):
                if getattr(br, end) not in known:
                    raise CaseError(
                        f"branches[{i}].{end}: bus {getattr(br, end)} is not in the case"
                    )
            if br.from_bus == br.to_bus:
                raise CaseError(f"branches[{i}]: from_bus and to_bus are both {br.from_bus}")
            if br.ratio < 0:
                raise CaseError(f"branches[{i}].ratio: must be >= 0, got {br.ratio}")
            if br.r == 0.0 and br.x == 0.0 and (br.tap != 1.0 or br.shift_deg != 0.0):
                raise CaseError(f"branches[{i}].ratio: a zero-impedance branch (r = x = 0) "
                                f"joins two buses at one voltage; it cannot have ratio "
                                f"{br.ratio} or shift_deg {br.shift_deg}")


@dataclass(frozen=True)
class CaseArrays:
    """Per-element arrays of a :class:`Case`, in case order (read-only); bus references as
    bus positions (``*_pos``), pu system base, degrees as in the elements.

    ``bus_kind`` ``(n_bus,)`` str; ``branch`` ``(n_branch, 5)`` columns ``r, x, b, tap,
    shift_deg`` (``tap``: :attr:`Branch.tap`, 1 where the ratio is 0); ``load`` ``(n_load, 6)``
    columns ``p, q, p_i, q_i, p_z, q_z``; ``gen`` ``(n_gen, 7)`` columns ``p, q, q_min, q_max,
    rmpct, mbase, v_set``; ``gen_reg_pos``: the bus each generator regulates (its own bus where
    ``reg_bus`` is 0)."""

    bus_kind: np.ndarray
    bus_vm: np.ndarray
    bus_va_deg: np.ndarray
    from_pos: np.ndarray
    to_pos: np.ndarray
    branch: np.ndarray
    in_service: np.ndarray
    shunt_pos: np.ndarray
    shunt_y: np.ndarray  # (n_shunt,) complex g + jb
    load_pos: np.ndarray
    load: np.ndarray
    gen_pos: np.ndarray
    gen_reg_pos: np.ndarray
    gen: np.ndarray

    @classmethod
    def of(cls, case: Case) -> CaseArrays:
        col = getattr(case, "_columns", None) or _check_numbers(case)  # (unpickled old case)
        numbers = col["buses.number"]
        order = np.argsort(numbers, kind="stable")
        sorted_numbers = numbers[order]

        def pos(refs: np.ndarray) -> np.ndarray:  # every reference is checked by Case
            return order[np.searchsorted(sorted_numbers, refs)]

        def table(group: str, names: tuple[str, ...]) -> np.ndarray:
            return np.stack([col[f"{group}.{name}"] for name in names], axis=1) \
                if names else np.empty((len(getattr(case, group)), 0))

        tap = col["branches.ratio"]
        branch = np.stack([col["branches.r"], col["branches.x"], col["branches.b"],
                           np.where(tap != 0.0, tap, 1.0), col["branches.shift_deg"]], axis=1)
        shunt_y = np.empty(len(case.shunts), dtype=complex)
        shunt_y.real, shunt_y.imag = col["shunts.g"], col["shunts.b"]
        gen_bus, reg_bus = col["generators.bus"], col["generators.reg_bus"]
        arrays = cls(
            bus_kind=np.array([b.kind for b in case.buses], dtype="<U5"),
            bus_vm=col["buses.vm"], bus_va_deg=col["buses.va_deg"],
            from_pos=pos(col["branches.from_bus"]), to_pos=pos(col["branches.to_bus"]),
            branch=branch,
            in_service=np.array([br.in_service for br in case.branches], dtype=bool),
            shunt_pos=pos(col["shunts.bus"]), shunt_y=shunt_y,
            load_pos=pos(col["loads.bus"]),
            load=table("loads", ("p", "q", "p_i", "q_i", "p_z", "q_z")),
            gen_pos=pos(gen_bus), gen_reg_pos=pos(np.where(reg_bus != 0, reg_bus, gen_bus)),
            gen=table("generators", ("p", "q", "q_min", "q_max", "rmpct", "mbase", "v_set")))
        for value in vars(arrays).values():
            value.setflags(write=False)
        return arrays


_NUMERIC = {
    "buses": ("base_kv", "vm", "va_deg"),
    "loads": ("p", "q", "p_i", "q_i", "p_z", "q_z"),
    "shunts": ("g", "b"),
    "generators": ("p", "v_set", "mbase", "q_min", "q_max", "q", "r_source", "x_source",
                   "rmpct"),
    "branches": ("r", "x", "b", "ratio", "shift_deg"),
}


_REFS = {"buses": ("number",), "loads": ("bus",), "shunts": ("bus",),
         "generators": ("bus", "reg_bus"), "branches": ("from_bus", "to_bus")}


def _check_numbers(case: Case) -> dict[str, np.ndarray]:
    """Every numeric field is a finite real number; bus references are integers. Returns
    every such field as an array (``"group.field"``; float, int64 for bus references)."""
    for name in ("base_mva", "f_hz"):
        if not _finite(getattr(case, name)):
            raise CaseError(f"case {case.name!r}: {name} must be a finite number, "
                            f"got {getattr(case, name)!r}")
    columns: dict[str, np.ndarray] = {}
    for group, fields in _NUMERIC.items():
        items = getattr(case, group)
        group_columns = _group_columns(items, fields, _REFS[group])
        if group_columns is None:  # something is off: find it item by item, as written
            _check_items(group, items, fields)
            group_columns = {fld: np.array([float(getattr(it, fld)) for it in items])
                             for fld in fields}
            for fld in _REFS[group]:
                try:
                    group_columns[fld] = np.array([int(getattr(it, fld, 0)) for it in items],
                                                  dtype=np.int64)
                except OverflowError:
                    raise CaseError(f"{group}.{fld}: bus numbers must be below 2**63") from None
        columns.update({f"{group}.{fld}": arr for fld, arr in group_columns.items()})
    return columns


def _group_columns(items: tuple, fields: tuple[str, ...], refs: tuple[str, ...]
                   ) -> dict[str, np.ndarray] | None:
    """The columns of one group when every value is a plain finite ``int``/``float`` and every
    reference a plain ``int``, else None (fast path: one pass per field)."""
    out: dict[str, np.ndarray] = {}
    try:
        for names, types, dtype in ((fields, {int, float}, float), (refs, {int}, np.int64)):
            for fld in names:
                values = list(map(attrgetter(fld), items))
                if not set(map(type, values)) <= types:
                    return None
                arr = np.array(values, dtype=dtype)
                if not np.all(np.isfinite(arr)):
                    return None
                out[fld] = arr
    except (AttributeError, OverflowError):
        return None
    return out


def _check_items(group: str, items: tuple, fields: tuple[str, ...]) -> None:
    """Raise for the first item and field of ``group`` that is not a finite number (or an
    integer bus number)."""
    for i, item in enumerate(items):
        for fld in fields:
            if not _finite(getattr(item, fld)):
                raise CaseError(f"{group}[{i}].{fld}: must be a finite number, "
                                f"got {getattr(item, fld)!r}")
        for fld in ("number", "bus", "from_bus", "to_bus", "reg_bus"):
            value = getattr(item, fld, 0)
            if isinstance(value, bool) or not isinstance(value, int):
                raise CaseError(f"{group}[{i}].{fld}: must be an integer bus number, "
                                f"got {value!r}")


def _finite(value: object) -> bool:
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value))
