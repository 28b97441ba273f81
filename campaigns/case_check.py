"""A spec checked against its grid case, and the facts that check finds (:class:`SpecFacts`).

Schema validation (:class:`campaigns.spec.CampaignSpec`) is pure: it opens no file. What needs
the grid (the buses a load step or a per-device parameter names, a branch position, a
generator to trip, ...) is checked here, once, when a campaign is submitted
(:func:`campaigns.spec.load_spec` for a spec file, :func:`campaigns.stored.check_submission`
on the service). The facts found on the way (case name, bus counts, generator buses, the result
columns) are stored with the campaign, so readers never load the case to learn them.

Errors are :class:`pydantic.ValidationError` like the schema's own, one per spec, whose message
starts with the field (``contingency[0].bus: 42 is not a bus of case 'wscc9' (...)``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from simcore.buslist import bus_choices
from simcore.case import Case
from simcore.events import EventError, add_import, find_generator
from simcore.fleet import FleetError, parse_replace, unit_positions

if TYPE_CHECKING:
    from campaigns.spec import CampaignSpec

__all__ = ["FACTS_VERSION", "SpecFacts", "case_error", "check_case", "spec_facts"]

FACTS_VERSION = 1  # stored facts of another version are computed again


@dataclass(frozen=True)
class SpecFacts:
    """What a campaign's readers need from its spec and case, found once at submission.

    ``generator_buses``: terminal bus of every generator, in case order; ``device_buses``: the
    buses whose converters ``parameters[].devices`` and ``device_trip`` may name (the listed
    units of ``grid.replace``, else every generator). The column lists are those of the
    results table that the spec shapes: ``draw_columns`` (sampled, spec order),
    ``follower_columns`` (``{follower: leader}``, tied), ``sign_columns`` (load-step signs)."""

    case: str  # grid.case as the spec says it (built-in name or uploaded case id)
    case_name: str
    n_buses: int
    n_branches: int
    generator_buses: tuple[int, ...]
    device_buses: tuple[int, ...]
    draw_columns: tuple[str, ...]
    follower_columns: dict[str, str]
    sign_columns: tuple[str, ...]
    version: int = FACTS_VERSION

    @property
    def filter_columns(self) -> list[str]:
        """The columns a results query may filter by range: parameters, signs and ``mu_ts``."""
        return [*self.draw_columns, *self.follower_columns, *self.sign_columns, "mu_ts"]

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True, separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> SpecFacts | None:
        """The stored facts; ``None`` when they are of another :data:`FACTS_VERSION` (or not
        readable), so the caller computes them again."""
        try:
            data: dict[str, Any] = json.loads(text)
            if data.get("version") != FACTS_VERSION:
                return None
            for key in ("generator_buses", "device_buses", "draw_columns", "sign_columns"):
                data[key] = tuple(data[key])
            return cls(**data)
        except (TypeError, ValueError, KeyError):
            return None


def case_error(message: str) -> ValidationError:
    """A :class:`pydantic.ValidationError` for a check the schema cannot make; ``message``
    starts with the field (``"grid.case: ..."``)."""
    return ValidationError.from_exception_data("CampaignSpec", [
        {"type": "value_error", "loc": (), "input": None, "ctx": {"error": ValueError(message)}}])


def _device_buses(spec: CampaignSpec, case: Case) -> list[int]:
    gen_buses = [g.bus for g in case.generators]
    if not isinstance(spec.grid.replace, list):
        return gen_buses
    try:
        ks = unit_positions(case, parse_replace(",".join(spec.grid.replace)))
    except FleetError as exc:
        raise case_error(f"grid.{exc}") from None
    return [case.generators[k].bus for k in ks]  # the converters


def spec_facts(spec: CampaignSpec, case: Case) -> SpecFacts:
    """The facts of a spec already checked (:func:`check_case`) against ``case``."""
    return SpecFacts(
        case=spec.grid.case, case_name=case.name, n_buses=len(case.buses),
        n_branches=len(case.branches),
        generator_buses=tuple(int(g.bus) for g in case.generators),
        device_buses=tuple(int(b) for b in _device_buses(spec, case)),
        draw_columns=tuple(spec.draw_columns), follower_columns=dict(spec.follower_columns),
        sign_columns=tuple(spec.sign_columns))


def check_case(spec: CampaignSpec, case: Case) -> SpecFacts:
    """Check ``spec`` against its grid ``case`` and return its :class:`SpecFacts`; raises
    :class:`pydantic.ValidationError` naming the first field that does not fit the case."""
    buses = set(case.bus_numbers)
    device_buses = _device_buses(spec, case)
    for i, p in enumerate(spec.parameters):
        for b in p.devices or ():
            if b not in device_buses:
                raise case_error(
                    f"parameters[{i}].devices: bus {b} has no converter in "
                    f"case {case.name!r} ({bus_choices(device_buses, b, 'generator buses')})")
    for i, ev in enumerate(spec.contingency):
        if ev.type == "load_step" and ev.bus not in buses:
            raise case_error(f"contingency[{i}].bus: {ev.bus} is not a bus of case "
                             f"{case.name!r} ({bus_choices(buses, ev.bus)})")
        if ev.type == "branch_outage" and ev.branch >= len(case.branches):
            raise case_error(f"contingency[{i}].branch: {ev.branch} is not a branch "
                             f"position of case {case.name!r} (0..{len(case.branches) - 1})")
        if ev.type == "device_trip":
            n_at = device_buses.count(ev.device)
            if n_at != 1:
                why = "no converter" if n_at == 0 else f"{n_at} converters (ambiguous)"
                raise case_error(
                    f"contingency[{i}].device: bus {ev.device} has {why} in case {case.name!r} "
                    f"({bus_choices(device_buses, ev.device, 'generator buses')})")
        try:
            if ev.type == "generator_trip":
                find_generator(case, ev.bus, ev.id)
            if ev.type == "import_trip":
                add_import(case, ev.bus, ev.mw)
        except EventError as exc:
            raise case_error(f"contingency[{i}].{exc}") from None
    return spec_facts(spec, case)
