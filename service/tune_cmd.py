"""``gsc tune``: minimise mu_ts subject to the stability criteria over a spec's ranges
(campaigns.tune: Optuna, one batch of realisations per generation on the dask cluster), every
generation a stored campaign in the data directory; writes ``tuning-<id>.json`` and
``tuning-<id>.html`` there."""

from __future__ import annotations

import json
import time
from pathlib import Path

from campaigns.orchestrate import connect, run_campaign, submit_campaign
from campaigns.report import write_report
from campaigns.tune import tune
from campaigns.tune_report import render_tuning
from service.campaign_cmd import DEFAULT_DIR, _cluster, _settings, _spec, _store
from service.errors import CLIError
from service.progress import bar as progress_bar
from service.progress import dask_log
from service.version import version


def add_tune_parser(sub) -> None:
    p = sub.add_parser("tune", help="minimise mu_ts subject to the stability criteria "
                       "(Optuna, batches of realisations on the cluster)",
                       description=__doc__.splitlines()[0])
    p.add_argument("spec", nargs="?", help="campaign spec file (YAML or JSON): its ranges")
    p.add_argument("--preset", help="a shipped spec instead of a file (e.g. vsm)")
    p.add_argument("--budget", type=int, required=True, metavar="N",
                   help="realisations to spend")
    p.add_argument("--batch", type=int, metavar="B",
                   help="realisations per generation (default: budget / 10, 8..256)")
    p.add_argument("--seed", type=int, metavar="S", help="random seed (optimiser and signs)")
    p.add_argument("--chunk-size", type=int, metavar="C", help="realisations per task")
    p.add_argument("--out", default=DEFAULT_DIR, metavar="DIR",
                   help=f"data directory (default {DEFAULT_DIR})")
    _cluster(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=cmd_tune, n=None, sampling=None)


def cmd_tune(args) -> int:
    if args.budget < 1:
        raise CLIError("--budget", f"must be >= 1, got {args.budget}")
    if args.batch is not None and args.batch < 1:
        raise CLIError("--batch", f"must be >= 1, got {args.batch}")
    spec = _spec(args)
    settings = _settings(args)
    store = _store(args)
    t0 = time.perf_counter()
    with dask_log(Path(args.out)), connect(settings) as client:

        def run(gen_spec):
            rec = submit_campaign(store, gen_spec, code_version=version())
            with progress_bar(args.quiet, gen_spec.name.rsplit(" ", 1)[-1]) as bar:
                return run_campaign(store, rec.id, client, progress=bar)

        def show(g) -> None:
            best = "none" if g["best_so_far"] is None else f"{g['best_so_far']:.4g}"
            print(f"generation {g['round'] + 1}: {g['n']} realisations, {g['stable']} stable; "
                  f"best stable mu_ts so far {best}")

        try:
            result = tune(store, spec, args.budget, run, batch=args.batch, on_generation=show)
        except ValueError as exc:
            raise CLIError(None, str(exc)) from None
    wall = time.perf_counter() - t0
    folder = Path(args.out)
    path = folder / f"tuning-{result['id']}.json"
    path.write_text(json.dumps(result, indent=2, allow_nan=False))
    html = write_report(folder / f"tuning-{result['id']}.html", render_tuning(store, spec, result))
    best = result["best"][0] if result["best"] else None
    print(f"tuning {result['id']}: {result['evaluated']} realisations, {result['stable']} stable; "
          + (f"best stable mu_ts {best['mu_ts']:.4g} (campaign {best['campaign']}, realisation "
             f"{best['index']})" if best else "no stable realisation") + f"; {wall:.1f} s")
    print(f"wrote {path} and {html}")
    return 0
