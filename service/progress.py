"""What the command line shows while campaigns run: a rich progress bar on stderr (done/total,
stable share, numerical failures, realisations/s, elapsed and ETA), and the dask log lines
(port in use, nanny restarts, worker warnings) kept out of it, in ``dask.log`` in the data
directory.

The bar counts realisations: it moves while a chunk runs (``Progress.simulated``: a chunk's
realisations count by the share of ``t_end`` integrated, those that failed or were screened out
whole, published by the workers), and the stable share and the unstable counts move when a
chunk is stored (verdicts are known then).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from campaigns.orchestrate import Progress as CampaignProgress

__all__ = ["DASK_LOG", "ProgressBar", "dask_log"]

DASK_LOG = "dask.log"
_LOGGERS = ("distributed", "dask", "tornado", "py.warnings")


class ProgressBar:
    """A callable for ``run_campaign(progress=...)``; use as a context manager (one bar per
    campaign run)."""

    def __init__(self, label: str = "realisations") -> None:
        self._progress = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TaskProgressColumn(), TextColumn("{task.fields[counts]}"),
            TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), TextColumn("ETA"),
            TimeRemainingColumn(), console=Console(stderr=True), refresh_per_second=4)
        self._label = label
        self._task = None

    def __enter__(self) -> ProgressBar:
        self._progress.start()
        return self

    def __exit__(self, *exc) -> None:
        self._progress.stop()

    def __call__(self, p: CampaignProgress) -> None:
        share = p.stable / p.done if p.done else 0.0
        fields = {"counts": f"stable {share:6.1%}, {p.unstable + p.failed} unstable "
                            f"({p.failed} numeric)",
                  "rate": f"{p.rate:7.1f}/s"}
        if self._task is None:
            self._task = self._progress.add_task(self._label, total=p.total, **fields)
        self._progress.update(self._task, completed=p.simulated, **fields)


@contextmanager
def bar(quiet: bool, label: str = "realisations") -> Iterator[ProgressBar | None]:
    """A :class:`ProgressBar`, or ``None`` with ``quiet``."""
    if quiet:
        yield None
        return
    with ProgressBar(label) as b:
        yield b


@contextmanager
def dask_log(folder: Path) -> Iterator[Path]:
    """Send the dask/distributed log records and Python warnings to ``folder/dask.log`` (and
    not to the terminal) for the duration."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / DASK_LOG
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    saved = []
    for name in _LOGGERS:
        log = logging.getLogger(name)
        saved.append((log, log.handlers[:], log.propagate))
        log.handlers = [handler]
        log.propagate = False
    logging.captureWarnings(True)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            yield path
    finally:
        logging.captureWarnings(False)
        for log, handlers, propagate in saved:
            log.handlers, log.propagate = handlers, propagate
        handler.close()
