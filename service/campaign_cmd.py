"""``gsc campaign``: run, resume, list, report and export Monte Carlo campaigns.

Everything of a campaign lives in one data directory (``--out DIR``, default ``gsc-campaign``):
``campaigns.sqlite`` (campaigns and chunk progress), ``results/<id>/chunk-*.parquet`` (one row per
realisation), and, after a run, ``report.html`` and ``summary.json`` of that campaign.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pydantic import ValidationError

from campaigns.orchestrate import (
    ClusterSettings,
    connect,
    run_campaign,
    submit_campaign,
)
from campaigns.products import campaign_report, campaign_summary
from campaigns.refine_submit import submit_refinement
from campaigns.region_check import DEFAULT_CHECK_N, DEFAULT_ROUNDS, check_region
from campaigns.report import write_report
from campaigns.spec import (
    CampaignSpec,
    SpecError,
    format_validation_error,
    load_spec,
    merge_fields,
    preset_spec_names,
    spec_from_preset,
)
from campaigns.stored import campaign_spec
from service.errors import CLIError
from service.progress import bar as progress_bar
from service.progress import dask_log
from service.version import version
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
    run.add_argument("--sampling", choices=("random", "sobol", "lhs", "saltelli"),
                     help="sampling.method (saltelli: the design of the Sobol' indices, "
                     "N * (d + 2) realisations with N a power of 2)")
    run.add_argument("--dual-sign", type=int, choices=(1, -1),
                     help="gsc.dual_sign: sign of p_o - p in a dual converter's voltage row "
                     "(docs/model.md; default +1)")
    run.add_argument("--verify", type=int, default=0, metavar="N",
                     help="then check the recommended region on N fresh realisations drawn in "
                     f"it, as a linked campaign (e.g. {DEFAULT_CHECK_N}; default 0: no check, "
                     "`gsc campaign verify` does it later)")
    _cluster(run)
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

    ver = csub.add_parser("verify", help="check a campaign's recommended region on fresh "
                          "realisations drawn in it (a linked campaign)")
    ver.add_argument("id", nargs="?", help="campaign id (default: the latest that is not "
                     "itself a check)")
    ver.add_argument("--n", type=int, default=DEFAULT_CHECK_N, metavar="N",
                     help=f"realisations drawn in the region per round (default "
                     f"{DEFAULT_CHECK_N})")
    ver.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS, metavar="R",
                     help="at most R rounds: while a check falls short, find the region again "
                     f"from all results and check it again (default {DEFAULT_ROUNDS})")
    _cluster(ver)
    _out(ver)
    ver.add_argument("--quiet", action="store_true", help="no progress bar")
    ver.set_defaults(handler=cmd_verify)

    ref = csub.add_parser("refine", help="a linked campaign of N realisations concentrated "
                          "where a campaign is stable or undecided (importance weighted)")
    ref.add_argument("id", nargs="?", help="campaign id (default: the latest that is not "
                     "itself derived)")
    ref.add_argument("--n", type=int, required=True, metavar="N", help="realisations")
    ref.add_argument("--share", type=float, default=0.5, metavar="S",
                     help="share drawn inside the focus box, in (0, 1) (default 0.5)")
    _cluster(ref)
    _out(ref)
    ref.add_argument("--quiet", action="store_true", help="no progress bar")
    ref.set_defaults(handler=cmd_refine)

    exp = csub.add_parser("export", help="the results table as one CSV or Parquet file")
    exp.add_argument("id", nargs="?", help="campaign id (default: the latest)")
    exp.add_argument("--format", choices=("csv", "parquet"), default="csv")
    exp.add_argument("--to", metavar="PATH", help="output file (default: DIR/results.<format>)")
    _out(exp)
    exp.set_defaults(handler=cmd_export)


def _cluster(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="K",
                       help="embedded cluster of K worker processes (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDR",
                       help="an existing dask scheduler, e.g. tcp://host:8786 "
                       "(default: $GSC_SCHEDULER, else an embedded cluster)")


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
    if args.sampling:
        overrides["sampling"] = {"method": args.sampling}
    if getattr(args, "dual_sign", None) is not None:
        overrides["gsc"] = {"dual_sign": args.dual_sign}
    try:
        if args.preset:
            return spec_from_preset(args.preset, **overrides)
        spec = load_spec(Path(args.spec))
        if overrides:
            return CampaignSpec.model_validate(merge_fields(spec.model_dump(mode="json"),
                                                            overrides))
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


def _counts_line(rec: CampaignRecord) -> str:
    """Counts in the one meaning used everywhere: unstable includes numerical failures."""
    return (f"{rec.done}/{rec.total} realisations, {rec.stable} stable, "
            f"{rec.unstable + rec.failed} unstable (of which {rec.failed} numerical failures), "
            f"{rec.chunks_failed} failed chunks")


def _settings(args) -> ClusterSettings:
    try:
        return ClusterSettings.from_env(scheduler=args.scheduler, workers=args.workers)
    except ValueError as exc:
        raise CLIError("--workers", str(exc)) from None


def cmd_run(args) -> int:
    if args.verify < 0:
        raise CLIError("--verify", f"must be >= 0, got {args.verify}")
    settings = _settings(args)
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
        rec = submit_campaign(store, spec, code_version=version())
        print(f"campaign {rec.id} ({rec.name}): {rec.total} realisations in {rec.n_chunks} "
              f"chunks, data in {store.data_dir}")
    t0 = time.perf_counter()
    with dask_log(Path(args.out)), connect(settings) as client:
        with progress_bar(args.quiet) as bar:
            rec = run_campaign(store, rec.id, client, progress=bar)
        wall = time.perf_counter() - t0
        print(f"{rec.state}: {_counts_line(rec)}; {wall:.1f} s")
        derived = campaign_spec(store, rec).origin is not None
        if rec.state == "completed" and args.verify and not derived:
            _verify(store, rec, client, args.verify, args.quiet)
        elif rec.state == "completed" and not derived:
            print(f"check the recommended region with: gsc campaign verify {rec.id} "
                  f"--out {args.out}")
    if rec.done:
        _write_outputs(store, rec, Path(args.out), wall)
    return 0 if rec.state == "completed" else 1


def _verify(store: Store, rec: CampaignRecord, client, n: int, quiet: bool,
            rounds: int = DEFAULT_ROUNDS) -> None:
    def report(done: CampaignRecord) -> None:
        share = done.stable / done.done if done.done else float("nan")
        print(f"region check {done.id} ({done.name}): {done.state}: {_counts_line(done)}; "
              f"verified stable share {share:.1%}")

    with progress_bar(quiet, "region checks") as bar:
        checks = check_region(store, rec, client, n, code_version=version(), rounds=rounds,
                              progress=bar, on_round=report)
    if not checks:
        print("recommended region: none found (no box reaches the target stable share)")


def _latest_original(store: Store) -> CampaignRecord:
    """The latest campaign that is not itself derived (a region check, a refinement)."""
    rows, _ = store.list_campaigns(limit=1000)
    for r in rows:
        if json.loads(r.spec_json).get("origin") is None:
            return r
    raise CLIError("--out", f"no campaign in {store.data_dir}")


def cmd_verify(args) -> int:
    if args.n < 1:
        raise CLIError("--n", f"must be >= 1, got {args.n}")
    if args.rounds < 1:
        raise CLIError("--rounds", f"must be >= 1, got {args.rounds}")
    settings = _settings(args)
    store = _store(args)
    rec = _pick(store, args.id) if args.id else _latest_original(store)
    if not rec.done:
        raise CLIError("id", f"campaign {rec.id} has no finished chunk yet")
    if campaign_spec(store, rec).origin is not None:
        raise CLIError("id", f"campaign {rec.id} is itself a derived campaign; verify the "
                       "campaign it was made from")
    with dask_log(Path(args.out)), connect(settings) as client:
        _verify(store, rec, client, args.n, args.quiet, args.rounds)
    _write_outputs(store, rec, Path(args.out), None)
    return 0


def _write_outputs(store: Store, rec: CampaignRecord, folder: Path, wall: float | None) -> None:
    summary = campaign_summary(store, rec)
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    write_report(folder / "report.html", campaign_report(store, rec, wall, summary=summary))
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


def cmd_refine(args) -> int:
    if args.n < 1:
        raise CLIError("--n", f"must be >= 1, got {args.n}")
    if not 0 < args.share < 1:
        raise CLIError("--share", f"must be in (0, 1), got {args.share}")
    settings = _settings(args)
    store = _store(args)
    rec = _pick(store, args.id) if args.id else _latest_original(store)
    if not rec.done:
        raise CLIError("id", f"campaign {rec.id} has no finished chunk yet")
    try:
        new = submit_refinement(store, rec, args.n, share=args.share, code_version=version())
    except ValueError as exc:
        raise CLIError("id", f"campaign {rec.id}: {exc}") from None
    print(f"campaign {new.id} ({new.name}): {new.total} realisations refining {rec.id}, "
          f"data in {store.data_dir}")
    t0 = time.perf_counter()
    with dask_log(Path(args.out)), connect(settings) as client, \
            progress_bar(args.quiet) as bar:
        new = run_campaign(store, new.id, client, progress=bar)
    wall = time.perf_counter() - t0
    print(f"{new.state}: {_counts_line(new)}; {wall:.1f} s")
    if new.done:
        w = campaign_summary(store, new)["weighted"]
        print(f"unstable rate for the original ranges (importance weighted): "
              f"{w['unstable_rate']:.1%} (95 % CI {w['ci_low']:.1%} - {w['ci_high']:.1%}, "
              f"n_eff {w['n_eff']:.0f}); unweighted {w['unweighted_unstable_rate']:.1%}")
        _write_outputs(store, new, Path(args.out), wall)
    return 0 if new.state == "completed" else 1


def cmd_export(args) -> int:
    store = _store(args)
    rec = _pick(store, args.id)
    path = Path(args.to) if args.to else Path(args.out) / f"results.{args.format}"
    n = store.export(rec.id, path, format=args.format)
    print(f"wrote {n} rows to {path}")
    return 0
