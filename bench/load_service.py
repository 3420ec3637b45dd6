"""Bounded load benchmark of the planning service.

Starts ``mrcussp serve`` on a free loopback port (or uses ``--url``), then

1. overhead: the median latency of ``/plan`` from one client, one request at a time, minus
   the median of the direct library call on the same small instance (``lcbs`` on a built
   problem; also reported with the problem construction included);
2. load: ``--clients`` (default 4) clients send ``/plan`` back to back for ``--duration``
   seconds (default 30) while a separate process probes ``/healthz`` every 20 ms;
   throughput, p50/p99 of ``/plan`` and p99 of ``/healthz`` during the load.

3. flood (``--flood N``, e.g. 20): N clients, each with its own token, send ``/plan`` with a
   large inline domain (``--flood-side`` 256: a 256x256 map with five integer cost layers,
   about 2.85 MB of JSON) back to back, while ``/healthz`` is probed: the p99 of
   ``/healthz`` shows whether parsing the bodies stalls the event loop.

The server it starts gets a tokens file (one operator token per client, plus the probe's)
and its request-rate quota lifted (``MRCUSSP_RATE_LIMIT``): this measures throughput, not
quotas. Against ``--url``, give ``--token``.

Prints a table and writes JSON to ``bench/results/load_service-<time>.json``.

    python -m bench.load_service [--duration 30] [--clients 4] [--instance small|medium]
                                 [--flood 20 --flood-duration 20]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import multiprocessing
import os
import platform
import random
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]

INSTANCES: dict[str, dict[str, Any]] = {
    # 8x8 room, 3 robots, 2 objectives: solved in about a millisecond by the library
    "small": {
        "grid": [
            "........",
            "..@@....",
            "........",
            "....@...",
            "....@...",
            "........",
            ".@@.....",
            "........",
        ],
        "objectives": [
            {"name": "time"},
            {"name": "risk", "layer": [[(x * 3 + y * 5) % 4 for x in range(8)] for y in range(8)]},
        ],
        "starts": [[0, 0], [7, 0], [0, 7]],
        "goals": [[7, 7], [0, 7], [7, 0]],
    },
    # 16x16 with 8 robots crossing: tens of milliseconds
    "medium": {
        "grid": ["." * 16 for _ in range(16)],
        "starts": [[i * 2, 0] for i in range(8)],
        "goals": [[15 - i * 2, 15] for i in range(8)],
    },
}


def pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, round(q / 100 * (len(s) - 1))))]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: Tokens of the server this benchmark starts (``token(i)``), and the file holding them.
TOKENS: list[str] = []
_TEMP: list[str] = []  #: files and folders of the server, removed by stop_server


def token(i: int) -> str:
    return TOKENS[i % len(TOKENS)] if TOKENS else ""


def auth(i: int) -> dict[str, str]:
    t = token(i)
    return {"Authorization": f"Bearer {t}"} if t else {}


def write_tokens(n: int) -> str:
    """A tokens file with ``n`` operator tokens (kept in ``TOKENS``); its path."""
    TOKENS[:] = [f"bench-{i}-" + os.urandom(16).hex() for i in range(n)]
    fd, path = tempfile.mkstemp(prefix="mrcussp-bench-tokens-")
    _TEMP.append(path)
    with os.fdopen(fd, "w") as fh:
        fh.writelines(f"c{i} operator {t}\n" for i, t in enumerate(TOKENS))
    return path


def flood_domain(side: int, seed: int = 0) -> dict[str, Any]:
    """An inline domain of ``side`` x ``side`` free cells and five integer cost layers
    (about 2.85 MB of JSON at 256), four robots crossing a corner: the big body of the flood."""
    rnd = random.Random(seed)
    names = ["time", "energy", "risk", "coral", "noise", "heat"]
    objectives: list[dict[str, Any]] = [{"name": "time"}]
    for n in names[1:]:
        vals = [[rnd.randrange(1_000_000) for _ in range(side)] for _ in range(side)]
        objectives.append({"name": n, "values": vals})
    objectives[0]["values"] = [[1] * side for _ in range(side)]
    return {
        "format": "mrcussp-domain",
        "version": 1,
        "name": "flood",
        "map": {"rows": ["." * side for _ in range(side)]},
        "objectives": objectives,
        "contexts": [{"name": "only", "order": names}],
        "robots": {
            "starts": [[0, 0], [1, 0], [0, 1], [1, 1]],
            "goals": [[3, 3], [2, 3], [3, 2], [2, 2]],
        },
    }


def _temp_dir() -> str:
    path = tempfile.mkdtemp(prefix="mrcussp-bench-state-")
    _TEMP.append(path)
    return path


def start_server(workers: int | None, tokens: int = 8) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    env = {
        **os.environ,
        "MRCUSSP_LOG_LEVEL": "warning",
        "MRCUSSP_QUEUE_LIMIT": "64",
        "MRCUSSP_TOKENS_FILE": write_tokens(tokens),
        "MRCUSSP_RATE_LIMIT": "100000",
        "MRCUSSP_RATE_BURST": "100000",
        "MRCUSSP_ZENOH_LISTEN": "",
        "MRCUSSP_STATE_DIR": _temp_dir(),
    }
    if workers:
        env["MRCUSSP_WORKERS"] = str(workers)
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrcussp.cli", "serve", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit("the server exited during start-up")
        try:
            if httpx.get(f"{url}/readyz", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    proc.kill()
    raise SystemExit("the server did not become ready in 60 s")


def stop_server(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM (then SIGKILL) the server, and remove the tokens file and state it had."""
    while _TEMP:
        path = _TEMP.pop()
        if os.path.isdir(path):
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                os.unlink(path)
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def direct_times(problem_json: dict[str, Any], reps: int) -> tuple[list[float], list[float]]:
    """Seconds of ``lcbs`` on a built problem, and of building the problem plus ``lcbs``."""
    from planner import lcbs
    from schemas.mapping import to_problem
    from schemas.problem import ProblemSpec

    spec = ProblemSpec.model_validate(problem_json)
    problem = to_problem(spec)
    solve, build_solve = [], []
    for _ in range(reps):
        t = time.perf_counter()
        lcbs(problem, time_limit=10)
        solve.append(time.perf_counter() - t)
        t = time.perf_counter()
        lcbs(to_problem(ProblemSpec.model_validate(problem_json)), time_limit=10)
        build_solve.append(time.perf_counter() - t)
    return solve, build_solve


def service_times(url: str, body: dict[str, Any], reps: int) -> list[float]:
    out = []
    with httpx.Client(base_url=url, timeout=60, headers=auth(0)) as c:
        for _ in range(5):  # warm the connection and both workers
            c.post("/plan", json=body).raise_for_status()
        for _ in range(reps):
            t = time.perf_counter()
            r = c.post("/plan", json=body)
            out.append(time.perf_counter() - t)
            r.raise_for_status()
    return out


def _probe(url: str, interval: float, ready: Any, stop: Any, q: Any) -> None:
    """Probe ``/healthz`` every ``interval`` s from ``ready`` until ``stop`` is set."""
    lat = []
    with httpx.Client(base_url=url, timeout=30) as c:
        c.get("/healthz").raise_for_status()  # connect before the load starts
        ready.set()
        while not stop.is_set():
            t = time.perf_counter()
            c.get("/healthz").raise_for_status()
            lat.append(time.perf_counter() - t)
            time.sleep(interval)
    q.put(lat)


def load(url: str, body: dict[str, Any] | bytes, clients: int, duration: float) -> dict[str, Any]:
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    ready, stop = ctx.Event(), ctx.Event()
    prober = ctx.Process(target=_probe, args=(url, 0.02, ready, stop, q), daemon=True)
    prober.start()
    if not ready.wait(timeout=60):
        prober.kill()
        raise SystemExit("the /healthz prober did not start")
    stop_at = time.monotonic() + duration
    lat: list[list[float]] = [[] for _ in range(clients)]
    codes: dict[int | str, int] = {}
    lock = threading.Lock()

    raw = body if isinstance(body, bytes) else json.dumps(body).encode()
    head = {"content-type": "application/json"}

    def client(i: int) -> None:
        with httpx.Client(base_url=url, timeout=120, headers={**auth(i), **head}) as c:
            while time.monotonic() < stop_at:
                t = time.perf_counter()
                try:
                    r = c.post("/plan", content=raw)
                except httpx.HTTPError as exc:  # counted, never a crash of the benchmark
                    with lock:
                        codes[type(exc).__name__] = codes.get(type(exc).__name__, 0) + 1
                    continue
                dt = time.perf_counter() - t
                with lock:
                    codes[r.status_code] = codes.get(r.status_code, 0) + 1
                if r.status_code == 200:
                    lat[i].append(dt)
                elif r.status_code in (429, 503):
                    time.sleep(float(r.headers.get("retry-after", "1")))

    t0 = time.perf_counter()
    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    stop.set()
    health = q.get(timeout=60)
    prober.join(timeout=10)
    plan = [x for xs in lat for x in xs]
    return {
        "clients": clients,
        "duration_s": round(wall, 3),
        "requests_ok": len(plan),
        "status_codes": {str(k): v for k, v in sorted(codes.items(), key=str)},
        "throughput_rps": round(len(plan) / wall, 2),
        "plan_p50_ms": round(pct(plan, 50) * 1000, 3),
        "plan_p99_ms": round(pct(plan, 99) * 1000, 3),
        "healthz_samples": len(health),
        "healthz_p50_ms": round(pct(health, 50) * 1000, 3),
        "healthz_p99_ms": round(pct(health, 99) * 1000, 3),
        "healthz_max_ms": round(max(health) * 1000, 3) if health else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="seconds of load (default 30)")
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--instance", choices=sorted(INSTANCES), default="small")
    ap.add_argument("--reps", type=int, default=200, help="sequential calls for the overhead")
    ap.add_argument("--workers", type=int, default=None, help="server solver processes")
    ap.add_argument("--url", default=None, help="use a running server instead of starting one")
    ap.add_argument("--token", default=None, help="with --url: an operator token")
    ap.add_argument("--flood", type=int, default=0, help="clients of the inline-domain flood")
    ap.add_argument("--flood-side", type=int, default=256, help="flood domain side (cells)")
    ap.add_argument("--flood-duration", type=float, default=20.0, help="seconds of flood")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    args = ap.parse_args(argv)

    small = {"problem": INSTANCES["small"], "time_limit": 10}
    body = {"problem": INSTANCES[args.instance], "time_limit": 10}
    proc = None
    url = args.url
    if url is None:
        proc, url = start_server(args.workers, max(8, args.clients, args.flood) + 1)
    elif args.token:
        TOKENS[:] = [args.token]
    flood: dict[str, Any] | None = None
    try:
        health = httpx.get(f"{url}/healthz", timeout=10).json()
        solve, build_solve = direct_times(INSTANCES["small"], args.reps)
        http = service_times(url, small, args.reps)
        overhead = {
            "instance": "small",
            "reps": args.reps,
            "direct_lcbs_p50_ms": round(statistics.median(solve) * 1000, 3),
            "direct_build_and_lcbs_p50_ms": round(statistics.median(build_solve) * 1000, 3),
            "service_plan_p50_ms": round(statistics.median(http) * 1000, 3),
            "service_plan_p99_ms": round(pct(http, 99) * 1000, 3),
        }
        overhead["overhead_p50_ms"] = round(
            overhead["service_plan_p50_ms"] - overhead["direct_lcbs_p50_ms"], 3
        )
        overhead["overhead_vs_build_p50_ms"] = round(
            overhead["service_plan_p50_ms"] - overhead["direct_build_and_lcbs_p50_ms"], 3
        )
        loaded = load(url, body, args.clients, args.duration)
        loaded["instance"] = args.instance
        if args.flood:
            raw = json.dumps(
                {"domain": {"inline": flood_domain(args.flood_side)}, "time_limit": 0.5}
            ).encode()
            flood = load(url, raw, args.flood, args.flood_duration)
            flood["body_bytes"] = len(raw)
    finally:
        if proc is not None:
            stop_server(proc)

    result = {
        "benchmark": "load_service",
        "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average": list(os.getloadavg()),
            # the server's HTTP parser: uvicorn picks httptools when it is installed
            "http": "httptools" if importlib.util.find_spec("httptools") else "h11",
        },
        "server_workers": health["pool"]["workers"],
        "overhead": overhead,
        "load": loaded,
        "flood": flood,
        "targets": {"healthz_p99_ms": 50, "overhead_p50_ms": 5},
    }
    rows = [
        ("server solver workers", f"{result['server_workers']}"),
        ("direct lcbs p50 (small)", f"{overhead['direct_lcbs_p50_ms']:.3f} ms"),
        ("direct build+lcbs p50 (small)", f"{overhead['direct_build_and_lcbs_p50_ms']:.3f} ms"),
        ("/plan p50, 1 client (small)", f"{overhead['service_plan_p50_ms']:.3f} ms"),
        ("/plan overhead p50 (target < 5)", f"{overhead['overhead_p50_ms']:.3f} ms"),
        (
            f"load: {loaded['clients']} clients x {loaded['duration_s']:.1f} s ({args.instance})",
            f"{loaded['requests_ok']} ok, codes {loaded['status_codes']}",
        ),
        ("throughput", f"{loaded['throughput_rps']:.1f} req/s"),
        (
            "/plan p50 / p99 under load",
            f"{loaded['plan_p50_ms']:.2f} / {loaded['plan_p99_ms']:.2f} ms",
        ),
        (
            "/healthz p50 / p99 under load (target p99 < 50)",
            f"{loaded['healthz_p50_ms']:.2f} / {loaded['healthz_p99_ms']:.2f} ms"
            f" ({loaded['healthz_samples']} probes)",
        ),
    ]
    if flood is not None:
        rows += [
            (
                f"flood: {flood['clients']} clients x {flood['duration_s']:.1f} s,"
                f" {flood['body_bytes'] / 1e6:.1f} MB inline domains",
                f"{flood['requests_ok']} ok, codes {flood['status_codes']}",
            ),
            (
                "/healthz p50 / p99 / max in the flood (target p99 < 50)",
                f"{flood['healthz_p50_ms']:.2f} / {flood['healthz_p99_ms']:.2f} /"
                f" {flood['healthz_max_ms']:.2f} ms ({flood['healthz_samples']} probes)",
            ),
        ]
    w = max(len(a) for a, _ in rows)
    print("\n".join(f"{a:<{w}}  {b}" for a, b in rows))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"load_service-{time.strftime('%Y%m%d-%H%M%S')}.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
