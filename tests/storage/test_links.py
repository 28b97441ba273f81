"""storage.links.linked_states on a real store: the campaigns linked by origin (and of the same
name), changing when one of them records a chunk."""

from __future__ import annotations

import json

import pandas as pd

from storage import Store
from storage.links import linked_states


def make(store: Store, name: str, origin: str | None = None):
    spec = {"name": name, "n_realisations": 4}
    if origin:
        spec["origin"] = {"campaign": origin, "kind": "refine", "round": 0}
    return store.create_campaign(name=name, spec_json=json.dumps(spec), spec_hash=name,
                                 code_version="test", total=4, chunk_size=4)


def test_linked_states_follow_the_linked_campaigns(tmp_path):
    with Store.open(tmp_path) as store:
        a = make(store, "study")
        b = make(store, "study refine 1", origin=a.id)
        c = make(store, "study")  # same name, not linked
        make(store, "other")
        assert linked_states(store, a.id) == ((b.id, "queued", 0, 0),)
        assert {s[0] for s in linked_states(store, a.id, same_name="study")} == {b.id, c.id}
        before = linked_states(store, a.id)
        store.set_state(b.id, "running")
        store.mark_chunk_running(b.id, 0)
        store.write_chunk(b.id, 0, pd.DataFrame({"index": range(4), "stable": [True] * 4}))
        store.record_chunk(b.id, 0, rows=4, stable=4, unstable=0, failed=0, wall_s=1.0)
        after = linked_states(store, a.id)
        assert after != before and after == ((b.id, "running", 1, 0),)
        assert linked_states(store, b.id) == ()
