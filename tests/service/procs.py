"""Real processes for the service tests: a dask scheduler and workers on loopback, and the
service itself (``python -m service.cli serve``), each in its own session so that a finaliser
can kill its whole process group whatever the test's outcome."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT = 60.0  # s


def dask_command(role: str) -> list[str]:
    """``dask scheduler|worker`` next to this interpreter (or on PATH), else ``python -m``."""
    script = Path(sys.executable).with_name("dask")
    if not script.exists():
        found = shutil.which("dask")
        script = Path(found) if found else None
    if script is not None:
        return [str(script), role]
    return [sys.executable, "-m", f"distributed.cli.dask_{role}"]


def start(cmd: list[str], log: Path, procs: list, env: dict | None = None) -> subprocess.Popen:
    with open(log, "ab") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
                                start_new_session=True, env=env)
    procs.append(proc)
    return proc


def kill_group(proc: subprocess.Popen, sig: int = signal.SIGKILL) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, sig)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_cluster(folder: Path, procs: list, n_workers: int = 2) -> str:
    """A scheduler and ``n_workers`` single-thread workers; returns the scheduler address."""
    sched_file = folder / "scheduler.json"
    log = folder / "scheduler.log"
    scheduler = start([*dask_command("scheduler"), "--scheduler-file", str(sched_file),
                       "--host", "127.0.0.1", "--port", "0", "--no-dashboard"], log, procs)
    deadline = time.monotonic() + START_TIMEOUT
    while True:
        if scheduler.poll() is not None:
            raise RuntimeError(f"dask scheduler exited:\n{log.read_text()}")
        try:
            address = json.loads(sched_file.read_text())["address"]
            break
        except (OSError, ValueError, KeyError):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no scheduler address:\n{log.read_text()}") from None
            time.sleep(0.2)
    for i in range(n_workers):
        start([*dask_command("worker"), "--scheduler-file", str(sched_file), "--name", f"w{i}",
               "--local-directory", str(folder / f"w{i}"), "--nthreads", "1", "--nworkers", "1",
               "--no-dashboard", "--host", "127.0.0.1", "--death-timeout", "60"],
              folder / f"w{i}.log", procs)
    return address


def start_service(folder: Path, procs: list, *, port: int, data_dir: Path, scheduler: str,
                  api_key: str) -> subprocess.Popen:
    """``gsc serve`` as a subprocess; returns once ``/api/v1/health`` answers 200."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    log = folder / "service.log"
    proc = start([sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1",
                  "--port", str(port), "--data-dir", str(data_dir), "--scheduler", scheduler,
                  "--api-key", api_key], log, procs, env=env)
    url = f"http://127.0.0.1:{port}/api/v1/health"
    deadline = time.monotonic() + START_TIMEOUT
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"service exited ({proc.returncode}):\n{log.read_text()}")
        with contextlib.suppress(httpx.HTTPError):
            r = httpx.get(url, timeout=2.0)
            if r.status_code == 200 and r.json()["scheduler"]["workers"]:
                return proc
        if time.monotonic() > deadline:
            raise TimeoutError(f"service not healthy:\n{log.read_text()}")
        time.sleep(0.2)
