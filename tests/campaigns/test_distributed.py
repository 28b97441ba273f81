"""A campaign on a real dask scheduler and two worker processes on loopback, one SIGKILLed.

The scheduler and the workers are started as subprocesses (``dask scheduler`` / ``dask worker``,
or ``python -m distributed.cli...`` where the console script is missing), each in its own
session so that the finalizer can kill its whole process group (a worker's nanny and its
worker process), whatever the test's outcome.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from campaigns.orchestrate import ClusterSettings, connect, run_campaign, submit_campaign
from campaigns.spec import spec_from_preset
from storage import Store

N = 512
START_TIMEOUT = 60.0  # s
WORKER_OPTIONS = [
    "--nthreads",
    "1",
    "--nworkers",
    "1",
    "--no-dashboard",
    "--host",
    "127.0.0.1",
    "--death-timeout",
    "60",
]


def _dask_command(role: str) -> list[str]:
    """``dask scheduler|worker`` next to this interpreter (or on PATH), else ``python -m``."""
    script = Path(sys.executable).with_name("dask")
    if not script.exists():
        found = shutil.which("dask")
        script = Path(found) if found else None
    if script is not None:
        return [str(script), role]
    return [sys.executable, "-m", f"distributed.cli.dask_{role}"]


def _start(cmd: list[str], log: Path, procs: list) -> subprocess.Popen:
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    procs.append(proc)
    return proc


def _kill_group(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


def _wait_for_address(sched_file: Path, proc: subprocess.Popen, log: Path) -> str:
    deadline = time.monotonic() + START_TIMEOUT
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"dask scheduler exited ({proc.returncode}):\n{log.read_text()}")
        try:
            return json.loads(sched_file.read_text())["address"]
        except (OSError, ValueError, KeyError):
            time.sleep(0.2)
    raise TimeoutError(f"no scheduler address in {sched_file}:\n{log.read_text()}")


@pytest.fixture
def dask_processes(tmp_path):
    """``(address, {"w0": Popen, "w1": Popen})``: a scheduler and two single-thread workers."""
    procs: list[subprocess.Popen] = []
    try:
        sched_file = tmp_path / "scheduler.json"
        sched_log = tmp_path / "scheduler.log"
        scheduler = _start(
            [
                *_dask_command("scheduler"),
                "--scheduler-file",
                str(sched_file),
                *[
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--dashboard-address",
                    "127.0.0.1:0",
                ],
            ],
            sched_log,
            procs,
        )
        address = _wait_for_address(sched_file, scheduler, sched_log)
        workers = {}
        for name in ("w0", "w1"):
            workers[name] = _start(
                [
                    *_dask_command("worker"),
                    "--scheduler-file",
                    str(sched_file),
                    "--name",
                    name,
                    "--local-directory",
                    str(tmp_path / name),
                    *WORKER_OPTIONS,
                ],
                tmp_path / f"{name}.log",
                procs,
            )
        yield address, workers
    finally:
        for proc in reversed(procs):
            _kill_group(proc)


def test_campaign_survives_a_sigkilled_worker(dask_processes, tmp_path):
    address, workers = dask_processes
    spec = spec_from_preset(
        "vsm", n_realisations=N, seed=5, chunk_size=64, simulation={"t_end": 2.0}
    )
    store = Store.open(tmp_path / "data")
    rec = submit_campaign(store, spec, code_version="test")
    killed = {}

    def kill_a_busy_worker(progress) -> None:
        """After the first chunk lands: SIGKILL a worker that has a chunk in flight."""
        if killed:
            return
        processing = client.processing()
        info = client.scheduler_info()["workers"]
        busy = [info[a]["name"] for a, keys in processing.items() if keys and a in info]
        name = busy[0] if busy else "w0"
        killed.update(name=name, busy=bool(busy), done=progress.done)
        os.killpg(workers[name].pid, signal.SIGKILL)

    with connect(ClusterSettings(scheduler=address)) as client:
        client.wait_for_workers(2, timeout=START_TIMEOUT)
        rec = run_campaign(store, rec.id, client, progress=kill_a_busy_worker)
        left = {w["name"] for w in client.scheduler_info()["workers"].values()}

    assert killed and killed["busy"] and killed["done"] < N  # killed mid-run, with work
    assert workers[killed["name"]].wait(timeout=10) == -signal.SIGKILL
    assert left == {"w0", "w1"} - {killed["name"]}
    assert rec.state == "completed" and rec.error is None
    assert (rec.done, rec.chunks_done, rec.chunks_failed) == (N, 8, 0)
    df = store.read_results(rec.id)
    assert len(df) == N and df["index"].is_unique and set(df["index"]) == set(range(N))
    assert rec.stable + rec.unstable + rec.failed == N
