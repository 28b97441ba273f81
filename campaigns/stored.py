"""A stored campaign's spec and facts, read without checking (or loading) its case again.

A spec is checked against its grid case once, at submission (:func:`check_submission` on the
service, :func:`campaigns.spec.load_spec` on the command line); the facts that check finds
(:class:`campaigns.case_check.SpecFacts`: bus lists, result columns) are stored by spec hash.
Readers then use:

- :func:`campaign_spec`: the stored spec, parsed once per process by its schema only, with the
  file of an uploaded case bound from this store (the spec names the case by id);
- :func:`campaign_facts`: the stored facts. A campaign stored without them (a database written
  before they existed, a command-line submission) gets them computed once, from its case, and
  stored, so later readers do not open the case.
"""

from __future__ import annotations

import functools
import logging

from campaigns.case_check import SpecFacts, spec_facts
from campaigns.spec import CampaignSpec, check_spec, grid_case, parse_spec, spec_hash
from simcore.cases import builtin_cases
from storage import Store
from storage.casefiles import id_of_case_file, is_case_id
from storage.repository import CampaignRecord, DatabaseUnavailable, NotFound

__all__ = ["bind_case", "campaign_facts", "campaign_spec", "check_submission"]

logger = logging.getLogger(__name__)
PARSED_SPECS = 256  # stored specs kept parsed per process


@functools.lru_cache(maxsize=PARSED_SPECS)
def _parsed(spec_json: str) -> CampaignSpec:
    return parse_spec(spec_json)


def bind_case(store: Store, spec: CampaignSpec) -> CampaignSpec:
    """``spec`` with the file of the uploaded case its ``grid.case`` names (by id, or by the
    stored path of older specs) bound from ``store``; unchanged for a built-in case, a local
    file path, or a case this store does not keep (:func:`campaigns.spec.grid_case` then says
    so)."""
    ref = spec.grid.case
    if ref in builtin_cases():
        return spec
    case_id = ref if is_case_id(ref) else id_of_case_file(ref)
    if case_id is None:
        return spec
    try:
        return spec.with_case_file(store.case_path(case_id))
    except NotFound:
        return spec


def campaign_spec(store: Store, rec: CampaignRecord) -> CampaignSpec:
    """The spec of the stored campaign ``rec``: parsed once per process (schema only, no case
    opened), its uploaded case bound from ``store``. Shared between callers: do not modify."""
    return bind_case(store, _parsed(rec.spec_json))


def campaign_facts(store: Store, rec: CampaignRecord) -> SpecFacts:
    """The facts of ``rec``'s spec, as stored at submission; computed from its case and stored
    when missing (or of an older version). A database that refuses the write is logged; the
    facts are returned all the same."""
    text = store.get_spec_facts(rec.spec_hash)
    facts = SpecFacts.from_json(text) if text is not None else None
    if facts is not None:
        return facts
    spec = campaign_spec(store, rec)
    facts = spec_facts(spec, grid_case(spec))  # accepted at submission: no check again
    try:
        store.put_spec_facts(rec.spec_hash, facts.to_json())
    except DatabaseUnavailable as exc:
        logger.warning("campaign %s: facts not stored (%s)", rec.id, exc)
    return facts


def check_submission(store: Store, spec: CampaignSpec) -> tuple[CampaignSpec, SpecFacts]:
    """Check a spec submitted to the service against its case (read from ``store`` for an
    uploaded one) and store the facts by its hash, ready for the campaign's readers. Returns
    the spec with its case bound, and the facts; raises :class:`pydantic.ValidationError`
    naming the field."""
    bound = bind_case(store, spec)
    facts = check_spec(bound)
    store.put_spec_facts(spec_hash(spec), facts.to_json())
    return bound, facts
