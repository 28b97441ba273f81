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
