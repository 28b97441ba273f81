"""Shared pieces of the REST service tests: small campaign specs, polling, SSE parsing."""

from __future__ import annotations

import json
import time

API = "/api/v1"
WRITE_KEY = "test-write-key-0123456789"
READ_KEY = "test-read-key-0123456789"
WRITE = {"Authorization": f"Bearer {WRITE_KEY}"}
READ = {"X-API-Key": READ_KEY}
ENDED = ("completed", "failed", "cancelled")
SHORT = {"t_end": 3.0}  # s: keeps the tests fast
LOOSE = {"eps_rho": 1e-3, "eps_omega": 1e-3}  # some realisations settle within 3 s: stable rows


def preset_body(n: int = 128, chunk: int = 32, seed: int = 1, **extra) -> dict:
    """A small preset submission (vsm, short runs)."""
    return {"preset": "vsm", "n_realisations": n, "chunk_size": chunk, "seed": seed,
            "simulation": SHORT, "criteria": LOOSE, **extra}


def wait_for(client, campaign_id: str, states=ENDED, timeout: float = 120.0,
             done_at_least: int | None = None) -> dict:
    """Poll ``GET /campaigns/{id}`` until its state is in ``states`` (or ``done`` reaches
    ``done_at_least``); returns the last body."""
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"{API}/campaigns/{campaign_id}", headers=READ).json()
        if body["state"] in states and (done_at_least is None
                                        or body["counts"]["done"] >= done_at_least):
            return body
        if time.monotonic() > deadline:
            raise TimeoutError(f"campaign {campaign_id} still {body['state']}: {body}")
        time.sleep(0.1)


def parse_sse(text: str) -> list[dict]:
    """``[{"event", "id", "data"}]`` of a server-sent event stream (comments dropped)."""
    events = []
    for block in text.split("\n\n"):
        ev: dict = {}
        for line in block.splitlines():
            if not line or line.startswith(":"):
                continue
            field, _, value = line.partition(": ")
            if field == "data":
                ev["data"] = json.loads(value)
            elif field in ("event", "id"):
                ev[field] = value
        if "event" in ev:
            events.append(ev)
    return events
