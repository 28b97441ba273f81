"""``gsc campaign``: run, resume, list, report and export Monte Carlo campaigns.

Everything of a campaign lives in one data directory (``--out DIR``, default ``gsc-campaign``):
``campaigns.sqlite`` (campaigns and chunk progress), ``results/<id>/chunk-*.parquet`` (one row per
realisation), and, after a run, ``report.html`` and ``summary.json`` of that campaign.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pydantic import ValidationError

from campaigns.orchestrate import (
    ClusterSettings,
    Progress,
    connect,
    run_campaign,
    submit_campaign,
)
from campaigns.products import campaign_report, campaign_summary
from campaigns.report import write_report
from campaigns.spec import (
    CampaignSpec,
    SpecError,
    format_validation_error,
    load_spec,
    preset_spec_names,
    spec_from_preset,
)
from service.errors import CLIError
from storage import Store
from storage.repository import CampaignRecord, NotFound

DEFAULT_DIR = "gsc-campaign"
RESUMABLE = ("running", "cancelling", "cancelled", "failed", "queued")


def add_campaign_parser(sub) -> None:
    camp = sub.add_parser("campaign", help="Monte Carlo campaigns over GSC parameters",
                          description=__doc__.splitlines()[0])
    csub = camp.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    run = csub.add_parser("run", help="run a campaign (a spec file or a preset)")
    run.add_argument("spec", nargs="?", help="campaign spec file (YAML or JSON)")
    run.add_argument("--preset", choices=preset_spec_names(),
                     help="one of the paper's four studies instead of a spec file")
    run.add_argument("--n", type=int, metavar="N", help="number of realisations")
    run.add_argument("--seed", type=int, metavar="S", help="random seed")
    run.add_argument("--chunk-size", type=int, metavar="C", help="realisations per task")
    where = run.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="K",
                       help="embedded cluster of K worker processes (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDR",
                       help="an existing dask scheduler, e.g. tcp://host:8786 "
                       "(default: $GSC_SCHEDULER, else an embedded cluster)")
    run.add_argument("--resume", nargs="?", const="latest", metavar="ID",
                     help="finish an interrupted campaign (default: the latest unfinished one)")
    _out(run)
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.set_defaults(handler=cmd_run)

    lst = csub.add_parser("list", help="the campaigns in the data directory")
    _out(lst)
    lst.set_defaults(handler=cmd_list)

    rep = csub.add_parser("report", help="write report.html and summary.json of a campaign")
    rep.add_argument("id", nargs="?", help="campaign id (default: the latest)")
    _out(rep)
    rep.set_defaults(handler=cmd_report)

    exp = csub.add_parser("export", help="the results table as one CSV or Parquet file")
    exp.add_argument("id", nargs="?", help="campaign id (default: the latest)")
    exp.add_argument("--format", choices=("csv", "parquet"), default="csv")
    exp.add_argument("--to", metavar="PATH", help="output file (default: DIR/results.<format>)")
    _out(exp)
    exp.set_defaults(handler=cmd_export)


def _out(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default=DEFAULT_DIR, metavar="DIR",
                   help=f"data directory of the campaigns (default {DEFAULT_DIR})")


def _spec(args) -> CampaignSpec:
    if bool(args.spec) == bool(args.preset):
        raise CLIError("--preset", "give either a spec file or --preset NAME (one of them)")
    overrides = {}
    for key, opt in (("n_realisations", "n"), ("seed", "seed"), ("chunk_size", "chunk_size")):
        value = getattr(args, opt)
        if value is not None:
            overrides[key] = value
    try:
        if args.preset:
            return spec_from_preset(args.preset, **overrides)
        spec = load_spec(Path(args.spec))
        if overrides:
            return CampaignSpec.model_validate({**spec.model_dump(mode="json"), **overrides})
        return spec
    except ValidationError as exc:
        raise CLIError(None, "invalid campaign spec: " + "; ".join(
            format_validation_error(exc).splitlines())) from None
    except SpecError as exc:
        raise CLIError(None, str(exc)) from None


def _store(args) -> Store:
    return Store.open(Path(args.out))


def _pick(store: Store, wanted: str | None, states=None) -> CampaignRecord:
    """Campaign ``wanted`` (an id), or the latest one (optionally in ``states``)."""
    if wanted and wanted != "latest":
        try:
            return store.get_campaign(wanted)
        except (NotFound, ValueError) as exc:
            raise CLIError("id", str(exc)) from None
    rows, _ = store.list_campaigns(state=list(states) if states else None, limit=1)
    if not rows:
        what = "unfinished campaign" if states else "campaign"
        raise CLIError("--out", f"no {what} in {store.data_dir}")
    return rows[0]


def _bar(p: Progress) -> None:
    share = p.stable / p.done if p.done else 0.0
    eta = f"{p.eta_s:6.0f} s" if p.eta_s is not None else "     ?"
    sys.stderr.write(f"\r  {p.done:>7d}/{p.total:<7d} {p.done / p.total:6.1%}  stable "
                     f"{share:6.1%}  {p.rate:7.1f} realisations/s  ETA {eta}")
    sys.stderr.flush()


def cmd_run(args) -> int:
    try:
        settings = ClusterSettings.from_env(scheduler=args.scheduler, workers=args.workers)
    except ValueError as exc:
        raise CLIError("--workers", str(exc)) from None
    store = _store(args)
    if args.resume:
        rec = _pick(store, args.resume, RESUMABLE)
        if rec.state == "completed":
            raise CLIError("--resume", f"campaign {rec.id} is already completed")
        if rec.state in ("failed", "cancelled"):  # its given-up chunks run again
            rec = store.reopen_campaign(rec.id)
        print(f"resuming campaign {rec.id} ({rec.name}): {rec.done}/{rec.total} done")
    else:
        spec = _spec(args)
        from service.cli import version

        rec = submit_campaign(store, spec, code_version=version())
        print(f"campaign {rec.id} ({rec.name}): {rec.total} realisations in {rec.n_chunks} "
              f"chunks, data in {store.data_dir}")
    t0 = time.perf_counter()
    with connect(settings) as client:
        rec = run_campaign(store, rec.id, client, progress=None if args.quiet else _bar)
    if not args.quiet:
        sys.stderr.write("\n")
    wall = time.perf_counter() - t0
    print(f"{rec.state}: {rec.done}/{rec.total} realisations, {rec.stable} stable, "
          f"{rec.unstable} unstable, {rec.failed} numerical failures, "
          f"{rec.chunks_failed} failed chunks; {wall:.1f} s")
    if rec.done:
        _write_outputs(store, rec, Path(args.out), wall)
    return 0 if rec.state == "completed" else 1


def _write_outputs(store: Store, rec: CampaignRecord, folder: Path, wall: float | None) -> None:
    summary = campaign_summary(store, rec)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    write_report(folder / "report.html", campaign_report(store, rec, wall))
    print(f"wrote {folder / 'report.html'} and {folder / 'summary.json'}")


def cmd_list(args) -> int:
    rows, count = _store(args).list_campaigns(limit=1000)
    print(f"{count} campaign(s) in {args.out}")
    for r in rows:
        print(f"  {r.id}  {r.name:20s} {r.state:10s} {r.done:>7d}/{r.total:<7d} "
              f"stable {r.stable:>7d}  created {r.created_at:%Y-%m-%d %H:%M}")
    return 0


def cmd_report(args) -> int:
    store = _store(args)
    rec = _pick(store, args.id)
    if not rec.done:
        raise CLIError("id", f"campaign {rec.id} has no finished chunk yet")
    _write_outputs(store, rec, Path(args.out), None)
    return 0


def cmd_export(args) -> int:
    store = _store(args)
    rec = _pick(store, args.id)
    path = Path(args.to) if args.to else Path(args.out) / f"results.{args.format}"
    n = store.export(rec.id, path, format=args.format)
    print(f"wrote {n} rows to {path}")
    return 0
