"""storage: idempotency keys, uploaded case files and the claim (``set_state(only_from=...)``),
on a real SQLite file."""

from __future__ import annotations

import threading

import pytest

from storage import IdempotencyConflict, InvalidTransition, NotFound, Store
from storage.casefiles import case_file, content_id, id_of_case_file, is_case_id, validate_suffix

FIELDS = {"name": "c", "spec_json": "{}", "spec_hash": "h1", "code_version": "t", "total": 10,
          "chunk_size": 4}


@pytest.fixture
def store(tmp_path):
    with Store.open(tmp_path / "data") as s:
        yield s


def test_an_idempotency_key_creates_one_campaign(store):
    rec, created = store.create_campaign_once(idempotency_key="k1", request_hash="h1", **FIELDS)
    again, created_again = store.create_campaign_once(idempotency_key="k1", request_hash="h1",
                                                      **FIELDS)
    assert created and not created_again and again.id == rec.id and rec.n_chunks == 3
    with pytest.raises(IdempotencyConflict, match="different request"):
        store.create_campaign_once(idempotency_key="k1", request_hash="h2", **FIELDS)
    other, created = store.create_campaign_once(idempotency_key="k2", request_hash="h1",
                                                **FIELDS)
    assert created and other.id != rec.id
    assert store.list_campaigns()[1] == 2


def test_concurrent_submissions_with_one_key_create_one_campaign(store):
    ids, errors = [], []

    def submit():
        try:
            ids.append(store.create_campaign_once(idempotency_key="same", request_hash="h1",
                                                  **FIELDS)[0].id)
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=submit) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(set(ids)) == 1 and store.list_campaigns()[1] == 1


def test_deleting_the_campaign_frees_its_key(store):
    rec, _ = store.create_campaign_once(idempotency_key="k", request_hash="h1", **FIELDS)
    store.delete_campaign(rec.id)
    new, created = store.create_campaign_once(idempotency_key="k", request_hash="h1", **FIELDS)
    assert created and new.id != rec.id


def test_keys_are_stored_hashed(store, tmp_path):
    store.create_campaign_once(idempotency_key="visible-key-text", request_hash="h1", **FIELDS)
    store.close()
    raw = (tmp_path / "data" / "campaigns.sqlite").read_bytes()
    wal = tmp_path / "data" / "campaigns.sqlite-wal"
    raw += wal.read_bytes() if wal.exists() else b""
    assert b"visible-key-text" not in raw


def test_claim_only_from_the_given_states(store):
    rec = store.create_campaign(**FIELDS)
    store.request_cancel(rec.id)  # queued -> cancelled
    with pytest.raises(InvalidTransition, match="'cancelled', not one of"):
        store.set_state(rec.id, "running", only_from=("queued",))
    assert store.get_campaign(rec.id).state == "cancelled"
    assert store.set_state(rec.id, "running", only_from=("cancelled",)).state == "running"


def test_uploaded_cases_are_named_by_the_store(store, tmp_path):
    cid = store.stage_case({".raw": b"raw data", ".dyr": b"dyr data"})
    assert len(cid) == 32
    rec = store.add_case(cid, name="grid", filename="../../evil name.RAW",
                         suffixes=[".raw", ".dyr"], size=16, info_json="{}")
    assert rec.companions == (".dyr",) and rec.filename == "../../evil name.RAW"
    assert store.case_path(cid) == tmp_path / "data" / "cases" / f"{cid}.raw"
    assert (tmp_path / "data" / "cases" / f"{cid}.dyr").read_bytes() == b"dyr data"
    assert [c.id for c in store.list_cases()] == [cid]
    with pytest.raises(NotFound):
        store.get_case("0" * 32)
    with pytest.raises(NotFound):
        store.case_path("../etc/passwd")
    other = store.stage_case({".json": b"{}"})
    store.discard_case(other, [".json"])
    assert not (tmp_path / "data" / "cases" / f"{other}.json").exists()


@pytest.mark.parametrize("suffix", ["json", ".JSON", "./x", ".toolongsuffix", "", ".a/b"])
def test_bad_suffixes_never_become_paths(suffix, tmp_path):
    with pytest.raises(ValueError, match="suffix"):
        validate_suffix(suffix)
    with pytest.raises(ValueError):
        case_file(tmp_path, "0" * 32, suffix)
    with pytest.raises(ValueError, match="case id"):
        case_file(tmp_path, "../x", ".json")


def test_case_ids_name_the_content(store, tmp_path):
    files = {".raw": b"raw data", ".dyr": b"dyr data"}
    cid = content_id(files)
    assert is_case_id(cid) and store.stage_case(files) == cid
    assert content_id({".raw": b"raw data", ".dyr": b"dyr data"}) == cid  # any store, any time
    assert content_id({".raw": b"raw data"}) != cid  # the companion counts
    assert content_id({".raw": b"raw datadyr data"}) != content_id({".raw": b"raw data",
                                                                     ".dyr": b"dyr data"})
    assert content_id({".json": b"raw data", ".dyr": b"dyr data"}) != cid  # so does the format
    assert content_id({".m": b"x", ".a": b"1", ".b": b"2"}) == content_id(
        {".m": b"x", ".b": b"2", ".a": b"1"})  # companions in any order; the main file first
    with pytest.raises(ValueError, match="suffix"):
        content_id({"raw": b"x"})
    store.add_case(cid, name="grid", filename="a.raw", suffixes=[".raw", ".dyr"], size=16,
                   info_json="{}")
    again = store.add_case(cid, name="other", filename="b.raw", suffixes=[".raw", ".dyr"],
                           size=16, info_json="{}")
    assert again.filename == "a.raw" and len(store.list_cases()) == 1


@pytest.mark.parametrize(("path", "expected"), [
    (f"/srv/gsc-data/cases/{'a' * 32}.raw", "a" * 32),
    (f"cases/{'0' * 32}.json", "0" * 32),
    (f"/srv/gsc-data/other/{'a' * 32}.raw", None),
    (f"/srv/cases/{'a' * 31}.raw", None),
    (f"/srv/cases/{'A' * 32}.raw", None),
    ("wscc9", None),
])
def test_the_id_in_a_stored_case_path(path, expected):
    assert id_of_case_file(path) == expected
