"""Benchmark: the study's fleets on ACTIVSg2000 after the loss of the largest infeed (issue 12).

Runs ``gsc simulate --case activsg2000 --renewables R --trip-largest --json`` (``R`` =
``--renewables``: ``gfl``, the 98 renewables as grid-following converters in voltage control,
by default; ``constant-power``: static injections, with which the synchronous base is
unstable, docs/models.md) with ``--replace synchronous`` (334 GSC converters) and, unless
``--skip-sm``, ``--replace none`` (334 sixth-order machines with the paper's DC1 + PSS2 +
TG1), each in a fresh process, and prints per run: the process's wall and CPU
time and peak RSS, the summary's ``wall_s`` (setup, eigen, simulation), the integration
counts, the event (MW lost, share of load) and the verdict. On a shared machine the wall time
also counts the time other processes held the cores; the CPU time is the comparable figure.

    python bench/bench_fleet.py [--t-end 20] [--skip-sm] [--renewables gfl|constant-power]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(replace: str, t_end: float, renewables: str = "gfl") -> dict:
    cmd = [sys.executable, "-m", "service.cli", "simulate", "--case", "activsg2000",
           "--replace", replace, "--renewables", renewables, "--trip-largest",
           "--t-end", str(t_end), "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    s = json.loads(proc.stdout)
    return {
        "replace": replace,
        "wall_s": wall,
        "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "peak_rss_mb": after.ru_maxrss / 1024,
        "summary_wall_s": s["wall_s"],
        "integration": s["integration"],
        "event": s["event"],
        "fleet": s["settings"]["fleet"],
        "stable": s["stable"],
        "max_real_eig": s["max_real_eig"],
        "active_limits": s["active_limits"],
        "failure_reason": s["failure_reason"],
        "criteria": s["criteria"],
        "metrics": s["metrics"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--skip-sm", action="store_true")
    ap.add_argument("--renewables", choices=("gfl", "constant-power"), default="gfl")
    args = ap.parse_args()
    for replace in ("synchronous",) + (() if args.skip_sm else ("none",)):
        print(json.dumps(run(replace, args.t_end, args.renewables), indent=1))


if __name__ == "__main__":
    main()
