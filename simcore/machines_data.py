"""Typed dynamic data of synchronous machines and their controls (docs/models.md).

One record per device, keyed by the generator's bus number (and ``gen_index``, 1-based, where a
bus has several generators). Parameters are pu on the machine base ``s_n_mva`` (voltages on the
bus base), times in s. The built-in ``wscc9`` data live in ``simcore/cases/dynamics/wscc9.json``;
imported DYR records (GENCLS, GENROU, ESDC1A/IEEEX1, TGOV1, IEEEST) fill the same types.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any, Literal

MachineKind = Literal["classical", "two-axis", "sixth"]
MACHINE_KINDS: tuple[str, ...] = ("classical", "two-axis", "sixth")


class DynamicDataError(ValueError):
    """Invalid dynamic data; the message names the record and the field."""


@dataclass(frozen=True)
class MachineData:
    """Synchronous machine (pu on ``s_n_mva``): the fields each model order uses.

    ``x1d, x1q`` are the transient reactances ``x'd, x'q``; ``x2d, x2q`` the subtransient
    ``x''d, x''q``; ``t1d0, t1q0, t2d0, t2q0`` the open-circuit time constants ``T'do, T'qo,
    T''do, T''qo``. ``sat_a, sat_b``: optional d-axis saturation ``S(e'q) = sat_a exp(sat_b
    e'q)`` (``sat_a = 0``: none). ``kind`` is the model the record asks for (used by
    ``from-data``)."""

    bus: int
    s_n_mva: float
    H: float
    D: float = 0.0
    ra: float = 0.0
    xl: float = 0.0
    xd: float = 1.0
    xq: float = 1.0
    x1d: float = 0.3
    x1q: float = 0.3
    x2d: float = 0.2
    x2q: float = 0.2
    t1d0: float = 5.0
    t1q0: float = 0.5
    t2d0: float = 0.03
    t2q0: float = 0.05
    sat_a: float = 0.0
    sat_b: float = 0.0
    kind: MachineKind = "two-axis"
    gen_index: int = 1

    def check(self, kind: str, where: str) -> None:
        """Validate the fields ``kind`` uses; errors name ``where`` and the field."""
        _finite(self, where)
        _require(where, "s_n_mva", self.s_n_mva > 0, "must be > 0")
        _require(where, "H", self.H > 0, "must be > 0 (s)")
        _require(where, "ra", self.ra >= 0, "must be >= 0")
        _require(where, "x1d", self.x1d > 0, "must be > 0")
        if kind == "classical":
            return
        _require(where, "x1q", self.x1q > 0, "must be > 0")
        _require(where, "xd", self.xd >= self.x1d, "must be >= x1d (x'd)")
        _require(where, "xq", self.xq >= self.x1q, "must be >= x1q (x'q)")
        _require(where, "t1d0", self.t1d0 > 0, "must be > 0 (s)")
        _require(where, "t1q0", self.t1q0 >= 0, "must be >= 0 (s)")
        if kind == "sixth":
            _require(where, "x2d", 0 < self.x2d <= self.x1d, "must lie in (0, x1d]")
            _require(where, "x2q", 0 < self.x2q <= self.x1q, "must lie in (0, x1q]")
            _require(where, "t2d0", self.t2d0 > 0, "must be > 0 (s)")
            _require(where, "t2q0", self.t2q0 > 0, "must be > 0 (s)")
            _require(where, "t1q0", self.t1q0 > 0, "must be > 0 (s) for the sixth order")


@dataclass(frozen=True)
class ExciterDC1Data:
    """IEEE DC1 simplified (PSAT AVR type II, Sauer-Pai form), pu on the machine base."""

    bus: int
    Ka: float = 20.0
    Ta: float = 0.2
    Kf: float = 0.063
    Tf: float = 0.35
    Ke: float = 1.0
    Te: float = 0.314
    Tr: float = 0.0
    vr_min: float = -5.0
    vr_max: float = 5.0
    Ae: float = 0.0039
    Be: float = 1.555
    gen_index: int = 1

    def check(self, where: str) -> None:
        _finite(self, where, allow_inf=("vr_min", "vr_max"))
        _require(where, "Ta", self.Ta > 0, "must be > 0 (s)")
        _require(where, "Tf", self.Tf > 0, "must be > 0 (s)")
        _require(where, "Te", self.Te > 0, "must be > 0 (s)")
        _require(where, "Tr", self.Tr >= 0, "must be >= 0 (s)")
        _require(where, "vr_max", self.vr_max > self.vr_min, "must be > vr_min")
        _require(where, "Ae", self.Ae >= 0, "must be >= 0")


@dataclass(frozen=True)
class GovernorTG1Data:
    """Turbine governor PSAT type 1; ``R`` pu speed per pu power, limits pu machine base."""

    bus: int
    R: float = 0.05
    Ts: float = 0.1
    Tc: float = 0.45
    T3: float = 0.0
    T4: float = 12.0
    T5: float = 50.0
    t_min: float = 0.0
    t_max: float = 1.5
    gen_index: int = 1

    def check(self, where: str) -> None:
        _finite(self, where, allow_inf=("t_min", "t_max"))
        _require(where, "R", self.R > 0, "must be > 0")
        _require(where, "Ts", self.Ts >= 0, "must be >= 0 (s)")
        _require(where, "Tc", self.Tc > 0, "must be > 0 (s)")
        _require(where, "T3", self.T3 >= 0, "must be >= 0 (s)")
        _require(where, "T4", self.T4 >= 0, "must be >= 0 (s)")
        _require(where, "T5", self.T5 > 0, "must be > 0 (s)")
        _require(where, "t_max", self.t_max > self.t_min, "must be > t_min")


@dataclass(frozen=True)
class PSS2Data:
    """PSS PSAT type 2: washout ``Kw s Tw / (1 + s Tw)`` and two lead-lags, input omega."""

    bus: int
    Kw: float = 5.0
    Tw: float = 10.0
    T1: float = 0.5
    T2: float = 0.02
    T3: float = 0.5
    T4: float = 0.02
    vs_min: float = -0.1
    vs_max: float = 0.1
    gen_index: int = 1

    def check(self, where: str) -> None:
        _finite(self, where, allow_inf=("vs_min", "vs_max"))
        for name in ("Tw", "T2", "T4"):
            _require(where, name, getattr(self, name) > 0, "must be > 0 (s)")
        for name in ("T1", "T3"):
            _require(where, name, getattr(self, name) >= 0, "must be >= 0 (s)")
        _require(where, "vs_max", self.vs_max > self.vs_min, "must be > vs_min")


@dataclass(frozen=True)
class DynamicData:
    """All dynamic records of a case; ``source`` names where they came from (for errors)."""

    machines: tuple[MachineData, ...] = ()
    exciters: tuple[ExciterDC1Data, ...] = ()
    governors: tuple[GovernorTG1Data, ...] = ()
    pss: tuple[PSS2Data, ...] = ()
    source: str = "dynamic data"
    notes: tuple[str, ...] = ()  # how imported records were mapped (one sentence each)

    def find(self, group: str, bus: int, gen_index: int = 1):
        """The record of ``group`` for generator ``(bus, gen_index)``, or ``None``."""
        for rec in getattr(self, group):
            if rec.bus == bus and rec.gen_index == gen_index:
                return rec
        return None


_GROUPS = {"machines": MachineData, "exciters": ExciterDC1Data, "governors": GovernorTG1Data,
           "pss": PSS2Data}


def dynamic_data_from_dict(data: dict[str, Any], source: str) -> DynamicData:
    """Build :class:`DynamicData` from the JSON layout of ``simcore/cases/dynamics/*.json``."""
    if not isinstance(data, dict):
        raise DynamicDataError(f"{source}: expected a JSON object")
    unknown = sorted(set(data) - set(_GROUPS) - {"name", "description", "notes"})
    if unknown:
        raise DynamicDataError(f"{source}: unknown groups {unknown} (known: {sorted(_GROUPS)})")
    parts = {}
    for group, cls in _GROUPS.items():
        items = []
        known = {f.name for f in fields(cls)}
        for i, item in enumerate(data.get(group, [])):
            where = f"{source}: {group}[{i}]"
            if not isinstance(item, dict):
                raise DynamicDataError(f"{where}: expected an object")
            extra = sorted(set(item) - known)
            if extra:
                raise DynamicDataError(f"{where}: unknown fields {extra}")
            try:
                items.append(cls(**item))
            except TypeError as exc:
                raise DynamicDataError(f"{where}: {exc}") from None
        parts[group] = tuple(items)
    return DynamicData(**parts, source=source)


def builtin_dynamic_data(case_name: str) -> DynamicData | None:
    """The shipped dynamic data of built-in case ``case_name``, or ``None`` if there are none."""
    folder = resources.files("simcore.cases").joinpath("dynamics")
    target = folder.joinpath(f"{case_name}.json")
    if not target.is_file():
        return None
    return dynamic_data_from_dict(json.loads(target.read_text()),
                                  f"built-in dynamic data {case_name!r}")


def load_dynamic_data(path: str | Path) -> DynamicData:
    """Dynamic data from a JSON file in the layout of the built-in ones."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise DynamicDataError(f"{p}: line {exc.lineno}: invalid JSON ({exc.msg})") from None
    return dynamic_data_from_dict(data, str(p))


def _require(where: str, name: str, ok: bool, why: str) -> None:
    if not ok:
        raise DynamicDataError(f"{where}: {name} {why}")


def _finite(rec: Any, where: str, allow_inf: tuple[str, ...] = ()) -> None:
    for f in fields(rec):
        value = getattr(rec, f.name)
        if f.name in ("bus", "gen_index"):
            if isinstance(value, bool) or not isinstance(value, int):
                raise DynamicDataError(f"{where}: {f.name} must be an integer, got {value!r}")
            continue
        if f.name == "kind":
            if value not in MACHINE_KINDS:
                raise DynamicDataError(f"{where}: kind {value!r} is not one of {MACHINE_KINDS}")
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise DynamicDataError(f"{where}: {f.name} must be a number, got {value!r}")
        if math.isnan(value) or (math.isinf(value) and f.name not in allow_inf):
            raise DynamicDataError(f"{where}: {f.name} must be finite, got {value!r}")
