"""What every dask worker that runs our chunks gets at start (a ``WorkerPlugin``, registered by
:func:`campaigns.orchestrate.connect`, also on workers that join later or are restarted).

dask puts each worker's scratch folder (its ``local_directory``) first on ``sys.path`` and keeps
its spill-to-disk files in a folder named ``storage`` there: a namespace package that would
shadow our ``storage`` package (with an editable install, whose finder comes after the path
finder, it does). :class:`ScratchOffPath` takes the scratch folder off ``sys.path``, so nothing in
it is ever imported; we never ``upload_file``, the one dask feature that relies on it.
"""

from __future__ import annotations

import sys

from distributed import WorkerPlugin

PLUGIN_NAME = "gsc-scratch-off-path"


class ScratchOffPath(WorkerPlugin):
    """Removes the worker's ``local_directory`` from ``sys.path`` at setup."""

    name = PLUGIN_NAME

    def setup(self, worker) -> None:
        scratch = str(worker.local_directory)
        sys.path[:] = [p for p in sys.path if p != scratch]
