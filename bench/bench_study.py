"""Benchmark: ``gsc study run`` end to end (default ``--case activsg2000``, t_end 20 s).

Runs the command in a fresh process and prints its wall and CPU time and peak RSS, then from
``study.json`` per scenario the run's wall times (setup, eigen, simulation) and the matching's
wall time and probe count, and the ratio of the study's wall time to the four runs alone (the
cost of the matching and the outputs). On a shared machine the CPU time is the comparable
figure.

    PYTHONPATH=. python bench/bench_study.py [--t-end 20] [-- extra gsc study run options]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="activsg2000")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("extra", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    extra = [a for a in args.extra if a != "--"]
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "service.cli", "study", "run", "--case", args.case,
               "--t-end", str(args.t_end), "--out", out, "--quiet", *extra]
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT,
                              check=False)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
        s = json.loads((Path(out) / "study.json").read_text())
    runs = {n: sum(sc["wall_s"].values()) for n, sc in s["scenarios"].items()}
    print(json.dumps({
        "case": args.case, "t_end": args.t_end, "wall_s": wall,
        "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "peak_rss_mb": after.ru_maxrss / 1024,
        "runs_wall_s": runs,
        "matching": {n: {"wall_s": sc["parameters"]["matching"].get("wall_s"),
                         "probes": sum(len(q["evaluations"]) for q in
                                       sc["parameters"]["matching"].get("searches", []))}
                     for n, sc in s["scenarios"].items() if n != "sm"},
        "ratio_study_to_runs": wall / sum(runs.values()),
        "table": s["table"],
    }, indent=1))


if __name__ == "__main__":
    main()
