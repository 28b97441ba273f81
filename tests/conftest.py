"""Shared fixtures: the built-in WSCC 9-bus case and its power flow (read-only, session-wide)."""

import pytest

from simcore.cases import load_case
from simcore.powerflow import solve_power_flow


@pytest.fixture(scope="session")
def case():
    return load_case("wscc9")


@pytest.fixture(scope="session")
def pf(case):
    return solve_power_flow(case)


WATCHDOG_S = 600.0  # no test comes near this; a hung one (e.g. a dask wait) ends the run instead


@pytest.fixture(autouse=True)
def _watchdog():
    """Fail fast instead of hanging: after WATCHDOG_S in one test, print every thread's stack
    and end the test process with exit code 3."""
    import faulthandler
    import os
    import sys
    import threading

    def expire() -> None:
        sys.stderr.write(f"\ntest watchdog: a test ran longer than {WATCHDOG_S:.0f} s\n")
        faulthandler.dump_traceback(all_threads=True)
        os._exit(3)

    timer = threading.Timer(WATCHDOG_S, expire)
    timer.daemon = True
    timer.start()
    yield
    timer.cancel()
