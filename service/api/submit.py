"""``POST /campaigns`` bodies: parsing (JSON or YAML by content type), the preset form, the
service's limits, and 422 errors that name the field.

The preset form is ``{"preset": NAME, ...}``: the shipped spec ``NAME`` with every other key
overriding that field (mappings merge, see :func:`campaigns.spec.spec_from_preset`).
``grid.case`` must be a built-in case or the id of an uploaded case (:mod:`campaigns.cases`);
the spec keeps that name or id, never a server path, so its hash is the same on every server
that holds the case. The spec is validated by its schema, then checked once against its case
(:func:`campaigns.stored.check_submission`, which stores what the check found for the
campaign's readers).
"""

from __future__ import annotations

import json
import sys
from typing import Any

import yaml
from pydantic import ValidationError

from campaigns.cases import resolve_case_reference
from campaigns.spec import CampaignSpec, SpecError, spec_from_preset
from campaigns.stored import check_submission
from service.api.settings import ServiceSettings
from storage import Store

JSON_TYPES = ("application/json",)
YAML_TYPES = ("application/yaml", "application/x-yaml", "text/yaml", "text/x-yaml")
TOO_MANY_DIGITS = (f"a number has more than {sys.get_int_max_str_digits()} digits "
                   "(no field takes one that large)")


class _NoAliasLoader(yaml.SafeLoader):
    """YAML without anchors and aliases (a spec needs none, and aliases let a small body expand
    into an exponentially large one) and without repeated keys in a mapping."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            raise yaml.composer.ComposerError(None, None, "aliases (*name) are not accepted",
                                              self.peek_event().start_mark)
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: set = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if not isinstance(key, str | int | float | bool):
                    continue  # unhashable keys are refused by SafeLoader itself
                if (type(key), key) in seen:  # typed: 1 and true are different keys
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {_short(key)}", key_node.start_mark)
                seen.add((type(key), key))
        return super().construct_mapping(node, deep)


class _DuplicateKeyError(ValueError):
    pass


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (bad input is never echoed in full)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _number(n: int) -> str:
    """``n``, or how many digits it has when that is more than 20."""
    digits = len(str(abs(n)))
    return str(n) if digits <= 20 else f"a number of {digits} digits"


def _unique_pairs(pairs: list[tuple[str, Any]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKeyError(f"duplicate key {_short(key)}")
        out[key] = value
    return out


class BodyError(Exception):
    """A bad submission: ``status`` (413, 415, 422) and FastAPI-style ``detail``."""

    def __init__(self, status: int, detail: Any):
        super().__init__(detail)
        self.status = status
        self.detail = detail


def field_error(loc: list, msg: str, kind: str = "value_error") -> BodyError:
    return BodyError(422, [{"loc": ["body", *loc], "msg": msg, "type": kind}])


def validation_detail(exc: ValidationError, prefix: list | None = None) -> list[dict]:
    """pydantic errors as ``[{"loc": ["body", ...], "msg", "type"}]`` (no input echo)."""
    out = []
    for err in exc.errors(include_url=False, include_input=False):
        msg = err["msg"].removeprefix("Value error, ")
        loc = [*(prefix or []), *err["loc"]]
        # the model-level checks name their field at the start of the message: use it as loc
        if not err["loc"] and ":" in msg:
            head = msg.split(":", 1)[0]
            if head and " " not in head:
                loc = [*loc, *head.replace("[", ".").replace("]", "").split(".")]
        out.append({"loc": ["body", *loc], "msg": msg, "type": err["type"]})
    return out


def parse_body(raw: bytes, content_type: str | None, settings: ServiceSettings) -> dict:
    """The submitted mapping; :class:`BodyError` for a wrong type, size or syntax."""
    if len(raw) > settings.max_spec_bytes:
        raise BodyError(413, f"the spec is {len(raw)} bytes; the limit is "
                             f"{settings.max_spec_bytes} (max_spec_bytes)")
    media = (content_type or "application/json").split(";", 1)[0].strip().lower()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise field_error([], f"the body is not UTF-8 ({exc.reason} at byte {exc.start})") from None
    if media in JSON_TYPES:
        try:
            data = json.loads(text, object_pairs_hook=_unique_pairs)
        except json.JSONDecodeError as exc:
            raise field_error([], f"invalid JSON at line {exc.lineno} column {exc.colno}: "
                                  f"{exc.msg}", "json_invalid") from None
        except _DuplicateKeyError as exc:
            raise field_error([], f"invalid JSON: {exc}", "json_invalid") from None
        except ValueError:  # Python's int-string limit (sys.get_int_max_str_digits)
            raise field_error([], f"invalid JSON: {TOO_MANY_DIGITS}", "json_invalid") from None
        except RecursionError:
            raise field_error([], "the JSON is nested too deeply", "json_invalid") from None
    elif media in YAML_TYPES:
        try:
            data = yaml.load(text, Loader=_NoAliasLoader)  # a SafeLoader without aliases
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" at line {mark.line + 1}" if mark is not None else ""
            problem = getattr(exc, "problem", None)
            why = f": {problem}" if problem else ""
            raise field_error([], f"invalid YAML{where}{why}", "yaml_invalid") from None
        except ValueError:  # an int over Python's int-string limit
            raise field_error([], f"invalid YAML: {TOO_MANY_DIGITS}", "yaml_invalid") from None
        except RecursionError:
            raise field_error([], "the YAML is nested too deeply", "yaml_invalid") from None
    else:
        raise BodyError(415, f"content type {media!r} is not accepted; send "
                             "application/json or application/yaml")
    if not isinstance(data, dict):
        raise field_error([], f"expected a mapping of spec fields, got {type(data).__name__}",
                          "dict_type")
    return data


def _resolve_case(data: dict, store: Store) -> dict:
    grid = data.get("grid")
    if not isinstance(grid, dict) or "case" not in grid:
        return data
    name = grid["case"]
    if not isinstance(name, str):
        raise field_error(["grid", "case"], "expected a string (a case name or id)", "string_type")
    try:
        ref = resolve_case_reference(store, name)
    except ValueError as exc:
        raise field_error(["grid", "case"], str(exc)) from None
    return {**data, "grid": {**grid, "case": ref}}


def build_spec(data: dict, store: Store, settings: ServiceSettings) -> CampaignSpec:
    """A validated spec within the service's limits, checked against its case (its uploaded
    case bound); :class:`BodyError` (422) otherwise."""
    data = _resolve_case(data, store)
    try:
        if "preset" in data:
            preset = data["preset"]
            if not isinstance(preset, str):
                raise field_error(["preset"], "expected a preset name (GET /presets)",
                                  "string_type")
            overrides = {k: v for k, v in data.items() if k != "preset"}
            try:
                spec = spec_from_preset(preset, **overrides)
            except SpecError as exc:
                raise field_error(["preset"], str(exc).removeprefix("preset: ")) from None
        else:
            spec = CampaignSpec.model_validate(data)
    except ValidationError as exc:
        raise BodyError(422, validation_detail(exc)) from None
    except SpecError as exc:
        raise field_error([], str(exc)) from None
    if spec.n_realisations > settings.max_realisations:
        raise field_error(["n_realisations"], f"{_number(spec.n_realisations)} is more than this "
                          f"server's limit of {settings.max_realisations} per campaign")
    if spec.chunk_size > settings.max_chunk_size:
        raise field_error(["chunk_size"], f"{_number(spec.chunk_size)} is more than this server's "
                          f"limit of {settings.max_chunk_size}")
    steps = spec.simulation.t_end / spec.simulation.dt
    if steps > settings.max_steps:
        raise field_error(["simulation", "t_end"], f"t_end / dt = {steps:.0f} steps is more "
                          f"than this server's limit of {settings.max_steps}")
    try:  # last: it loads the case
        spec, _ = check_submission(store, spec)
    except ValidationError as exc:
        raise BodyError(422, validation_detail(exc)) from None
    return spec
