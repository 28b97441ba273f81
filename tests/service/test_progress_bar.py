"""service.progress.ProgressBar: the bar counts realisations simulated (chunks in flight
included), the counts text the stored verdicts."""

from __future__ import annotations

from campaigns.orchestrate import Progress
from service.progress import ProgressBar


def test_bar_moves_with_the_realisations_in_flight():
    with ProgressBar() as bar:
        bar(Progress(1000, 0, 0, 0, 0, 0, rate=50.0, eta_s=19.0, simulated=50))
        task = bar._progress.tasks[0]
        assert (task.total, task.completed) == (1000, 50)
        bar(Progress(1000, 0, 0, 0, 0, 0, rate=50.0, eta_s=17.0, simulated=150))
        assert bar._progress.tasks[0].completed == 150
        bar(Progress(1000, 1000, 900, 100, 7, 0, rate=60.0, eta_s=0.0))
        task = bar._progress.tasks[0]
        assert task.completed == 1000 and task.finished
        assert "stable  90.0%" in task.fields["counts"] and "(7 numeric)" in task.fields["counts"]
