"""Progress of a chunk while it runs on a dask worker (the worker side of
:class:`campaigns.loop.ProgressReporter`).

A chunk is one batched simulation: its realisations finish together, at ``t_end``. While it
runs, :func:`campaigns.chunk.run_chunk` calls its ``on_progress`` after every time step with the
realisations simulated so far: those that failed or were screened out count whole, the others
by the share of ``t_end`` they have integrated. :class:`ChunkProgress` publishes that count as a
dask event (``Worker.log_event``) on the topic :data:`PROGRESS_TOPIC`, tagged with its run, at
most every ``min_interval_s``; the orchestrator subscribes to the topic once per client. One
topic for every run: the scheduler keeps a bounded log per topic and never drops a topic.
Imports nothing but the standard library at import time (workers load it with the task).
"""

from __future__ import annotations

import logging
import time

logger = logging.getLogger(__name__)

EVENT_S = 0.25  # s: at most one event per chunk per this interval
PROGRESS_TOPIC = "gsc-progress"


class ChunkProgress:
    """``on_progress`` for :func:`campaigns.chunk.run_chunk` that publishes
    ``{"run": run, "chunk": index, "simulated": n}`` on :data:`PROGRESS_TOPIC` (picklable)."""

    def __init__(self, run: str, index: int, min_interval_s: float = EVENT_S) -> None:
        self.run, self.index, self.min_interval_s = run, index, min_interval_s
        self._last = -float("inf")
        self._sent = -1

    def __call__(self, simulated: float) -> None:
        now = time.monotonic()
        n = int(simulated)
        if n <= self._sent or now - self._last < self.min_interval_s:
            return
        self._last, self._sent = now, n
        try:
            from distributed import get_worker

            get_worker().log_event(PROGRESS_TOPIC, {"run": self.run, "chunk": self.index,
                                                    "simulated": n})
        except ValueError:  # not in a worker (an in-process run): nobody listens
            pass
        except Exception:  # progress must never fail a chunk
            logger.debug("progress event of chunk %d not sent", self.index, exc_info=True)

    def __getstate__(self) -> dict:
        return {"run": self.run, "index": self.index, "min_interval_s": self.min_interval_s}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state)
