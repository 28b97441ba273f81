"""Campaign specs: what a Monte Carlo campaign runs, validated (pydantic v2), YAML or JSON.

A spec is stored verbatim with every campaign; :func:`spec_hash` identifies it (sha256 of the
canonical JSON: defaults filled in, keys sorted). Every wrong field is rejected with a message
that names it (pydantic's ``loc``, or ``field: ...`` at the start of the message for the
checks that need the grid).

Two steps, apart: the schema (:class:`CampaignSpec`, :func:`parse_spec`) is pure and opens no
file; the check against the grid case (:func:`check_spec`, :mod:`campaigns.case_check`) loads
the case and runs once, when a campaign is submitted (:func:`load_spec` does both). ``grid.case``
names a built-in case, an uploaded case by its id (the store keeps the file and binds it,
:meth:`CampaignSpec.with_case_file`), or a local case file path.

Semantics worth knowing:

- ``gsc``: the base matrices come from ``preset`` (or, with ``base_from``, from the resolver the
  orchestrator passes to :func:`resolve_base`); explicit ``M``/``D``/``K``/``dual`` override them.
- ``parameters``: each entry samples one of the 12 entries of ``M``, ``D``, ``K``. Without
  ``devices`` one value per realisation applies to every converter (column ``"M22"``); with
  ``devices`` (terminal bus numbers) every listed device gets its own draw (columns
  ``"M22@bus3"``). A name may appear in several entries only with disjoint ``devices``.
- ``ties``: ``{follower: leader}`` by parameter name; the follower copies the leader's value on
  every device the leader covers (per device for per-device leaders).
- ``contingency``: ``load_step`` (bus number, ``p``/``q`` pu system base, ``sign`` random or
  fixed), ``branch_outage`` (0-based position in the case's branch list), ``device_trip``
  (terminal bus number of the converter, like ``parameters.devices``), ``generator_trip``
  (``bus`` and PSS/E machine ``id``, the ID optional where the bus has one generator),
  ``import_trip`` (an import of ``mw`` MW at ``bus``, a constant-power injection added to the
  case before the power flow, that disconnects), ``largest_infeed_trip`` (the ``n`` units with
  the largest power-flow output, imports left out).
- ``grid.replace``: which generators become GSC converters (``all``, the default;
  ``synchronous``: the units with a machine record; or a list of ``"BUS[:ID]"``); the others
  are synchronous machines (the data's models, the paper's controls) or, without a machine
  record, renewables per ``grid.renewables`` (``constant-power``). ``none`` is refused: a
  campaign samples converter parameters.
- ``simulation.adaptive``: the adaptive step is shared by the batch, so results then depend
  on the chunk composition; campaigns that need determinism keep the fixed step (default).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    Strict,
    ValidationError,
    field_validator,
    model_validator,
)

from campaigns.case_check import SpecFacts, case_error, check_case
from campaigns.presets import PARAMETER_NAMES, PresetError, get_preset
from simcore.case import Case, CaseError
from simcore.cases import builtin_cases, load_case
from simcore.fleet import FleetError, FleetSpec, parse_replace
from simcore.gridcode import PAPER_NOMINAL_KV, PAPER_V_KV, GridCode
from simcore.psd import m_is_psd

__all__ = [
    "BaseFrom",
    "BaseResolver",
    "BranchOutageSpec",
    "CampaignSpec",
    "CriteriaSpec",
    "DeviceTripSpec",
    "FilterConfig",
    "FocusSpec",
    "GSCConfig",
    "GeneratorTripSpec",
    "GridCodeSpec",
    "GridSpec",
    "ImportTripSpec",
    "LargestInfeedTripSpec",
    "LoadStepSpec",
    "OriginSpec",
    "ParameterSpec",
    "SamplingSpec",
    "SimulationSpec",
    "SpecError",
    "WeightsSpec",
    "check_spec",
    "format_validation_error",
    "grid_case",
    "load_spec",
    "merge_fields",
    "parse_spec",
    "preset_spec_names",
    "resolve_base",
    "spec_from_preset",
    "spec_hash",
]


GRID_DEFAULTS_UNHASHED = {"replace": "all", "renewables": "constant-power"}
# how an uploaded case's id looks (storage.casefiles makes them; not imported: worker processes
# import this module and must never import storage, see campaigns.orchestrate)
_UPLOADED_ID = re.compile(r"[0-9a-f]{32}")


class SpecError(ValueError):
    """A spec that cannot be read or resolved; the message names the field or the file."""


class _Model(BaseModel):
    # allow_inf_nan=False: no float field takes Infinity, NaN or 1e999 (they cannot be stored)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _not_bool(v: Any) -> Any:
    if isinstance(v, bool):
        raise ValueError("expected a number, not a boolean")
    return v


# strict scalars: ``true`` is neither the int 1 nor the float 1.0, 2.0 and "2" are not ints,
# 1 and "yes" are not booleans; a float also takes an int, or a numeric string (PyYAML reads
# 1e-9, without a dot, as a string)
Int = Annotated[int, Strict()]
Float = Annotated[float, BeforeValidator(_not_bool)]
Bool = Annotated[bool, Strict()]
MAX_NAME_LENGTH = 200  # characters of a campaign name (the database's limit)


def _matrix(value: list[list[float]]) -> list[list[float]]:
    if len(value) != 2 or any(len(row) != 2 for row in value):
        raise ValueError("expected a 2x2 matrix [[a, b], [c, d]]")
    if not all(np.isfinite(x) for row in value for x in row):
        raise ValueError("entries must be finite")
    return value


Matrix2 = list[list[float]]  # 2x2, rows first


# ----------------------------------------------------------------------------- grid and GSC
class GridSpec(_Model):
    case: str = "wscc9"  # built-in case name, uploaded case id, or case file path
    replace_generators: Bool = True
    replace: Literal["all", "synchronous", "none"] | list[str] = "all"  # or ["BUS[:ID]", ...]
    renewables: Literal["constant-power", "gfl"] = "constant-power"

    @field_validator("replace", mode="before")
    @classmethod
    def _replace(cls, v):
        if isinstance(v, list):
            out = [str(x) if isinstance(x, int) and not isinstance(x, bool) else x for x in v]
            if not all(isinstance(x, str) for x in out):
                raise ValueError("expected all, synchronous or a list of \"BUS[:ID]\"")
            if not out:
                raise ValueError("the list of units is empty")
            try:
                parse_replace(",".join(out))
            except FleetError as exc:
                raise ValueError(str(exc).removeprefix("replace: ")) from None
            return out
        if v == "none":
            raise ValueError("none leaves no GSC converter whose parameters a campaign samples")
        return v

    def fleet(self) -> FleetSpec | None:
        """The simcore fleet; None for ``replace = "all"`` (every generator a converter)."""
        if self.replace == "all":
            return None
        value = self.replace if isinstance(self.replace, str) else parse_replace(
            ",".join(self.replace))
        return FleetSpec(value, self.renewables)

    @field_validator("replace_generators")
    @classmethod
    def _only_gsc(cls, v: bool) -> bool:
        if not v:
            raise ValueError(
                "only True is supported: every generator becomes a GSC converter "
                "(synchronous machines come with a later release)"
            )
        return v


class BaseFrom(_Model):
    campaign: str = Field(min_length=1)
    rank: Int = Field(1, ge=1)


class FilterConfig(_Model):
    """The converters' LC filter (simcore.build.FilterSpec): the paper's physical values, or
    with ``per_unit`` the per-unit ones on each converter's rating."""

    lf_mH: Float = Field(0.2, gt=0)
    rf_ohm: Float = Field(0.0, ge=0)
    cf_uF: Float = Field(0.265, ge=0)
    per_unit: Bool = False
    x_pu: Float = Field(0.05, gt=0)
    r_pu: Float = Field(0.0, ge=0)
    b_pu: Float = Field(1.5e-4, ge=0)

    @model_validator(mode="after")
    def _one_kind(self) -> FilterConfig:
        # a value of the other kind would be ignored; its default is fine (canonical JSON, the
        # stored form, holds every field)
        unused = (("lf_mH", "rf_ohm", "cf_uF") if self.per_unit else ("x_pu", "r_pu", "b_pu"))
        fields = type(self).model_fields
        given = [k for k in unused if getattr(self, k) != fields[k].default]
        if given:
            raise ValueError(f"{given[0]}: not used with per_unit: {str(self.per_unit).lower()} "
                             "(the physical lf_mH, rf_ohm, cf_uF or, with per_unit: true, the "
                             "per-unit x_pu, r_pu, b_pu)")
        return self


class GSCConfig(_Model):
    preset: str | None = "vsm"
    M: Matrix2 | None = None
    D: Matrix2 | None = None
    K: Matrix2 | None = None
    dual: Bool | None = None
    base_from: BaseFrom | None = None
    # sign of p_o - p in the voltage row of a dual converter (docs/model.md); None: +1
    dual_sign: Literal[1, -1] | None = None
    filter: FilterConfig | None = None  # None: the paper's physical filter

    @field_validator("dual_sign", mode="before")
    @classmethod
    def _sign(cls, v):
        if isinstance(v, bool):
            raise ValueError("expected 1 or -1")
        if isinstance(v, int | float) and v in (1, -1):
            return int(v)
        return v

    @property
    def sign(self) -> float:
        """``dual_sign`` as a float (+1 when not given)."""
        return float(self.dual_sign or 1)

    @field_validator("preset")
    @classmethod
    def _known_preset(cls, v: str | None) -> str | None:
        if v is not None:
            try:
                get_preset(v)
            except PresetError as exc:
                raise ValueError(str(exc)) from None
        return v

    @field_validator("M", "D", "K")
    @classmethod
    def _two_by_two(cls, v):
        return None if v is None else _matrix(v)

    @model_validator(mode="after")
    def _base_given(self) -> GSCConfig:
        if self.preset is None and self.base_from is None:
            missing = [m for m in "MDK" if getattr(self, m) is None]
            if missing:
                raise ValueError(
                    f"gsc.{missing[0]}: required when neither gsc.preset nor "
                    "gsc.base_from gives the base matrices"
                )
        if self.M is not None and not m_is_psd(np.array(self.M)):
            raise ValueError("gsc.M: must be positive semi-definite (symmetric part)")
        return self


# ----------------------------------------------------------------------------- parameters
class ParameterSpec(_Model):
    name: str
    distribution: Literal["log_uniform", "uniform", "values"] = "log_uniform"
    low: Float | None = None
    high: Float | None = None
    values: list[Float] | None = None
    devices: list[Int] | None = None

    @field_validator("name")
    @classmethod
    def _known_name(cls, v: str) -> str:
        if v not in PARAMETER_NAMES:
            raise ValueError(f"{v!r} is not one of {', '.join(PARAMETER_NAMES)}")
        return v

    @field_validator("low", "high")
    @classmethod
    def _finite(cls, v):
        if v is not None and not np.isfinite(v):
            raise ValueError("must be finite")
        return v

    @field_validator("values")
    @classmethod
    def _values(cls, v):
        if v is not None:
            if not v:
                raise ValueError("must not be empty")
            if not all(np.isfinite(x) for x in v):
                raise ValueError("entries must be finite")
        return v

    @field_validator("devices")
    @classmethod
    def _devices(cls, v):
        if v is not None:
            if not v:
                raise ValueError("must not be empty (leave it out for every converter)")
            if len(set(v)) != len(v):
                raise ValueError(f"repeated bus numbers in {v}")
        return v

    @model_validator(mode="after")
    def _range(self) -> ParameterSpec:
        if self.distribution == "values":
            if self.values is None:
                raise ValueError("values: required for distribution 'values'")
            for f in ("low", "high"):
                if getattr(self, f) is not None:
                    raise ValueError(f"{f}: not used by distribution 'values' (give values)")
            return self
        for f in ("low", "high"):
            if getattr(self, f) is None:
                raise ValueError(f"{f}: required for distribution {self.distribution!r}")
        if self.values is not None:
            raise ValueError(f"values: not used by distribution {self.distribution!r}")
        if not self.low < self.high:
            raise ValueError(f"low: must be < high, got low={self.low}, high={self.high}")
        if self.distribution == "log_uniform" and self.low <= 0:
            raise ValueError(f"low: must be > 0 for log_uniform, got {self.low}")
        return self

    @property
    def columns(self) -> list[str]:
        """Draw columns: ``["M22"]``, or ``["M22@bus2", "M22@bus3"]`` per device."""
        if self.devices is None:
            return [self.name]
        return [f"{self.name}@bus{b}" for b in self.devices]

    @property
    def continuous(self) -> bool:
        return self.distribution in ("log_uniform", "uniform")


class FocusSpec(_Model):
    """A defensive mixture (campaigns.refine): each realisation is drawn, with probability
    ``share``, inside ``bounds`` (``{column: [low, high]}``, same distribution restricted),
    else from the parameters' own ranges."""

    bounds: dict[str, tuple[float, float]]
    share: float = Field(0.5, gt=0, lt=1)

    @field_validator("bounds")
    @classmethod
    def _bounds(cls, v: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
        if not v:
            raise ValueError("must name at least one parameter column")
        for col, (lo, hi) in v.items():
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"{col}: expected finite low < high, got [{lo}, {hi}]")
        return v


class SamplingSpec(_Model):
    method: Literal["random", "sobol", "lhs", "saltelli"] = "random"
    focus: FocusSpec | None = None
    # explicit values, realisation i takes points[col][i] (campaigns.tune: one generation)
    points: dict[str, list[float]] | None = None

    @model_validator(mode="after")
    def _focus_random(self) -> SamplingSpec:
        for name in ("focus", "points"):
            if getattr(self, name) is not None and self.method != "random":
                raise ValueError(f"sampling.{name}: needs method 'random', got {self.method!r}")
        if self.focus is not None and self.points is not None:
            raise ValueError("sampling.points: not with sampling.focus (one or the other)")
        return self


class OriginSpec(_Model):
    """The campaign a derived campaign was made from: ``kind`` ``"region"`` (a check of the
    recommended region: ``box`` its position in the region, ``round`` the check's number),
    ``"refine"`` or ``"tune"`` (a generation of a tuning: ``campaign`` is the tuning's id,
    ``round`` the generation)."""

    campaign: str = Field(min_length=1)
    kind: Literal["region", "refine", "tune"]
    box: int = Field(0, ge=0)
    round: int = Field(0, ge=0)


# ----------------------------------------------------------------------------- contingencies
class LoadStepSpec(_Model):
    type: Literal["load_step"] = "load_step"
    bus: Int = 5
    p: Float = 0.5
    q: Float = 0.5
    sign: Literal["random", 1, -1] = "random"
    time: Float = 1.0

    @field_validator("sign", mode="before")
    @classmethod
    def _sign(cls, v):
        if isinstance(v, bool):
            raise ValueError("expected 'random', 1 or -1")
        if isinstance(v, int | float) and v in (1, -1):
            return int(v)
        return v

    @field_validator("p", "q", "time")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not np.isfinite(v):
            raise ValueError("must be finite")
        return v


class BranchOutageSpec(_Model):
    type: Literal["branch_outage"]
    branch: Int = Field(ge=0)  # 0-based position in the case's branch list
    time: Float = 1.0


class DeviceTripSpec(_Model):
    type: Literal["device_trip"]
    device: Int  # terminal bus number of the converter
    time: Float = 1.0


class GeneratorTripSpec(_Model):
    type: Literal["generator_trip"]
    bus: Int  # bus number of the generator
    id: str | None = None  # PSS/E machine ID; None: the only generator at that bus
    time: Float = 1.0

    @field_validator("id", mode="before")
    @classmethod
    def _id_text(cls, v):
        if isinstance(v, bool):
            raise ValueError("expected a machine ID (text or number)")
        return str(v) if isinstance(v, int | float) else v


class ImportTripSpec(_Model):
    type: Literal["import_trip"]
    bus: int  # bus number of the import
    mw: float = Field(gt=0)  # MW
    time: float = 1.0

    @field_validator("mw")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not np.isfinite(v):
            raise ValueError("must be finite")
        return v


class LargestInfeedTripSpec(_Model):
    type: Literal["largest_infeed_trip"]
    n: int = Field(1, ge=1)  # the n largest units by power-flow output
    time: float = 1.0


ContingencySpec = Annotated[
    LoadStepSpec | BranchOutageSpec | DeviceTripSpec | GeneratorTripSpec | ImportTripSpec
    | LargestInfeedTripSpec,
    Field(discriminator="type"),
]


def _paper_event() -> list:
    return [LoadStepSpec()]


# ----------------------------------------------------------------------------- settings
class SimulationSpec(_Model):
    t_end: Float = Field(20.0, gt=0)
    dt: Float = Field(0.01, gt=0)
    adaptive: Bool = False
    screen_eigen: Bool = True

    @model_validator(mode="after")
    def _step(self) -> SimulationSpec:
        if self.dt > self.t_end:
            raise ValueError(f"simulation.dt: {self.dt} must be <= t_end={self.t_end}")
        return self


class CriteriaSpec(_Model):
    eps_rho: Float = Field(1e-10, gt=0)
    eps_omega: Float = Field(1e-10, gt=0)
    window_s: Float = Field(1.0, gt=0)
    t_min: Float = Field(0.01, gt=0)
    check_limits: Bool = True


class WeightsSpec(_Model):
    t_omega: Float = Field(1.0, ge=0)
    t_rho: Float = Field(1.0, ge=0)
    s_omega: Float = Field(1.0, ge=0)
    s_v: Float = Field(1.0, ge=0)


PositiveFloat = Annotated[float, BeforeValidator(_not_bool), Field(gt=0)]


class GridCodeSpec(_Model):
    """The bands of the grid-code checks (those of ``gsc simulate --gc-*``, same defaults;
    :class:`simcore.gridcode.GridCode`): reported in the result rows, never in the verdict.

    ``frequency_hz`` ``[lo, hi]`` Hz of the CoI frequency (``None``: ``[48, 52]`` on 50 Hz
    scaled to the case's ``f_hz``); ``voltage_kv`` ``[lo, hi]`` kV on ``voltage_nominal_kv``
    (applied to each bus in pu of its own nominal); ``rocof_hz_s`` over ``rocof_window_s``."""

    frequency_hz: tuple[PositiveFloat, PositiveFloat] | None = None
    voltage_kv: tuple[PositiveFloat, PositiveFloat] = PAPER_V_KV
    voltage_nominal_kv: PositiveFloat = PAPER_NOMINAL_KV
    rocof_hz_s: PositiveFloat = 1.0
    rocof_window_s: PositiveFloat = 0.5

    @field_validator("frequency_hz", "voltage_kv")
    @classmethod
    def _ordered(cls, v):
        if v is not None and not v[0] < v[1]:
            raise ValueError(f"lower bound {v[0]} must be below the upper bound {v[1]}")
        return v

    def code(self) -> GridCode:
        """The simcore bands."""
        return GridCode(frequency_hz=self.frequency_hz, voltage_kv=self.voltage_kv,
                        voltage_nominal_kv=self.voltage_nominal_kv,
                        rocof_hz_s=self.rocof_hz_s, rocof_window_s=self.rocof_window_s)


# ----------------------------------------------------------------------------- the campaign
class CampaignSpec(_Model):
    name: str = Field(min_length=1, max_length=MAX_NAME_LENGTH)
    grid: GridSpec = Field(default_factory=GridSpec)
    gsc: GSCConfig = Field(default_factory=GSCConfig)
    parameters: list[ParameterSpec] = Field(default_factory=list)
    ties: dict[str, str] = Field(default_factory=dict)
    sampling: SamplingSpec = Field(default_factory=SamplingSpec)
    contingency: list[ContingencySpec] = Field(default_factory=_paper_event)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)
    criteria: CriteriaSpec = Field(default_factory=CriteriaSpec)
    weights: WeightsSpec = Field(default_factory=WeightsSpec)
    grid_code: GridCodeSpec = Field(default_factory=GridCodeSpec)
    n_realisations: Int = Field(ge=1)
    seed: Int = Field(ge=0)
    chunk_size: Int = Field(256, ge=1)
    origin: OriginSpec | None = None  # set on derived campaigns (campaigns.region)
    # the file of an uploaded case that grid.case names by id (set by the store that keeps it,
    # campaigns.stored); not a field: neither in the JSON nor in the hash
    _case_file: str | None = PrivateAttr(None)

    def with_case_file(self, path: str | Path) -> CampaignSpec:
        """This spec with ``grid.case`` read from ``path`` (the store's file of the uploaded
        case it names); its JSON and hash are unchanged."""
        out = self.model_copy()
        out._case_file = str(path)
        return out

    @property
    def case_file(self) -> str | None:
        """The file bound by :meth:`with_case_file`, else ``None``."""
        return self._case_file

    @field_validator("ties")
    @classmethod
    def _tie_names(cls, v: dict[str, str]) -> dict[str, str]:
        for follower, leader in v.items():
            for role, name in (("follower", follower), ("leader", leader)):
                if name not in PARAMETER_NAMES:
                    raise ValueError(
                        f"ties.{follower}: {role} {name!r} is not one of "
                        f"{', '.join(PARAMETER_NAMES)}"
                    )
            if follower == leader:
                raise ValueError(f"ties.{follower}: a parameter cannot follow itself")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> CampaignSpec:
        self._check_parameters()
        self._check_ties()
        t_end = self.simulation.t_end
        for i, ev in enumerate(self.contingency):
            if not 0.0 < ev.time < t_end:
                raise ValueError(
                    f"contingency[{i}].time: {ev.time} s must lie in (0, t_end={t_end})"
                )
        if self.grid_code.rocof_window_s >= t_end:
            raise ValueError(f"grid_code.rocof_window_s: {self.grid_code.rocof_window_s} s "
                             f"must be shorter than simulation.t_end={t_end}")
        if self.criteria.window_s > t_end:
            raise ValueError(
                f"criteria.window_s: {self.criteria.window_s} s must be <= simulation.t_end={t_end}"
            )
        self._check_saltelli()
        self._check_focus()
        self._check_points()
        return self

    def _check_points(self) -> None:
        points = self.sampling.points
        if points is None:
            return
        cont = {c: p for p in self.parameters if p.continuous for c in p.columns}
        for col, values in points.items():
            if col not in cont:
                raise ValueError(f"sampling.points.{col}: not a log_uniform or uniform column "
                                 f"(one of {', '.join(cont) or 'none'})")
            if len(values) != self.n_realisations:
                raise ValueError(f"sampling.points.{col}: {len(values)} values for "
                                 f"n_realisations={self.n_realisations}")
            p = cont[col]
            if not all(np.isfinite(v) and p.low <= v <= p.high for v in values):
                raise ValueError(f"sampling.points.{col}: values must be finite and lie in "
                                 f"[{p.low}, {p.high}]")

    def _check_focus(self) -> None:
        focus = self.sampling.focus
        if focus is None:
            return
        cont = {c: p for p in self.parameters if p.continuous for c in p.columns}
        for col, (lo, hi) in focus.bounds.items():
            if col not in cont:
                raise ValueError(f"sampling.focus.bounds.{col}: not a log_uniform or uniform "
                                 f"column (one of {', '.join(cont) or 'none'})")
            p = cont[col]
            if lo < p.low or hi > p.high:
                raise ValueError(f"sampling.focus.bounds.{col}: [{lo}, {hi}] must lie in the "
                                 f"parameter's range [{p.low}, {p.high}]")

    def _check_saltelli(self) -> None:
        if self.sampling.method != "saltelli":
            return
        d = sum(len(p.columns) for p in self.parameters if p.continuous)
        if d == 0:
            raise ValueError("sampling.method: saltelli needs a log_uniform or uniform parameter")
        n, rest = divmod(self.n_realisations, d + 2)
        if rest or n < 2 or n & (n - 1):
            raise ValueError(
                f"n_realisations: saltelli with {d} parameters needs n * {d + 2} realisations "
                f"with n a power of 2 (e.g. {64 * (d + 2)}, {256 * (d + 2)}), got "
                f"{self.n_realisations}"
            )

    def _check_parameters(self) -> None:
        covered: dict[str, list[int | None]] = {}
        for i, p in enumerate(self.parameters):
            prev = covered.setdefault(p.name, [])
            mine = [None] if p.devices is None else p.devices
            if prev and (None in prev or None in mine or set(prev) & set(mine)):
                raise ValueError(
                    f"parameters[{i}].devices: {p.name} is already sampled for "
                    "these devices by an earlier entry"
                )
            prev.extend(mine)

    def _check_ties(self) -> None:
        sampled = {p.name for p in self.parameters}
        for follower, leader in self.ties.items():
            if leader not in sampled:
                raise ValueError(f"ties.{follower}: leader {leader!r} is not a sampled parameter")
            if follower in sampled:
                raise ValueError(
                    f"ties.{follower}: {follower!r} is sampled; a follower takes its leader's value"
                )
            if leader in self.ties:
                raise ValueError(
                    f"ties.{follower}: leader {leader!r} is itself a follower (no chains or cycles)"
                )

    # ------------------------------------------------------------------ derived views
    @property
    def draw_columns(self) -> list[str]:
        """The sampled columns, in spec order."""
        return [c for p in self.parameters for c in p.columns]

    @property
    def follower_columns(self) -> dict[str, str]:
        """``{follower column: leader column}``, e.g. ``{"D21@bus2": "D12@bus2"}``."""
        out = {}
        for follower, leader in self.ties.items():
            for p in self.parameters:
                if p.name == leader:
                    for col in p.columns:
                        out[follower + col[len(leader) :]] = col
        return out

    @property
    def load_steps(self) -> list[LoadStepSpec]:
        return [ev for ev in self.contingency if isinstance(ev, LoadStepSpec)]

    @property
    def sign_columns(self) -> list[str]:
        """``"sign"`` for the first load step, ``"sign_2"``, ... for later ones."""
        n = max(1, len(self.load_steps))
        return ["sign"] + [f"sign_{k}" for k in range(2, n + 1)]

    def to_json(self) -> str:
        """Canonical JSON: every field (defaults included), keys sorted, no spaces."""
        data = self.model_dump(mode="json")
        if data["origin"] is None:  # keeps the hash of every spec without one as it was
            del data["origin"]
        for key in ("focus", "points"):
            if data["sampling"][key] is None:
                del data["sampling"][key]
        for key in ("dual_sign", "filter"):
            if data["gsc"][key] is None:
                del data["gsc"][key]
        if data["grid_code"] == GridCodeSpec().model_dump(mode="json"):
            del data["grid_code"]  # absent or the defaults: the hash of specs before it
        for key, default in GRID_DEFAULTS_UNHASHED.items():  # specs from before these fields
            if data["grid"].get(key) == default:  # keep their hashes
                data["grid"].pop(key)
        return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


@functools.lru_cache(maxsize=16)
def _builtin_case(name: str) -> Case:
    return load_case(name)


@functools.lru_cache(maxsize=8)
def _file_case(path: str, mtime_ns: int, size: int) -> Case:
    return load_case(path)


def grid_case(spec: CampaignSpec) -> Case:
    """The case of ``spec.grid``: a built-in case (loaded once per process), the file bound
    by :meth:`CampaignSpec.with_case_file`, or a case file path (each file read once per
    process while it is unchanged). An uploaded case's id that no store has bound raises
    :class:`simcore.case.CaseError`."""
    return _case(spec.case_file or spec.grid.case)


def _case(name_or_path: str) -> Case:
    if name_or_path in builtin_cases():
        return _builtin_case(name_or_path)
    try:
        st = Path(name_or_path).stat()
    except (OSError, ValueError):
        if _UPLOADED_ID.fullmatch(name_or_path):
            raise CaseError(f"{name_or_path!r} is the id of an uploaded case: it is read from "
                            "the store that keeps it (the service's data directory)") from None
        return load_case(name_or_path)  # its own error: no such built-in case or file
    return _file_case(name_or_path, st.st_mtime_ns, st.st_size)


# ----------------------------------------------------------------------------- functions
def spec_hash(spec: CampaignSpec) -> str:
    """sha256 (hex) of :meth:`CampaignSpec.to_json`."""
    return hashlib.sha256(spec.to_json().encode()).hexdigest()


def _parse_text(text: str, source: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SpecError(f"{source}: neither JSON nor YAML ({exc})") from None


_SUFFIXES = (".yaml", ".yml", ".json")


def _is_file(text: str) -> bool:
    if "\n" in text or text.lstrip().startswith(("{", "[")):
        return False
    try:
        return Path(text).is_file()
    except (OSError, ValueError):  # too long a name, NUL bytes
        return False


def parse_spec(path_or_text: str | Path | dict) -> CampaignSpec:
    """A spec from a YAML or JSON file, a YAML/JSON string, or an already parsed mapping,
    validated by its schema only: no case is opened (a stored campaign's spec is read so,
    see :mod:`campaigns.stored`).

    Raises :class:`pydantic.ValidationError` (a ``ValueError``) for invalid fields and
    :class:`SpecError` for unreadable input."""
    if isinstance(path_or_text, dict):
        data, source = path_or_text, "spec"
    elif isinstance(path_or_text, Path) or _is_file(path_or_text):
        path = Path(path_or_text)
        try:
            text = path.read_text()
        except OSError as exc:
            raise SpecError(f"{path}: cannot read ({exc})") from None
        data, source = _parse_text(text, str(path)), str(path)
    elif "\n" not in path_or_text and path_or_text.strip().lower().endswith(_SUFFIXES):
        raise SpecError(f"{path_or_text}: no such spec file")
    else:
        data, source = _parse_text(path_or_text, "spec text"), "spec text"
    if not isinstance(data, dict):
        raise SpecError(f"{source}: expected a mapping of fields, got {type(data).__name__}")
    return CampaignSpec.model_validate(data)


def check_spec(spec: CampaignSpec) -> SpecFacts:
    """Check ``spec`` against its grid case (:func:`grid_case`, loaded here) and return the
    facts found (:func:`campaigns.case_check.check_case`); raises
    :class:`pydantic.ValidationError` naming the field (``grid.case`` for a case that does
    not load)."""
    try:
        case = grid_case(spec)
    except CaseError as exc:
        raise case_error(f"grid.case: {exc}") from None
    return check_case(spec, case)


def load_spec(path_or_text: str | Path | dict) -> CampaignSpec:
    """A new spec, as :func:`parse_spec` reads it, checked against its grid case
    (:func:`check_spec`): what a command line submits. Same errors as :func:`parse_spec`."""
    spec = parse_spec(path_or_text)
    check_spec(spec)
    return spec


_SPECS = Path(__file__).resolve().parent / "specs"  # shipped as package data


def preset_spec_names() -> list[str]:
    """Names of the spec files shipped in ``campaigns/specs``."""
    return sorted(p.stem for p in _SPECS.glob("*.yaml"))


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, BaseModel):
            value = value.model_dump(mode="json")
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def merge_fields(base: dict, over: dict) -> dict:
    """``base`` with ``over`` applied as :func:`spec_from_preset` applies its overrides
    (mappings merge into the mapping they replace)."""
    return _merge(base, over)


def spec_from_preset(name: str, /, **overrides: Any) -> CampaignSpec:
    """The shipped spec ``campaigns/specs/<name>.yaml`` with top-level ``overrides`` applied
    (e.g. ``n_realisations=2000, seed=3``); mapping values merge into the mapping they
    replace (``simulation={"t_end": 5.0}`` keeps ``dt``), anything else replaces it."""
    names = preset_spec_names()
    if name not in names:
        raise SpecError(f"preset: {name!r} is not one of {names}")
    text = (_SPECS / f"{name}.yaml").read_text()
    data = yaml.safe_load(text)
    return CampaignSpec.model_validate(_merge(data, overrides))


BaseResolver = Callable[[BaseFrom], tuple[Any, Any, Any, Any]]


def resolve_base(spec: CampaignSpec, resolver: BaseResolver | None = None):
    """Base ``(M, D, K, dual)`` of the converters before sampling.

    ``M, D, K``: float arrays ``(2, 2)`` (or ``(n_gsc, 2, 2)`` when a resolver returns
    per-device values), ``dual``: bool (or ``(n_gsc,)``). Order: the preset, or the resolver's
    answer for ``gsc.base_from``; then the explicit ``gsc.M/D/K/dual``."""
    g = spec.gsc
    if g.base_from is not None:
        if resolver is None:
            raise SpecError(
                f"gsc.base_from: campaign {g.base_from.campaign!r} rank "
                f"{g.base_from.rank} needs a resolver (the orchestrator's); none "
                "given"
            )
        M, D, K, dual = resolver(g.base_from)
        mats = {"M": np.array(M, float), "D": np.array(D, float), "K": np.array(K, float)}
        base_dual = np.array(dual, bool)
    elif g.preset is not None:
        p = get_preset(g.preset)
        mats, base_dual = p.matrices(), np.array(p.dual)
    else:
        mats = {m: np.zeros((2, 2)) for m in "MDK"}
        base_dual = np.array(False)
    for m in "MDK":
        explicit = getattr(g, m)
        if explicit is not None:
            mats[m] = np.broadcast_to(np.array(explicit, float), mats[m].shape).copy()
    if g.dual is not None:
        base_dual = np.broadcast_to(np.array(g.dual), base_dual.shape).copy()
    dual_out = bool(base_dual) if base_dual.ndim == 0 else base_dual
    return mats["M"], mats["D"], mats["K"], dual_out


def format_validation_error(exc: ValidationError) -> str:
    """One line per error, ``loc: message`` (for command lines)."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in err["loc"])
        msg = err["msg"].removeprefix("Value error, ")
        lines.append(f"{loc}: {msg}" if loc else msg)
    return "\n".join(lines)
