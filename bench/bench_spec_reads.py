"""Benchmark: what a reader of a stored campaign pays to learn its result columns.

A campaign on an uploaded PSS/E RAW case (ACTIVSg2000, 2000 buses, uploaded to a store in a
temporary folder). Before, every ``GET /campaigns/{id}/results`` ran ``load_spec`` on the
stored spec, whose validator loaded (parsed) the case to check it; now it reads the facts the
submission stored (:func:`campaigns.stored.campaign_facts`). Timed, in the same run:

- ``check``: parsing the stored spec and checking it against its case, the case read from the
  file each time (what each read cost before);
- ``facts``: the stored facts (one SQLite read; the spec is not even parsed);
- ``spec``: the stored spec as readers get it now (:func:`campaigns.stored.campaign_spec`:
  parsed once per process, the uploaded case's file bound).

Prints the median of each (ms) and the ratios check / facts and check / spec.

    python bench/bench_spec_reads.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import campaigns.spec as spec_mod
from campaigns.cases import upload_case
from campaigns.orchestrate import submit_campaign
from campaigns.spec import check_spec
from campaigns.stored import campaign_facts, campaign_spec
from service.api.settings import ServiceSettings
from service.api.submit import build_spec
from simcore.cases import builtin_case_path
from storage import Store


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(tmp)
        raw = builtin_case_path("activsg2000").read_bytes()
        up = upload_case(store, "ACTIVSg2000.raw", raw)
        body = {"name": "bench", "n_realisations": 64, "seed": 0,
                "grid": {"case": up.id},
                "parameters": [{"name": "M22", "low": 0.1, "high": 10.0}],
                "contingency": [{"type": "load_step", "bus": 1001, "p": 0.1, "q": 0.0}]}
        spec = build_spec(body, store, ServiceSettings(data_dir=tmp))
        rec = submit_campaign(store, spec, code_version="bench")

        def check() -> None:
            spec_mod._file_case.cache_clear()  # the file read each time, as before
            check_spec(campaign_spec(store, rec))

        results = {
            "check": _median_ms(check, args.repeat),
            "facts": _median_ms(lambda: campaign_facts(store, rec).filter_columns,
                                args.repeat * 20),
            "spec": _median_ms(lambda: campaign_spec(store, rec), args.repeat * 20),
        }
        store.close()
    for name, ms in results.items():
        print(f"{name:6s} {ms:10.3f} ms")
    print(f"ratio check/facts {results['check'] / results['facts']:.0f}x, "
          f"check/spec {results['check'] / results['spec']:.0f}x")


if __name__ == "__main__":
    main()
