"""Every route declares its access and the services through the aliases of service.api.deps
(``ReadAccess`` / ``WriteAccess``, ``ServicesDep``), never its own ``Depends(...)``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from fastapi.routing import APIRoute

from service.api import (
    routes_campaigns,
    routes_dashboard,
    routes_events,
    routes_misc,
    routes_refine,
    routes_results,
    routes_tunings,
)
from service.api.auth import read_access, write_access
from service.api.deps import services

ROUTERS = (routes_campaigns, routes_events, routes_results, routes_misc, routes_dashboard,
           routes_refine, routes_tunings)
PUBLIC = {"/health"}  # the one route without a key check
ROUTES = [(m.__name__.rsplit(".", 1)[1], r) for m in ROUTERS for r in m.router.routes
          if isinstance(r, APIRoute)]


def test_the_routers_are_all_listed():
    found = {p.stem for p in Path(routes_misc.__file__).parent.glob("routes_*.py")}
    assert found == {m.__name__.rsplit(".", 1)[1] for m in ROUTERS}


@pytest.mark.parametrize("route", [r for _, r in ROUTES],
                         ids=[f"{m}:{sorted(r.methods)[0]} {r.path}" for m, r in ROUTES])
def test_each_route_checks_access_first(route):
    calls = [d.call for d in route.dependant.dependencies]
    if route.path in PUBLIC:
        assert calls == []
        return
    access = [c for c in calls if c in (read_access, write_access)]
    assert len(access) == 1 and calls[0] is access[0]  # 401/403 before 503
    if route.methods & {"POST", "PUT", "PATCH", "DELETE"}:
        assert access == [write_access]
    assert calls.count(services) <= 1


@pytest.mark.parametrize("module", ROUTERS, ids=lambda m: m.__name__)
def test_routes_use_the_aliases(module):
    tree = ast.parse(Path(module.__file__).read_text())
    spelled = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call)
               and isinstance(n.func, ast.Name) and n.func.id == "Depends"]
    assert spelled == [], f"Depends(...) at lines {spelled}: use service.api.deps' aliases"
