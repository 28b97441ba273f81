"""Fault injection: ``gsc serve`` (a subprocess) on a real dask scheduler and workers (processes
on loopback), its data directory on a small ext4 file system image of its own (loop-mounted
here: the tests need root, ``mkfs.ext4``, ``mount`` and ``chattr``, and are skipped without
them).

Each fault ends in the documented state, and afterwards every stored chunk is intact (its
Parquet file reads, its rows are its realisations) with no row duplicated:

- all chunks fail (``M`` = 1e308 everywhere): ``failed``, naming the first chunk's error;
- the database made unwritable mid-run (its files made immutable, ``chattr +i``: every write
  fails, even through the open descriptors): the campaign shows ``failed`` at once,
  ``/health`` is ``degraded``; once writable again the failure is stored, and a resume
  completes the table;
- the disk full mid-run (the file system filled up): ``failed`` with the error, then resumed;
- a worker-kill storm (every worker SIGKILLed, several times): the watchdog fails the campaign
  naming the missing workers, ``/health`` says no worker; with new workers a resume completes.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from storage import Store
from storage.parquet import chunk_path
from tests.service.procs import (
    ROOT,
    START_TIMEOUT,
    dask_command,
    free_port,
    kill_group,
    start,
)

KEY = "fault-test-key-0123456789"
AUTH = {"Authorization": f"Bearer {KEY}"}
# short coarse runs: the test is about bookkeeping, not dynamics
FAST = {"simulation": {"t_end": 1.5, "dt": 0.02}, "criteria": {"window_s": 0.5},
        "contingency": [{"type": "load_step", "time": 0.5}]}
NO_WORKERS_S = 3.0  # the watchdog's patience in these tests
IMAGE_MB = 48
N = 400  # realisations of the faulted campaigns (20 chunks)
TOOLS = ("mount", "umount", "mkfs.ext4", "chattr")


def _can_mount() -> bool:
    return os.geteuid() == 0 and all(shutil.which(t) for t in TOOLS)


pytestmark = pytest.mark.skipif(not _can_mount(), reason="needs root, " + ", ".join(TOOLS))


def _mount(path: Path, *options: str) -> None:
    subprocess.run(["mount", *options, str(path)], check=True, capture_output=True)


class Rig:
    """The scheduler, the workers, the service and its tmpfs data directory."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.data = folder / "data"
        self.data.mkdir()
        self.procs: list = []
        self.workers: list = []
        self.mounted = False
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}/api/v1"
        self.n_started = 0

    def up(self) -> None:
        image = self.folder / "data.ext4"
        with open(image, "wb") as f:
            f.truncate(IMAGE_MB * 2**20)
        subprocess.run(["mkfs.ext4", "-q", "-m", "0", str(image)], check=True,
                       capture_output=True)
        _mount(self.data, "-o", "loop", str(image))
        self.mounted = True
        self.sched_file = self.folder / "scheduler.json"
        start([*dask_command("scheduler"), "--scheduler-file", str(self.sched_file),
               "--host", "127.0.0.1", "--port", "0", "--no-dashboard"],
              self.folder / "scheduler.log", self.procs)
        deadline = time.monotonic() + START_TIMEOUT
        while not self.sched_file.exists() or "address" not in self.sched_file.read_text():
            assert time.monotonic() < deadline, "no scheduler"
            time.sleep(0.2)
        self.address = json.loads(self.sched_file.read_text())["address"]
        self.add_workers(2)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "GSC_NO_WORKERS_S": str(NO_WORKERS_S)}
        self.service = start([sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1",
                              "--port", str(self.port), "--data-dir", str(self.data),
                              "--scheduler", self.address, "--api-key", KEY],
                             self.folder / "service.log", self.procs, env=env)
        self.wait_health(lambda h: h["status"] == "ok")

    def add_workers(self, n: int) -> None:
        for _ in range(n):
            i = self.n_started
            self.n_started += 1
            self.workers.append(start(
                [*dask_command("worker"), "--scheduler-file", str(self.sched_file),
                 "--name", f"w{i}", "--local-directory", str(self.folder / f"w{i}"),
                 "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--host",
                 "127.0.0.1", "--death-timeout", "60"], self.folder / f"w{i}.log", self.procs))

    def down(self) -> None:
        for proc in reversed(self.procs):
            kill_group(proc)
        if self.mounted:
            self.database_writable(True)
            subprocess.run(["umount", "-d", str(self.data)], check=False, capture_output=True)

    def database_writable(self, writable: bool) -> None:
        """``chattr -i`` / ``+i`` on the database files (the immutable flag: even a descriptor
        open for writing gets EPERM)."""
        files = [str(p) for p in self.data.glob("campaigns.sqlite*") if not p.name.endswith("shm")]
        subprocess.run(["chattr", "-i" if writable else "+i", *files], check=True,
                       capture_output=True)

    # ------------------------------------------------------------------ HTTP
    def get(self, path: str, **kw) -> httpx.Response:
        return httpx.get(f"{self.base}{path}", headers=AUTH, timeout=30, **kw)

    def post(self, path: str, **kw) -> httpx.Response:
        return httpx.post(f"{self.base}{path}", headers=AUTH, timeout=30, **kw)

    def submit(self, name: str, n: int, chunk: int, **extra) -> str:
        body = {"preset": "vsm", "name": name, "n_realisations": n, "chunk_size": chunk,
                "seed": 5, **FAST, **extra}
        r = self.post("/campaigns", json=body)
        assert r.status_code == 202, r.text
        return r.json()["id"]

    def wait(self, cid: str, until, timeout: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout
        while True:
            body = self.get(f"/campaigns/{cid}").json()
            if until(body):
                return body
            assert time.monotonic() < deadline, body
            time.sleep(0.05)

    def wait_health(self, until, timeout: float = START_TIMEOUT) -> dict:
        deadline = time.monotonic() + timeout
        while True:
            if self.service.poll() is not None:
                raise RuntimeError((self.folder / "service.log").read_text()[-5000:])
            with contextlib.suppress(httpx.HTTPError, ValueError):
                h = httpx.get(f"{self.base}/health", headers=AUTH, timeout=5).json()
                if until(h):
                    return h
            assert time.monotonic() < deadline, "health never became as wanted"
            time.sleep(0.1)

    def resume_to_completion(self, cid: str, n: int) -> dict:
        r = self.post(f"/campaigns/{cid}/resume")
        assert r.status_code == 202 and r.json()["state"] in ("queued", "running"), r.text
        body = self.wait(cid, lambda b: b["state"] not in ("queued", "running"), 120)
        assert body["state"] == "completed" and body["counts"]["done"] == n, body
        return body


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    r = Rig(tmp_path_factory.mktemp("faults"))
    try:
        r.up()
        yield r
    finally:
        r.down()


def stored_chunks_intact(data: Path, cid: str) -> dict[int, int]:
    """Every ``done`` chunk's file holds exactly its realisations, no row is in two chunks;
    returns ``{chunk: file mtime}``."""
    with Store.open(data) as store:
        rec = store.get_campaign(cid)
        done = [c for c in store.get_chunks(cid) if c.state == "done"]
        df = store.read_results(cid)
        assert len(df) == rec.done == sum(c.rows for c in done)
        want = sorted(i for c in done for i in rec.chunk_range(c.index))
        assert sorted(df["index"]) == want if want else df.empty
        return {c.index: chunk_path(data, cid, c.index).stat().st_mtime_ns for c in done}


def the_table_is_whole(data: Path, cid: str, n: int, before: dict[int, int]) -> None:
    after = stored_chunks_intact(data, cid)
    with Store.open(data) as store:
        df = store.read_results(cid)
    assert len(df) == n and sorted(df["index"]) == list(range(n))
    for index, mtime in before.items():  # the chunks stored before the fault were kept
        assert after[index] == mtime, index


def test_all_chunks_fail_gives_failed_naming_the_first_error(rig):
    cid = rig.submit("all-fail", 40, 20, gsc={"M": [[1e308, 1e308], [1e308, 1e308]]})
    body = rig.wait(cid, lambda b: b["state"] not in ("queued", "running"))
    assert body["state"] == "failed", body
    assert body["counts"]["done"] == 0 and body["chunks"]["failed"] == 2
    assert body["error"].startswith("no chunk succeeded (2 failed); the first, chunk "), body
    assert len(body["error"]) > len("no chunk succeeded (2 failed); the first, chunk 0: ")
    assert stored_chunks_intact(rig.data, cid) == {}


def test_database_unwritable_mid_run(rig):
    n, chunk = N, 20
    cid = rig.submit("read-only", n, chunk)
    rig.wait(cid, lambda b: b["counts"]["done"] >= 2 * chunk)
    rig.database_writable(False)
    try:
        body = rig.wait(cid, lambda b: b["state"] == "failed", 30)
        assert "not stored yet" in body["error"] and "database" in body["error"], body
        h = rig.wait_health(lambda h: h["status"] == "degraded", 10)
        assert h["database"]["ok"] and h["database"]["writable"] is False, h
        assert any("does not take writes" in p for p in h["problems"]), h
        r = rig.post("/campaigns", json={"preset": "vsm", "n_realisations": 10, "seed": 1})
        assert r.status_code == 503 and "database" in r.text, r.text  # not a 500
    finally:
        rig.database_writable(True)
    body = rig.wait(cid, lambda b: b["state"] == "failed" and "not stored" not in b["error"], 20)
    assert "the database refused a write" in body["error"], body
    assert body["counts"]["done"] < n
    before = stored_chunks_intact(rig.data, cid)
    assert len(before) * chunk == body["counts"]["done"] > 0
    rig.wait_health(lambda h: h["status"] == "ok", 20)
    rig.resume_to_completion(cid, n)
    the_table_is_whole(rig.data, cid, n, before)


def test_full_disk_mid_run(rig):
    n, chunk = N, 20
    cid = rig.submit("disk-full", n, chunk)
    rig.wait(cid, lambda b: b["counts"]["done"] >= 2 * chunk)
    filler = rig.data / "filler.bin"
    with open(filler, "wb") as f, contextlib.suppress(OSError):  # every block, then ENOSPC
        st = os.statvfs(rig.data)
        os.posix_fallocate(f.fileno(), 0, st.f_bfree * st.f_frsize)
        block = b"\0" * 4096
        while True:
            f.write(block)
            f.flush()
    try:
        body = rig.wait(cid, lambda b: b["state"] == "failed", 30)
        assert "No space left on device" in body["error"] or "full" in body["error"], body
        h = rig.wait_health(lambda h: h["status"] == "degraded", 10)
        assert h["database"]["writable"] is False and "free" in h["database"]["detail"], h
    finally:
        filler.unlink()
    body = rig.wait(cid, lambda b: b["state"] == "failed" and "not stored" not in b["error"], 20)
    before = stored_chunks_intact(rig.data, cid)
    assert len(before) * chunk == body["counts"]["done"] > 0
    rig.wait_health(lambda h: h["status"] == "ok", 20)
    rig.resume_to_completion(cid, n)
    the_table_is_whole(rig.data, cid, n, before)


def test_worker_kill_storm(rig):
    n, chunk = N, 20
    cid = rig.submit("storm", n, chunk)
    rig.wait(cid, lambda b: b["counts"]["done"] >= 2 * chunk)
    kills = 0
    for round_ in range(2):  # every worker SIGKILLed; new ones come, and are killed too
        for proc in list(rig.workers):
            kill_group(proc)
            rig.workers.remove(proc)
            kills += 1
        if round_ == 0:
            rig.add_workers(2)
            rig.wait_health(lambda h: h["scheduler"]["workers"] == 2, 60)
    assert kills == 4 and not rig.workers
    body = rig.wait(cid, lambda b: b["state"] == "failed", 60)
    assert "no dask workers" in body["error"], body
    h = rig.wait_health(lambda h: h["status"] == "degraded", 10)
    assert h["scheduler"]["workers"] == 0 and "the dask cluster has no worker" in h["problems"]
    before = stored_chunks_intact(rig.data, cid)
    rig.add_workers(2)
    rig.wait_health(lambda h: h["status"] == "ok" and h["scheduler"]["workers"] == 2, 60)
    rig.resume_to_completion(cid, n)
    the_table_is_whole(rig.data, cid, n, before)
