"""Probe: bad inputs and read load against a real ``gsc serve`` on 127.0.0.1 (loopback only).

Starts ``gsc serve`` as a subprocess (an embedded ``LocalCluster`` of ``--workers``
processes, data in a temporary folder, keys from a key file, ``GSC_MAX_CONCURRENT=1``), then

1. submits a campaign of ``--chunks`` one-realisation chunks, which runs for the rest of the
   probe (every later campaign waits queued, so nothing the probe submits gets simulated);
2. sends every bad input of :func:`bad_inputs` (about 260: huge integers, non-finite floats,
   long strings, booleans for numbers, repeated keys, oversized and chunked bodies, wrong
   types and ids, odd queries) over HTTP, one request each, and counts the answers by status:
   any 5xx, or a dropped connection, is a failure;
3. opens ``--streams`` server-sent event streams on the running campaign (one key; the server
   allows that many) and, while they are open, measures ``GET /health`` ``--health-n`` times:
   p50 / p90 / max latency in ms, against the same measure with no stream open.

Every loop is bounded in count and time. Prints one summary line per part.

    python bench/probe_service.py [--workers 1] [--chunks 2000] [--streams 200] [--port 18711]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KEY = "probe-key-0123456789abcdef"
AUTH = {"Authorization": f"Bearer {KEY}"}
API = "/api/v1"
HUGE = "9" * 5000
FLOAT_FIELDS = ["criteria.t_min", "criteria.eps_rho", "criteria.eps_omega", "criteria.window_s",
                "weights.t_omega", "weights.t_rho", "weights.s_omega", "weights.s_v",
                "simulation.t_end", "simulation.dt"]
INT_FIELDS = ["n_realisations", "seed", "chunk_size"]
SHORT = {"simulation": {"t_end": 1.5, "dt": 0.02}, "criteria": {"window_s": 0.5},
         "contingency": [{"type": "load_step", "time": 0.5}]}


def start_service(port: int, data: Path, workers: int, streams: int, log: Path):
    keyfile = data.parent / "keys.txt"
    keyfile.write_text(f"{KEY}\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1",
           "GSC_MAX_CONCURRENT": "1", "GSC_MAX_STREAMS": str(streams + 10),
           "GSC_MAX_STREAMS_PER_KEY": str(streams + 10), "GSC_MAX_QUEUED": "100000",
           "GSC_MAX_QUEUED_PER_KEY": "100000", "GSC_MAX_SUBMISSIONS_PER_HOUR": "100000",
           "GSC_MAX_SPEC_BYTES": str(2**20)}
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1", "--port",
             str(port), "--data-dir", str(data), "--workers", str(workers),
             "--api-key-file", str(keyfile)],
            stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, env=env, start_new_session=True)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"service exited:\n{log.read_text()[-3000:]}")
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(f"http://127.0.0.1:{port}{API}/health", timeout=2).status_code == 200:
                return proc
        time.sleep(0.3)
    raise TimeoutError(f"service not healthy:\n{log.read_text()[-3000:]}")


# ----------------------------------------------------------------------------- bad inputs
def _spec() -> dict:
    return {"name": "probe", "n_realisations": 10, "seed": 1, "chunk_size": 5,
            "gsc": {"preset": "vsm"}, **json.loads(json.dumps(SHORT)),
            "weights": {"t_omega": 1.0, "t_rho": 1.0, "s_omega": 1.0, "s_v": 1.0}}


def _put(data: dict, path: str, value) -> dict:
    node = data
    *head, last = path.split(".")
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    node[int(last) if isinstance(node, list) else last] = value
    return data


def _json_with(path: str, literal: str) -> str:
    return json.dumps(_put(_spec(), path, "@@")).replace('"@@"', literal)


def _yaml_with(path: str, literal: str) -> str:
    import yaml

    return yaml.safe_dump(_put(_spec(), path, "@@")).replace("'@@'", literal)


def bad_inputs(campaign_id: str) -> list[dict]:
    """``{"method", "path", "headers", "content" | "json", "params"}`` requests, all bad."""
    J = {**AUTH, "Content-Type": "application/json"}
    Y = {**AUTH, "Content-Type": "application/yaml"}
    out: list[dict] = []

    def post(content, headers=J, path=f"{API}/campaigns"):
        out.append({"method": "POST", "path": path, "headers": headers, "content": content})

    for field in INT_FIELDS:  # huge integers, JSON and YAML, over and under the digit limit
        for digits in (HUGE, "9" * 4000, "-" + HUGE, "1" + "0" * 30):
            post(_json_with(field, digits))
            post(_yaml_with(field, digits), Y)
    for field in [*FLOAT_FIELDS, "contingency.0.time", "contingency.0.p"]:
        for lit in ("Infinity", "-Infinity", "NaN", "1e999", "-1e999"):
            post(_json_with(field, lit))
        for lit in (".inf", "-.inf", ".nan", "1e999"):
            post(_yaml_with(field, lit), Y)
    for n in (201, 1000, 100_000, 900_000):  # long names
        post(json.dumps(_put(_spec(), "name", "n" * n)))
    post(json.dumps(_put(_spec(), "name", "")))
    for field, value in [("n_realisations", True), ("seed", False), ("chunk_size", True),
                         ("n_realisations", 10.0), ("n_realisations", "10"),
                         ("criteria.t_min", True), ("weights.s_v", False),
                         ("simulation.adaptive", 1), ("simulation.screen_eigen", "yes"),
                         ("n_realisations", None), ("seed", -1), ("n_realisations", 0),
                         ("chunk_size", 10**9), ("n_realisations", 10**12),
                         ("grid.case", "../../etc/passwd"), ("grid.case", 5),
                         ("gsc.preset", "nope"), ("gsc.M", [[1e308, 1e308]]),
                         ("gsc.M", "x"), ("parameters", [{"name": "X99"}]),
                         ("ties", {"M22": "M22"}), ("contingency", [{"type": "boom"}]),
                         ("simulation.dt", 100.0), ("criteria.window_s", 1e6)]:
        post(json.dumps(_put(_spec(), field, value)))
    post("name: a\nname: b\nn_realisations: 3\nseed: 1\n", Y)  # repeated keys
    post("name: a\nn_realisations: 3\nseed: 1\ncriteria: {t_min: 1, t_min: 2}\n", Y)
    post('{"name": "a", "seed": 1, "seed": 2, "n_realisations": 3}')
    post("a: &x [1]\nb: *x\n", Y)  # aliases
    post("{" * 100_000)  # deep nesting
    post("[" * 5000 + "]" * 5000)
    post("- 1\n- 2\n", Y)
    post("not json")
    post(b"\xff\xfe\x00")
    post("{}", {**AUTH, "Content-Type": "text/plain"})
    post("{}", {**AUTH, "Content-Type": "application/xml"})
    post(json.dumps({"preset": 5}))
    post(json.dumps({"preset": "nope"}))
    post(json.dumps({"preset": "vsm", "n_realisations": HUGE}))
    post(json.dumps({"preset": "vsm", "n_realisations": True, "seed": 1}))
    post(json.dumps({"preset": "vsm", "n_realisations": 10, "seed": 1,
                     "criteria": {"t_min": "Infinity"}}))
    post(b"{" + b" " * (2**20 + 10) + b"}")  # over max_spec_bytes (Content-Length)
    out.append({"method": "POST", "path": f"{API}/campaigns", "headers": J, "chunked": 8 * 2**20})
    post("{}", {"Content-Type": "application/json"})  # no key
    post("{}", {"Authorization": "Bearer wrong", "Content-Type": "application/json"})
    post("{}", {"Authorization": "Bearer " + "k" * 10_000, "Content-Type": "application/json"})
    ids = ["0" * 32, "x" * 32, "../../etc", "%00", "9" * 5000, "A" * 32, "", " "]
    for cid in ids:
        for suffix in ("", "/events", "/results", "/summary", "/report", "/points",
                       "/realisations/0"):
            out.append({"method": "GET", "path": f"{API}/campaigns/{cid}{suffix}",
                        "headers": AUTH})
        for verb, suffix in (("POST", "/cancel"), ("POST", "/resume"), ("DELETE", "")):
            out.append({"method": verb, "path": f"{API}/campaigns/{cid}{suffix}",
                        "headers": AUTH})
    base = f"{API}/campaigns/{campaign_id}"
    for params in [{"limit": 0}, {"limit": 10**9}, {"limit": HUGE}, {"offset": -1},
                   {"offset": HUGE}, {"state": "nope"}, {"name": "n" * 10_000}]:
        out.append({"method": "GET", "path": f"{API}/campaigns", "headers": AUTH,
                    "params": params})
    for params in [{"format": "xml"}, {"verdict": "maybe"}, {"range": "M22:inf:"},
                   {"range": "M22:nan:1"}, {"range": "M22:1e999:"}, {"range": "nope:1:2"},
                   {"range": "M22"}, {"range": ["M22:1:2"] * 100}, {"limit": 10**6},
                   {"offset": 2**40}, {"range": "M22:" + HUGE + ":"}]:
        out.append({"method": "GET", "path": f"{base}/results", "headers": AUTH,
                    "params": params})
    for params in [{"bins": 0}, {"bins": 10**6}, {"top_n": -1}, {"threshold": "nan"},
                   {"threshold": 2}]:
        out.append({"method": "GET", "path": f"{base}/summary", "headers": AUTH,
                    "params": params})
    for params in [{"limit": 0}, {"limit": 10**7}, {"columns": "nope"}, {"columns": "x" * 5000}]:
        out.append({"method": "GET", "path": f"{base}/points", "headers": AUTH,
                    "params": params})
    for index in ("-1", "999999999", HUGE, "x", "1e3"):
        out.append({"method": "GET", "path": f"{base}/realisations/{index}", "headers": AUTH,
                    "params": {"max_points": 5}})
    out.append({"method": "GET", "path": f"{base}/events", "headers": {**AUTH,
                "Last-Event-ID": "9" * 19}})
    for name, content in [("x.exe", b"MZ"), ("grid.json", b"{not json"), ("grid.json", b"{}"),
                          ("grid.m", b"function mpc = x\n"), ("grid.raw", b"0, 100\n"),
                          ("", b"{}"), ("a" * 500 + ".json", b"{}")]:
        out.append({"method": "POST", "path": f"{API}/cases", "headers": AUTH,
                    "files": {"file": (name, content)}})
    out.append({"method": "POST", "path": f"{API}/cases", "headers": AUTH,
                "content": b"x" * 100, "extra": {"Content-Type": "multipart/form-data"}})
    for cid in ("wscc9", "0" * 32, "x"):
        out.append({"method": "DELETE", "path": f"{API}/cases/{cid}", "headers": AUTH})
    return out


def _chunked_post(port: int, path: str, total: int) -> int:
    """A chunked body of ``total`` bytes sent until the server answers; returns its status."""
    head = (f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {KEY}\r\n"
            "Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n").encode()
    piece = b" " * 65536
    chunk = f"{len(piece):x}\r\n".encode() + piece + b"\r\n"
    reply = b""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(head)
        sock.settimeout(0.05)
        sent, deadline = 0, time.monotonic() + 30
        while b"\r\n" not in reply and sent < total and time.monotonic() < deadline:
            with contextlib.suppress(OSError):
                sock.sendall(chunk)
                sent += len(piece)
            with contextlib.suppress(TimeoutError, OSError):
                reply += sock.recv(65536)
    return int(reply.split(b" ", 2)[1]) if reply.startswith(b"HTTP/") else 0


def probe_inputs(port: int, campaign_id: str) -> tuple[int, Counter, list]:
    statuses: Counter = Counter()
    failures: list = []
    accepted: list = []
    requests = bad_inputs(campaign_id)
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60) as client:
        for req in requests:
            try:
                if "chunked" in req:
                    status = _chunked_post(port, req["path"], req["chunked"])
                else:
                    kw = {k: req[k] for k in ("content", "params", "files") if k in req}
                    headers = {**req["headers"], **req.get("extra", {})}
                    if req["path"].endswith("/events") and req["method"] == "GET":
                        with client.stream("GET", req["path"], headers=headers,
                                           timeout=10) as r:
                            status = r.status_code
                    else:
                        status = client.request(req["method"], req["path"], headers=headers,
                                                **kw).status_code
            except httpx.HTTPError as exc:
                status = 0
                failures.append((req["method"], req["path"][:80], repr(exc)[:120]))
            statuses[status] += 1
            if status >= 500:
                failures.append((req["method"], req["path"][:80], status))
            elif status in (200, 202) and req["method"] == "POST":
                accepted.append((req["path"][:80], str(req.get("content", ""))[:160]))
    for item in accepted:
        print("  accepted (not an error: queued behind the load campaign):", item)
    return len(requests), statuses, failures


# ----------------------------------------------------------------------------- SSE load
async def _health_latencies(client: httpx.AsyncClient, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        r = await client.get(f"{API}/health")
        out.append((time.perf_counter() - t0) * 1000)
        assert r.status_code == 200, r.text
        await asyncio.sleep(0.05)
    return out


async def _hold(client: httpx.AsyncClient, url: str, opened: list, stop: asyncio.Event):
    """One stream, read as it comes, held open until ``stop``."""
    with contextlib.suppress(httpx.HTTPError, asyncio.CancelledError):
        async with client.stream("GET", url, headers=AUTH) as r:
            opened.append(r.status_code)

            async def drain() -> None:
                async for _ in r.aiter_lines():
                    pass

            reader = asyncio.create_task(drain())
            stopper = asyncio.create_task(stop.wait())
            await asyncio.wait([reader, stopper], return_when=asyncio.FIRST_COMPLETED)
            reader.cancel()
            stopper.cancel()


async def probe_sse(port: int, campaign_id: str, streams: int, health_n: int) -> dict:
    limits = httpx.Limits(max_connections=streams + 20, max_keepalive_connections=streams + 20)
    async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=30,
                                 limits=limits) as client:
        idle = await _health_latencies(client, health_n)
        stop = asyncio.Event()
        opened: list = []
        url = f"{API}/campaigns/{campaign_id}/events"
        tasks = [asyncio.create_task(_hold(client, url, opened, stop)) for _ in range(streams)]
        deadline = time.monotonic() + 60
        while len(opened) < streams and time.monotonic() < deadline:
            await asyncio.sleep(0.2)
        await asyncio.sleep(2.0)  # the streams settle into their polling
        before = (await client.get(f"{API}/campaigns/{campaign_id}", headers=AUTH)).json()
        busy = await _health_latencies(client, health_n)
        state = (await client.get(f"{API}/campaigns/{campaign_id}", headers=AUTH)).json()
        stop.set()
        await asyncio.wait(tasks, timeout=10)
        for t in tasks:
            t.cancel()
    return {"opened": len(opened), "ok": sum(1 for s in opened if s == 200), "idle": idle,
            "busy": busy, "done": state["counts"]["done"], "chunks": state["chunks"]["total"],
            "landed": state["counts"]["done"] - before["counts"]["done"]}


def _pct(ms: list[float]) -> str:
    a = np.array(ms)
    return (f"p50 {np.percentile(a, 50):.1f} ms, p90 {np.percentile(a, 90):.1f} ms, "
            f"max {a.max():.1f} ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--chunks", type=int, default=2000)
    ap.add_argument("--streams", type=int, default=200)
    ap.add_argument("--health-n", type=int, default=20)
    ap.add_argument("--port", type=int, default=18711)
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="gsc-probe-"))
    proc = start_service(args.port, folder / "data", args.workers, args.streams,
                         folder / "service.log")
    try:
        body = {"preset": "vsm", "name": "probe-load", "n_realisations": args.chunks,
                "chunk_size": 1, "seed": 3, **SHORT}
        r = httpx.post(f"http://127.0.0.1:{args.port}{API}/campaigns", json=body, headers=AUTH,
                       timeout=60)
        r.raise_for_status()
        cid = r.json()["id"]
        deadline = time.monotonic() + 120
        while httpx.get(f"http://127.0.0.1:{args.port}{API}/campaigns/{cid}", headers=AUTH,
                        timeout=30).json()["state"] != "running":
            if time.monotonic() > deadline:
                raise TimeoutError("the load campaign did not start")
            time.sleep(0.5)
        deadline = time.monotonic() + 300  # chunks land while the streams are open
        while httpx.get(f"http://127.0.0.1:{args.port}{API}/campaigns/{cid}", headers=AUTH,
                        timeout=30).json()["counts"]["done"] < 20:
            if time.monotonic() > deadline:
                raise TimeoutError("the load campaign finishes no chunk")
            time.sleep(0.5)
        t0 = time.perf_counter()
        n, statuses, failures = probe_inputs(args.port, cid)
        fivexx = sum(v for k, v in statuses.items() if k >= 500)
        print(f"inputs: {n} bad requests in {time.perf_counter() - t0:.0f} s; 5xx: {fivexx}; "
              f"dropped: {statuses.get(0, 0)}; by status: {dict(sorted(statuses.items()))}")
        for f in failures[:20]:
            print("  failure:", f)
        res = asyncio.run(probe_sse(args.port, cid, args.streams, args.health_n))
        print(f"sse: {res['ok']}/{args.streams} streams open on a {res['chunks']}-chunk "
              f"campaign ({res['done']} realisations done, {res['landed']} while measuring); "
              f"/health with none open: "
              f"{_pct(res['idle'])}; with {res['ok']} open: {_pct(res['busy'])}")
        log = (folder / "service.log").read_text()
        print(f"service log: {log.count('Traceback')} tracebacks, {len(log) / 1e3:.0f} kB")
        return 0 if fivexx == 0 and not statuses.get(0) else 1
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=30)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
