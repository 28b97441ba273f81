"""storage.parquet: layout, round trip, atomic writes and crash safety on real files."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.dataset as ds
import pytest

from storage import parquet
from storage.parquet import InvalidCampaignIdError, ResultsError

ROOT = Path(__file__).resolve().parents[2]
CID = "0123456789abcdef0123456789abcdef"


def chunk_df(start: int, n: int, *, version: int = 0) -> pd.DataFrame:
    idx = np.arange(start, start + n)
    rng = np.random.default_rng(start + 1000 * version)
    ok = pd.array([None if i % 3 == 0 else bool(i % 2) for i in idx], dtype="boolean")
    return pd.DataFrame(
        {
            "index": idx[::-1].copy(),  # stored out of order on purpose
            "M22": rng.uniform(0.01, 100, n),
            "sign": np.where(idx % 2 == 0, 1, -1).astype("int8"),
            "crit_rho": ok[::-1],
            "verdict": ["stable" if i % 2 else "unstable" for i in idx[::-1]],
            "n_steps": pd.array([None if i == start else int(i) for i in idx[::-1]], dtype="Int64"),
            "version": version,
        }
    )


def test_layout_and_round_trip(tmp_path):
    a, b = chunk_df(0, 5), chunk_df(5, 5)
    path_b = parquet.write_chunk(tmp_path, CID, 1, b)
    path_a = parquet.write_chunk(tmp_path, CID, 0, a)
    assert path_a == tmp_path / "results" / CID / "chunk-000000.parquet"
    assert path_b == tmp_path / "results" / CID / "chunk-000001.parquet"
    assert sorted(p.name for p in (tmp_path / "results" / CID).iterdir()) == [
        "chunk-000000.parquet",
        "chunk-000001.parquet",
    ]
    got = parquet.read_results(tmp_path, CID)
    want = pd.concat([a, b]).sort_values("index").reset_index(drop=True)
    pd.testing.assert_frame_equal(got, want, check_dtype=True)
    assert got["crit_rho"].dtype == "boolean"
    assert got["crit_rho"].isna().sum() == want["crit_rho"].isna().sum() > 0
    assert got["n_steps"].dtype == "Int64"
    assert got["sign"].dtype == "int8"
    assert parquet.chunk_indices_on_disk(tmp_path, CID) == [0, 1]


def test_all_missing_boolean_chunk_keeps_its_dtype(tmp_path):
    a = chunk_df(0, 3)
    b = chunk_df(3, 3)
    b["crit_rho"] = pd.array([None] * 3, dtype="boolean")
    parquet.write_chunk(tmp_path, CID, 0, a)
    parquet.write_chunk(tmp_path, CID, 1, b)
    got = parquet.read_results(tmp_path, CID)
    assert got["crit_rho"].dtype == "boolean"
    assert got["crit_rho"].iloc[3:].isna().all()


def test_columns_filters_and_indices(tmp_path):
    for i in range(3):
        parquet.write_chunk(tmp_path, CID, i, chunk_df(4 * i, 4))
    sub = parquet.read_results(tmp_path, CID, columns=["verdict", "M22"])
    assert list(sub.columns) == ["verdict", "M22"]
    full = parquet.read_results(tmp_path, CID)
    pd.testing.assert_frame_equal(sub, full[["verdict", "M22"]])
    stable = parquet.read_results(tmp_path, CID, filters=[("verdict", "=", "stable")])
    assert (stable["verdict"] == "stable").all()
    assert list(stable["index"]) == [i for i in range(12) if i % 2]
    expr = parquet.read_results(tmp_path, CID, filters=ds.field("index") >= 10)
    assert list(expr["index"]) == [10, 11]
    only = parquet.read_results(tmp_path, CID, indices=[2, 0, 7])
    assert list(only["index"]) == [0, 1, 2, 3, 8, 9, 10, 11]
    with pytest.raises(ResultsError, match="'nope'"):
        parquet.read_results(tmp_path, CID, columns=["index", "nope"])


def test_no_results_gives_an_empty_frame(tmp_path):
    assert parquet.read_results(tmp_path, CID).empty
    assert list(parquet.read_results(tmp_path, CID, columns=["a", "b"]).columns) == ["a", "b"]
    assert parquet.chunk_indices_on_disk(tmp_path, CID) == []


def test_rewrite_replaces_a_chunk(tmp_path):
    parquet.write_chunk(tmp_path, CID, 0, chunk_df(0, 4, version=1))
    parquet.write_chunk(tmp_path, CID, 0, chunk_df(0, 4, version=2))
    got = parquet.read_results(tmp_path, CID)
    assert len(got) == 4
    assert (got["version"] == 2).all()


def test_failed_rename_leaves_no_chunk_and_no_tmp(tmp_path, monkeypatch):
    parquet.write_chunk(tmp_path, CID, 0, chunk_df(0, 4))

    def boom(src, dst):
        raise OSError("simulated crash before rename")

    with monkeypatch.context() as m:
        m.setattr(parquet.os, "replace", boom)
        with pytest.raises(OSError, match="simulated"):
            parquet.write_chunk(tmp_path, CID, 1, chunk_df(4, 4))
    folder = tmp_path / "results" / CID
    assert [p.name for p in folder.iterdir()] == ["chunk-000000.parquet"]
    assert list(parquet.read_results(tmp_path, CID)["index"]) == [0, 1, 2, 3]
    parquet.write_chunk(tmp_path, CID, 1, chunk_df(4, 4))  # the retry succeeds
    assert list(parquet.read_results(tmp_path, CID)["index"]) == list(range(8))


def _crash_writer(tmp_path: Path, index: int, version: int) -> None:
    """A process that writes chunk ``index`` and dies (os._exit) between write and rename."""
    script = textwrap.dedent(
        f"""
        import os, sys
        sys.path.insert(0, {str(ROOT)!r})
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from storage import parquet
        from test_parquet import chunk_df

        def die(src, dst):
            assert os.path.getsize(src) > 0
            print("DYING", flush=True)
            os._exit(1)

        parquet.os.replace = die
        parquet.write_chunk({str(tmp_path)!r}, {CID!r}, {index}, chunk_df(4 * {index}, 4,
                            version={version}))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert proc.returncode == 1, proc.stderr
    assert "DYING" in proc.stdout


def test_crash_between_write_and_rename(tmp_path):
    parquet.write_chunk(tmp_path, CID, 0, chunk_df(0, 4, version=1))
    _crash_writer(tmp_path, 1, version=1)  # a new chunk, crashed
    _crash_writer(tmp_path, 0, version=2)  # a rewrite of a stored chunk, crashed
    folder = tmp_path / "results" / CID
    tmps = sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))
    assert len(tmps) == 2
    assert all(t.startswith((".chunk-000000.", ".chunk-000001.")) for t in tmps)
    assert all(t.endswith(".parquet.tmp") for t in tmps)
    # The reader sees the stored chunk, unchanged, and nothing of the crashed writes.
    assert parquet.chunk_indices_on_disk(tmp_path, CID) == [0]
    got = parquet.read_results(tmp_path, CID)
    assert list(got["index"]) == [0, 1, 2, 3]
    assert (got["version"] == 1).all()
    # A later write of the same chunk succeeds and sweeps its stale temporary file.
    parquet.write_chunk(tmp_path, CID, 1, chunk_df(4, 4, version=3))
    assert list(parquet.read_results(tmp_path, CID)["index"]) == list(range(8))
    left = sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))
    assert len(left) == 1 and left[0].startswith(".chunk-000000.")


def test_garbage_and_truncated_tmp_files_are_ignored(tmp_path):
    parquet.write_chunk(tmp_path, CID, 0, chunk_df(0, 4))
    folder = tmp_path / "results" / CID
    good = (folder / "chunk-000000.parquet").read_bytes()
    (folder / ".chunk-000001.deadbeef.parquet.tmp").write_bytes(good[: len(good) // 2])
    (folder / ".chunk-000002.0badf00d.parquet.tmp").write_bytes(b"\x00garbage" * 100)
    (folder / ".chunk-000003.parquet.tmp").write_bytes(b"")
    (folder / "chunk-000004.parquet.tmp").write_bytes(b"PAR1")
    (folder / "notes.txt").write_text("not a chunk")
    assert parquet.chunk_indices_on_disk(tmp_path, CID) == [0]
    assert list(parquet.read_results(tmp_path, CID)["index"]) == [0, 1, 2, 3]
    parquet.write_chunk(tmp_path, CID, 1, chunk_df(4, 4))
    assert list(parquet.read_results(tmp_path, CID)["index"]) == list(range(8))


def test_a_corrupt_complete_file_is_an_error_not_data(tmp_path):
    parquet.write_chunk(tmp_path, CID, 0, chunk_df(0, 4))
    (tmp_path / "results" / CID / "chunk-000001.parquet").write_bytes(b"garbage")
    with pytest.raises(ResultsError, match="cannot read"):
        parquet.read_results(tmp_path, CID)


@pytest.mark.parametrize(
    "bad",
    [
        "",
        "..",
        "../x",
        "a/b",
        "/etc",
        "abc/../../x",
        "ABCDEF",
        "a.b",
        "a b",
        "ab\x00",
        "g" * 8,
        "a" * 65,
        123,
        None,
    ],
)
def test_ids_with_path_characters_are_rejected(tmp_path, bad):
    df = chunk_df(0, 2)
    calls = [
        lambda: parquet.write_chunk(tmp_path, bad, 0, df),
        lambda: parquet.read_results(tmp_path, bad),
        lambda: parquet.chunk_indices_on_disk(tmp_path, bad),
        lambda: parquet.delete_results(tmp_path, bad),
        lambda: parquet.export(tmp_path, bad, tmp_path / "out.csv"),
    ]
    for call in calls:
        with pytest.raises(InvalidCampaignIdError):
            call()
    assert not (tmp_path / "results").exists()
    assert not (tmp_path / "out.csv").exists()


@pytest.mark.parametrize("index", [-1, True, 1.0, "1"])
def test_bad_chunk_index_is_rejected(tmp_path, index):
    with pytest.raises(ValueError, match="chunk index"):
        parquet.write_chunk(tmp_path, CID, index, chunk_df(0, 2))


def test_chunk_needs_an_index_column(tmp_path):
    with pytest.raises(ValueError, match="'index'"):
        parquet.write_chunk(tmp_path, CID, 0, pd.DataFrame({"x": [1.0]}))


def test_export_csv_and_parquet(tmp_path):
    for i in range(2):
        parquet.write_chunk(tmp_path, CID, i, chunk_df(3 * i, 3))
    full = parquet.read_results(tmp_path, CID)
    out = tmp_path / "exports" / "run.csv"
    assert parquet.export(tmp_path, CID, out, "csv") == 6
    csv = pd.read_csv(out)
    assert list(csv.columns) == list(full.columns)
    assert list(csv["index"]) == list(range(6))
    np.testing.assert_allclose(csv["M22"], full["M22"])
    out_pq = tmp_path / "exports" / "run.parquet"
    assert parquet.export(tmp_path, CID, out_pq, format="parquet") == 6
    pd.testing.assert_frame_equal(pd.read_parquet(out_pq), full)
    assert sorted(os.listdir(out.parent)) == ["run.csv", "run.parquet"]  # no temporary files
    with pytest.raises(ValueError, match="format"):
        parquet.export(tmp_path, CID, tmp_path / "x.json", format="json")


def test_delete_results(tmp_path):
    parquet.write_chunk(tmp_path, CID, 0, chunk_df(0, 2))
    other = "ff" * 16
    parquet.write_chunk(tmp_path, other, 0, chunk_df(0, 2))
    assert parquet.delete_results(tmp_path, CID) is True
    assert not (tmp_path / "results" / CID).exists()
    assert parquet.delete_results(tmp_path, CID) is False
    assert parquet.chunk_indices_on_disk(tmp_path, other) == [0]
