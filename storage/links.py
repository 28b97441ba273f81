"""What a campaign's products depend on beyond the campaign itself: the campaigns linked to it
(``origin.campaign`` in their spec: refinements, region checks, tuning generations) and, for the
report's dual-sign table, the campaigns of the same name. One read, no spec parsed in Python
(SQLite's ``json_extract``), so that a cache key can ask on every request."""

from __future__ import annotations

from sqlalchemy import func, or_, select

from storage.repository import Store
from storage.tables import Campaign

LinkState = tuple[str, str, int, int]  # (id, state, chunks_done, chunks_failed)


def linked_states(store: Store, campaign_id: str, *,
                  same_name: str | None = None) -> tuple[LinkState, ...]:
    """``(id, state, chunks_done, chunks_failed)`` of every campaign whose spec's
    ``origin.campaign`` is ``campaign_id`` (and, with ``same_name``, of every other campaign
    of that name), by id: it changes whenever one of them lands a chunk or changes state."""
    origin = func.json_extract(Campaign.spec_json, "$.origin.campaign")
    where = origin == campaign_id
    if same_name is not None:
        where = or_(where, Campaign.name == same_name)
    query = (select(Campaign.id, Campaign.state, Campaign.chunks_done, Campaign.chunks_failed)
             .where(where, Campaign.id != campaign_id).order_by(Campaign.id))
    with store._reading() as s:
        return tuple(tuple(row) for row in s.execute(query).all())
