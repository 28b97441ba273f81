"""``gsc serve``: the campaign service (REST API under ``/api/v1``) on uvicorn.

Options override the ``GSC_*`` environment (see :mod:`service.api.settings`); the defaults
are an embedded dask ``LocalCluster`` and SQLite + Parquet under ``--data-dir``.
"""

from __future__ import annotations

import argparse
import logging

from pydantic import ValidationError

from service.errors import CLIError

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000


def add_serve_parser(sub) -> None:
    p = sub.add_parser("serve", help="run the campaign service (REST API, dask cluster)",
                       description="Run the campaign service: the REST API under /api/v1 on "
                       "uvicorn, campaigns on a dask cluster, data under --data-dir.")
    p.add_argument("--host", default=DEFAULT_HOST, metavar="H",
                   help=f"address to listen on (default {DEFAULT_HOST})")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, metavar="P",
                   help=f"port (default {DEFAULT_PORT})")
    p.add_argument("--data-dir", metavar="DIR",
                   help="SQLite database and Parquet results (default: $GSC_DATA_DIR, else "
                        "gsc-data)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDR",
                       help="an existing dask scheduler, e.g. tcp://host:8786 (default: "
                            "$GSC_SCHEDULER, else an embedded cluster)")
    where.add_argument("--workers", type=int, metavar="N",
                       help="embedded cluster of N worker processes (default: one per core)")
    p.add_argument("--api-key", action="append", metavar="KEY", default=[],
                   help="an API key with the write role (repeatable; visible in ps: prefer "
                        "--api-key-file or $GSC_API_KEYS)")
    p.add_argument("--api-key-file", metavar="PATH",
                   help="a file of API keys, KEY or KEY:ROLE (ROLE write or read), one per line "
                        "or comma-separated, # comments (default: $GSC_API_KEY_FILE)")
    p.set_defaults(handler=run)


def settings_from_args(args: argparse.Namespace):
    """The service settings: environment first, then the options given."""
    from service.api.settings import ServiceSettings

    if not 1 <= args.port <= 65535:
        raise CLIError("--port", f"must be in 1..65535, got {args.port}")
    if args.workers is not None and args.workers < 1:
        raise CLIError("--workers", f"must be >= 1, got {args.workers}")
    update: dict = {}
    if args.data_dir:
        update["data_dir"] = args.data_dir
    if args.scheduler:
        update |= {"scheduler": args.scheduler, "workers": None}
    if args.workers is not None:
        update |= {"workers": args.workers, "scheduler": None}
    if args.api_key_file:
        update["api_key_file"] = args.api_key_file
    try:
        settings = ServiceSettings(**update)  # arguments first, then the environment
    except ValidationError as exc:
        err = exc.errors()[0]
        field = str(err["loc"][0]) if err["loc"] else ""
        msg = err["msg"].removeprefix("Value error, ")
        if field == "api_key_file" and args.api_key_file:
            raise CLIError("--api-key-file", msg) from None
        name = "GSC_" + field.upper() if field else "GSC_*"
        raise CLIError(None, f"environment {name}: {msg}") from None
    for key in args.api_key:
        try:
            settings = settings.with_key(key)
        except ValueError:
            raise CLIError("--api-key", "a key must be non-empty, without white space") from None
    return settings


def check_data_dir(data_dir) -> None:
    """The data directory opens and takes writes, else one line naming it and why (exit 2)."""
    from storage import DatabaseUnavailable, Store

    try:
        with Store.open(data_dir) as store:
            status = store.write_status()
    except DatabaseUnavailable as exc:
        raise CLIError("--data-dir", str(exc)) from None
    if not status.ok:
        raise CLIError("--data-dir", f"{data_dir}: {status.detail}")


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from service.api.app import create_app

    settings = settings_from_args(args)
    check_data_dir(settings.data_dir)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s "
                        "%(message)s")
    uvicorn.run(create_app(settings), host=args.host, port=args.port, log_level="info")
    return 0
