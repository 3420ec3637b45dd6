"""No test asserts timing: on a shared, loaded machine an elapsed-time bound fails for
reasons the code does not have. Timing belongs in ``bench/`` (e.g. ``bench/sweep_kill.py``,
``bench/dashboard_frames.py``); tests synchronise on events and count expansions.

An AST scan of every file under ``tests/``: an ``assert`` whose test orders (``<``, ``<=``,
``>``, ``>=``) a timing value is refused. A timing value is a clock call
(``time.perf_counter()``, ``time.monotonic()``, ``time.time()``, ...), a name assigned from
one in the same module (``t0``, ``elapsed = time.perf_counter() - t0``), or a name,
attribute or string key that reads as a duration (``elapsed``, ``seconds``, ``latency``,
``p50_ms``, a percentile ``p95``, ``fps``, ...). Allowed: the hang guard of a wait loop,
``assert time.monotonic() < deadline, "... never happened"``, which fails only when the
awaited event never comes.
"""

from __future__ import annotations

import ast
import copy
import re
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
CLOCKS = frozenset(
    {
        "perf_counter",
        "perf_counter_ns",
        "monotonic",
        "monotonic_ns",
        "time",
        "time_ns",
        "process_time",
        "thread_time",
    }
)
DURATION = re.compile(r"elapsed|duration|latency|seconds|took|fps|^p\d\d|_ms$|_s$", re.I)
ORDER = (ast.Lt, ast.LtE, ast.Gt, ast.GtE)


def _is_clock(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    if isinstance(f, ast.Attribute):  # time.perf_counter()
        return f.attr in CLOCKS and isinstance(f.value, ast.Name) and f.value.id == "time"
    return isinstance(f, ast.Name) and f.id in CLOCKS - {"time"}  # from time import monotonic


def _called(expr: ast.AST) -> set[int]:
    """ids of the nodes that are called (``move_seconds(x)`` names a function, not a time)."""
    return {id(n.func) for n in ast.walk(expr) if isinstance(n, ast.Call)}


def _timing(expr: ast.AST, names: set[str]) -> bool:
    called = _called(expr)
    for n in ast.walk(expr):
        if _is_clock(n):
            return True
        if id(n) in called:
            continue
        if isinstance(n, ast.Name) and (n.id in names or DURATION.search(n.id)):
            return True
        if isinstance(n, ast.Attribute) and DURATION.search(n.attr):
            return True
        key = n.slice if isinstance(n, ast.Subscript) else None
        if isinstance(key, ast.Constant) and isinstance(key.value, str):
            if DURATION.search(key.value):
                return True
    return False


def _outside_calls(expr: ast.AST) -> ast.AST:
    """``expr`` without the keyword arguments of its calls: ``Observation(stamp=time.time())``
    is a message, not a time, while ``max(time.monotonic(), t) - t0`` stays a time."""

    class Cut(ast.NodeTransformer):
        def visit_Call(self, node: ast.Call) -> ast.AST:
            node.keywords = []
            self.generic_visit(node)
            return node

    return Cut().visit(copy.deepcopy(expr))


def _timing_names(tree: ast.AST) -> set[str]:
    """Names assigned from a timing value, to a fixed point (``t0``, then ``elapsed``)."""
    names: set[str] = set()
    grew = True
    while grew:
        grew = False
        for n in ast.walk(tree):
            if isinstance(n, ast.Assign | ast.AugAssign | ast.AnnAssign) and n.value is not None:
                if not _timing(_outside_calls(n.value), names):
                    continue
                targets = n.targets if isinstance(n, ast.Assign) else [n.target]
                for t in targets:
                    for x in ast.walk(t):
                        if isinstance(x, ast.Name) and x.id not in names:
                            names.add(x.id)
                            grew = True
    return names


def _hang_guard(c: ast.Compare) -> bool:
    """``clock() < deadline``: a wait loop's bound, not a measurement."""
    right = c.comparators[0]
    return (
        len(c.ops) == 1
        and isinstance(c.ops[0], ast.Lt | ast.LtE)
        and _is_clock(c.left)
        and isinstance(right, ast.Name)
        and "deadline" in right.id.lower()
    )


def timing_asserts(source: str) -> list[tuple[int, str]]:
    """(line, assertion) of every assert in ``source`` that orders a timing value."""
    tree = ast.parse(source)
    names = _timing_names(tree)
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Assert):
            continue
        for c in ast.walk(node.test):
            if (
                isinstance(c, ast.Compare)
                and any(isinstance(op, ORDER) for op in c.ops)
                and not _hang_guard(c)
                and _timing(c, names)
            ):
                found.append((node.lineno, ast.unparse(node.test)))
                break
    return found


FILES = sorted(TESTS.rglob("*.py"))


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(TESTS)) for p in FILES])
def test_no_test_asserts_timing(path: Path):
    found = timing_asserts(path.read_text())
    assert found == [], "timing belongs in bench/: " + "; ".join(
        f"{path.name}:{line}: assert {text}" for line, text in found
    )


@pytest.mark.parametrize(
    "source",
    [
        "t0 = time.perf_counter()\nrun()\nassert time.perf_counter() - t0 < 0.3",
        "t0 = time.monotonic()\nrun()\nelapsed = time.monotonic() - t0\nassert elapsed < 1",
        "from time import perf_counter\nt = perf_counter()\nassert perf_counter() - t <= 2",
        "assert r.elapsed.total_seconds() < 1",
        "assert done['slow']['seconds'] >= 3.0",
        "assert res.stats.seconds < 0.3",
        "assert 10 > time.time() - start",
        "assert p50_ms < 34 and work < 10",
        "assert frames['p95'] < 10",
        "def f():\n    t0 = time.monotonic()\n    assert ok and time.monotonic() - t0 < 5",
        "t1 = max(time.monotonic(), 0) - t0\nassert t1 < 5",
    ],
)
def test_the_scan_finds_a_timing_assert(source: str):
    assert len(timing_asserts(source)) == 1, source


@pytest.mark.parametrize(
    "source",
    [
        "deadline = time.monotonic() + 30\nwhile busy():\n"
        "    assert time.monotonic() < deadline, 'never started'",
        "assert move_seconds(angle) <= period + 1e-9",  # a model's time, not the clock's
        "assert out['seconds'] == out['seconds']",
        "t0 = time.perf_counter()\nassert len(rows) >= 3",
        # a message stamped with the clock is not a time
        "obs = Observation(stamp=time.time())\nobs = [1, 2]\nassert len(obs) >= 2",
    ],
)
def test_the_scan_passes_what_is_no_timing(source: str):
    assert timing_asserts(source) == [], source
