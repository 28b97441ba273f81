"""docs/service.md documents every route of the REST app: each ``METHOD /path`` of the OpenAPI
document (prefix ``/api/v1`` dropped, path parameters written ``{id}`` as the page does)."""

from __future__ import annotations

import re
from pathlib import Path

from service.api.app import create_app
from service.api.schemas import API_PREFIX
from service.api.settings import ServiceSettings

DOC = Path(__file__).resolve().parents[2] / "docs" / "service.md"


def documented_form(path: str) -> str:
    path = path.removeprefix(API_PREFIX)
    return re.sub(r"\{(campaign|case|tuning)_id\}", "{id}", path)


def test_every_route_is_in_docs_service_md(tmp_path):
    app = create_app(ServiceSettings(data_dir=tmp_path))
    text = DOC.read_text(encoding="utf-8")
    routes = [(m.upper(), documented_form(p)) for p, ops in app.openapi()["paths"].items()
              for m in ops]
    assert len(routes) >= 20  # the app's routes were found
    missing = [f"{m} {p}" for m, p in routes if f"`{m} {p}`" not in text]
    assert not missing, f"routes not documented in docs/service.md: {missing}"
