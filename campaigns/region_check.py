"""Checking a campaign's recommended region on fresh realisations: one linked campaign per box
(:func:`campaigns.region.region_specs`), stored and run like any other campaign on the same
cluster and data directory, so it is resumable, listed and reported like them; the original
campaign's summary picks its results up (``recommended_region.verification``).

A box found from the data is optimistic (it was chosen because its realisations were stable:
the winner's curse), so the check may fall short of ``1 - alpha``. Then, up to ``rounds``
times, the region is found again from the original results *and* every check so far (the
checks put many realisations inside the box, where the boundary is) and checked again, on a
fresh seed. Each round is its own linked campaign (``origin.round``).
"""

from __future__ import annotations

from collections.abc import Callable

from distributed import Client

from campaigns.orchestrate import Progress, run_campaign, submit_campaign
from campaigns.products import analysis_table, region_data, spec_ranges
from campaigns.region import ALPHA, find_region, region_specs
from storage import Store
from storage.repository import CampaignRecord

__all__ = ["DEFAULT_CHECK_N", "DEFAULT_ROUNDS", "check_region", "submit_region_check"]

DEFAULT_CHECK_N = 200  # realisations drawn in the region per round (split over its boxes)
DEFAULT_ROUNDS = 3


def submit_region_check(store: Store, rec: CampaignRecord, n: int, *, code_version: str,
                        alpha: float = ALPHA, round_: int = 0) -> list[CampaignRecord]:
    """Find the region of campaign ``rec`` from its done chunks and its checks so far
    (:func:`campaigns.products.region_data`) and submit its check campaigns (queued) as round
    ``round_``; ``[]`` when no region was found. :class:`ValueError` for ``n < 1``."""
    if n < 1:
        raise ValueError(f"n: must be >= 1, got {n}")
    spec, _ = analysis_table(store, rec)
    data, weights = region_data(store, rec)
    region = find_region(data, spec_ranges(spec), alpha=alpha, weights=weights)
    if not region["found"]:
        return []
    return [submit_campaign(store, s, code_version=code_version)
            for s in region_specs(spec, rec.id, region, n, round_)]


def check_region(store: Store, rec: CampaignRecord, client: Client, n: int = DEFAULT_CHECK_N,
                 *, code_version: str, alpha: float = ALPHA, rounds: int = DEFAULT_ROUNDS,
                 progress: Callable[[Progress], None] | None = None,
                 on_round: Callable[[CampaignRecord], None] | None = None
                 ) -> list[CampaignRecord]:
    """Rounds of :func:`submit_region_check` + run, until every box of a round has a stable
    share >= ``1 - alpha`` or ``rounds`` rounds ran; the final records of every check."""
    if rounds < 1:
        raise ValueError(f"rounds: must be >= 1, got {rounds}")
    done: list[CampaignRecord] = []
    start = 1 + max((r.origin.round for r in _check_specs(store, rec)), default=-1)
    for k in range(start, start + rounds):
        this = [run_campaign(store, r.id, client, progress=progress)
                for r in submit_region_check(store, rec, n, code_version=code_version,
                                             alpha=alpha, round_=k)]
        for r in this:
            if on_round is not None:
                on_round(r)
        done += this
        if not this or all(r.done and r.stable >= (1 - alpha) * r.done for r in this):
            break
    return done


def _check_specs(store: Store, rec: CampaignRecord):
    from campaigns.products import linked_campaigns

    return [spec for _, spec in linked_campaigns(store, rec.id, "region")]
