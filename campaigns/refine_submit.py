"""Submitting a refinement (campaigns.refine) of a stored campaign as a linked campaign."""

from __future__ import annotations

from campaigns.orchestrate import submit_campaign
from campaigns.products import analysis_table, linked_campaigns
from campaigns.refine import SHARE, refine_spec
from storage import Store
from storage.repository import CampaignRecord

__all__ = ["submit_refinement"]


def submit_refinement(store: Store, rec: CampaignRecord, n: int, *, code_version: str,
                      share: float = SHARE, max_queued: int | None = None) -> CampaignRecord:
    """Queue refinement ``k`` (the number of earlier refinements of ``rec``) of campaign
    ``rec`` with ``n`` realisations; :class:`ValueError` (naming the field) when it cannot be
    refined."""
    if rec.state not in ("completed", "cancelled", "failed") or not rec.done:
        raise ValueError(f"state is {rec.state!r} with {rec.done} realisations done; refine a "
                         "finished campaign")
    spec, df = analysis_table(store, rec)
    if spec.origin is not None:
        raise ValueError("is itself a derived campaign; refine the campaign it was made from")
    k = len(linked_campaigns(store, rec.id, "refine"))
    return submit_campaign(store, refine_spec(spec, rec.id, df, n, share=share, k=k),
                           code_version=code_version, max_queued=max_queued)
