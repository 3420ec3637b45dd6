"""Prometheus text exposition (format 0.0.4), written by hand: counters, gauges, histograms."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

Labels = tuple[tuple[str, str], ...]

DURATION_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30)


def _esc(v: str) -> str:
    return v.replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _fmt(labels: Labels, extra: Iterable[tuple[str, str]] = ()) -> str:
    items = list(labels) + list(extra)
    if not items:
        return ""
    return "{" + ",".join(f'{k}="{_esc(v)}"' for k, v in items) + "}"


def _num(v: float) -> str:
    if v == float("inf"):
        return "+Inf"
    return repr(float(v)) if not float(v).is_integer() else str(int(v))


class Counter:
    def __init__(self, name: str, help_: str) -> None:
        self.name, self.help = name, help_
        self.values: dict[Labels, float] = defaultdict(float)

    def inc(self, amount: float = 1.0, **labels: str) -> None:
        self.values[tuple(sorted(labels.items()))] += amount

    def render(self) -> list[str]:
        out = [f"# HELP {self.name} {self.help}", f"# TYPE {self.name} counter"]
        for lab, v in sorted(self.values.items()):
            out.append(f"{self.name}{_fmt(lab)} {_num(v)}")
        return out


class Gauge:
    """A value read from a callback at scrape time (a gauge, or a counter kept elsewhere)."""

    def __init__(
        self, name: str, help_: str, read: Callable[[], float], kind: str = "gauge"
    ) -> None:
        self.name, self.help, self.read, self.kind = name, help_, read, kind

    def render(self) -> list[str]:
        return [
            f"# HELP {self.name} {self.help}",
            f"# TYPE {self.name} {self.kind}",
            f"{self.name} {_num(self.read())}",
        ]


class Histogram:
    def __init__(self, name: str, help_: str, buckets: tuple[float, ...] = DURATION_BUCKETS):
        self.name, self.help, self.buckets = name, help_, buckets
        self.counts: dict[Labels, list[int]] = {}
        self.sums: dict[Labels, float] = defaultdict(float)

    def observe(self, value: float, **labels: str) -> None:
        lab = tuple(sorted(labels.items()))
        counts = self.counts.setdefault(lab, [0] * (len(self.buckets) + 1))
        for i, b in enumerate(self.buckets):
            if value <= b:
                counts[i] += 1
        counts[-1] += 1
        self.sums[lab] += value

    def render(self) -> list[str]:
        out = [f"# HELP {self.name} {self.help}", f"# TYPE {self.name} histogram"]
        for lab, counts in sorted(self.counts.items()):
            for b, c in zip((*self.buckets, float("inf")), counts, strict=True):
                out.append(f"{self.name}_bucket{_fmt(lab, [('le', _num(b))])} {c}")
            out.append(f"{self.name}_sum{_fmt(lab)} {_num(self.sums[lab])}")
            out.append(f"{self.name}_count{_fmt(lab)} {counts[-1]}")
        return out


M = TypeVar("M", Counter, Gauge, Histogram)


def _reader(obj: Any, attr: str) -> Callable[[], float]:
    def read() -> float:
        return float(getattr(obj, attr))

    return read


class Registry:
    def __init__(self) -> None:
        self.items: list[Counter | Gauge | Histogram] = []
        self.requests = self.add(
            Counter("mrcussp_http_requests_total", "HTTP requests by route, method and status")
        )
        self.latency = self.add(
            Histogram("mrcussp_http_request_duration_seconds", "HTTP request latency by route")
        )
        self.solves = self.add(
            Counter("mrcussp_solves_total", "Solves by algorithm and resulting status")
        )
        self.solve_seconds = self.add(
            Histogram("mrcussp_solve_duration_seconds", "Wall-clock seconds of a solve job")
        )

    def add(self, m: M) -> M:
        self.items.append(m)
        return m

    def watch_pool(self, pool: Any) -> None:
        """Export the solver pool's state (read at every scrape); replaces an earlier pool."""
        self.items = [m for m in self.items if not m.name.startswith("mrcussp_pool_")]
        for name, help_, attr, kind in (
            ("mrcussp_pool_workers", "configured solver processes", "size", "gauge"),
            ("mrcussp_pool_busy", "workers running a job", "busy", "gauge"),
            ("mrcussp_pool_idle", "workers ready for a job", "idle", "gauge"),
            ("mrcussp_pool_waiting", "requests waiting for a worker", "waiting", "gauge"),
            ("mrcussp_pool_restarts_total", "workers killed and replaced", "restarts", "counter"),
            ("mrcussp_pool_rejected_total", "requests refused with 503", "rejected", "counter"),
        ):
            self.add(Gauge(name, help_, _reader(pool, attr), kind))

    def render(self) -> str:
        lines: list[str] = []
        for m in self.items:
            lines.extend(m.render())
        return "\n".join(lines) + "\n"
