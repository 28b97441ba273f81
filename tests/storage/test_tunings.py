"""storage.TuningStore on a real SQLite file: create, generations, finish, list, recovery of
interrupted tunings, and an older database (without the table) gaining it on open."""

from __future__ import annotations

import sqlite3

import pytest

from storage import NotFound, Store, TuningStore
from storage.tunings import INTERRUPTED

TID = "a" * 32


def test_a_tuning_is_stored_and_read_back_after_reopening(tmp_path):
    with Store.open(tmp_path) as store:
        tunings = TuningStore(store)
        rec = tunings.create(tuning_id=TID, budget=16, spec_json='{"name": "x"}',
                             submitter="key:1")
        assert (rec.state, rec.generations, rec.result, rec.error) == ("running", [], None, None)
        tunings.add_generation(TID, {"round": 0, "best_mu_ts": 0.5})
        tunings.add_generation(TID, {"round": 1, "best_mu_ts": None})
        tunings.finish(TID, result={"best": [{"rank": 1}]})
        with pytest.raises(ValueError, match="exactly one"):
            tunings.finish(TID)
    with Store.open(tmp_path) as store:  # a new process on the same folder
        rec = TuningStore(store).get(TID)
        assert rec.state == "completed" and rec.result == {"best": [{"rank": 1}]}
        assert [g["round"] for g in rec.generations] == [0, 1]
        assert rec.generations[1]["best_mu_ts"] is None and rec.submitter == "key:1"
        with pytest.raises(NotFound, match="no tuning"):
            TuningStore(store).get("b" * 32)


def test_interrupted_tunings_are_failed_and_listed_newest_first(tmp_path):
    with Store.open(tmp_path) as store:
        tunings = TuningStore(store)
        tunings.create(tuning_id=TID, budget=8, spec_json="{}")
        tunings.finish(TID, error="ValueError: boom")
        tunings.create(tuning_id="c" * 32, budget=8, spec_json="{}")
        assert tunings.fail_interrupted() == ["c" * 32]
        assert tunings.fail_interrupted() == []
        listed = tunings.list()
        assert [r.id for r in listed] == ["c" * 32, TID]
        assert listed[0].error == INTERRUPTED and listed[1].error == "ValueError: boom"
        assert [r.id for r in tunings.list(limit=1, offset=1)] == [TID]
        with pytest.raises(Exception, match=r"ck_tuning_id_hex|CHECK"):
            tunings.create(tuning_id="not-hex", budget=8, spec_json="{}")


def test_an_older_database_gains_the_table(tmp_path):
    with Store.open(tmp_path):
        pass
    con = sqlite3.connect(tmp_path / "campaigns.sqlite")
    con.execute("DROP TABLE tunings")  # as a file written before tunings were stored
    con.commit()
    con.close()
    with Store.open(tmp_path) as store:
        TuningStore(store).create(tuning_id=TID, budget=1, spec_json="{}")
        assert TuningStore(store).get(TID).budget == 1
