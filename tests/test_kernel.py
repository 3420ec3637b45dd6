"""The compiled kernels (planner/_kernel/) are the pure-Python code, step for step.

Every draw plans one robot on a random grid with 1-3 random cost layers (zero costs, wait
overrides and fractional layers included), a random lexicographic order, random CBS
constraints of every kind, a random conflict table of other robots' paths, both rankings
and an optional horizon. The kernel must return the same path, packed cost and conflict
count as :func:`planner.lastar.plan_single_python`, charge the budget with the same number
of expansions, count the same horizon hits, and stop at the same expansion when the budget
runs out: so it pops the same states in the same order, ties included; with the conflict
table's counts in the kernel's maps or in dicts alike. The compiled ``Occupancy`` must hold
the same counts as the Python one after any sequence of additions and removals.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

from planner import _kernel
from planner.budget import Budget, BudgetExceeded
from planner.constraints import (
    EMPTY_TABLE,
    AgentConstraints,
    ConflictTable,
    Constraint,
    Kind,
    Occupancy,
)
from planner.costs import CostModel, Objective
from planner.grid import Grid
from planner.lastar import (
    LowLevelEnv,
    backward_dijkstra,
    plan_single,
    plan_single_kernel,
    plan_single_python,
)

needs_kernel = pytest.mark.skipif(not _kernel.AVAILABLE, reason="the C kernel is not built")


@st.composite
def worlds(draw, uniform: bool = False):
    """A grid, a cost model and an order; ``uniform``: every layer one cost on the free
    cells (sum-of-costs MAPF and its like; larger grids, so that paths are long)."""
    big = 2 if uniform else 1
    w, h = draw(st.integers(2, 6 * big)), draw(st.integers(1, 5 * big))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    free = rng.random((h, w)) >= draw(st.sampled_from([0.0, 0.15, 0.3]))
    free.flat[draw(st.integers(0, w * h - 1))] = True
    grid = Grid(free)
    n = draw(st.integers(1, 3))
    objs = []
    for i in range(n):
        kinds = ["uniform"] if uniform else ["int", "zero-ish", "frac", "uniform"]
        kind = draw(st.sampled_from(kinds))
        if kind == "int":
            layer = rng.integers(1, 5, size=(h, w)).astype(float)
        elif kind == "uniform":  # one cost on every free cell (the kernel's breadth-first
            # cost-to-go), any cost on the blocked ones, which no move enters
            c = draw(st.sampled_from([0.0, 1.0, 3.0, 1 / 3]))
            layer = np.where(free, c, rng.integers(0, 5, size=(h, w)))
        elif kind == "zero-ish":  # sparse 0/1 layers: plateaus, hidden action count
            layer = (rng.random((h, w)) < 0.3).astype(float)
        else:
            layer = rng.integers(0, 7, size=(h, w)) / 3.0
        wait = draw(st.sampled_from([None, 0, 1, 2.5]))
        objs.append(Objective(f"o{i}", layer, wait))
    costs = CostModel(grid, tuple(objs))
    order = costs.order(draw(st.permutations(range(n))))
    horizon = draw(st.sampled_from([None, None, None, w + h, 2 * (w + h)]))
    return grid, costs, order, horizon


def _walk(grid: Grid, rng: np.random.Generator, length: int) -> tuple[int, ...]:
    free = np.flatnonzero(grid.passable.ravel())
    c = int(rng.choice(free))
    out = [c]
    for _ in range(length):
        c = int(rng.choice([*grid.neighbors[c], c]))
        out.append(c)
    return tuple(out)


@st.composite
def queries(draw):
    grid, costs, order, horizon = draw(st.one_of(worlds(), worlds(uniform=True)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    free = [int(c) for c in np.flatnonzero(grid.passable.ravel())]
    start, goal = draw(st.sampled_from(free)), draw(st.sampled_from(free))
    tmax = grid.width + grid.height + 3
    cons = []
    for _ in range(draw(st.integers(0, 12))):
        kind = draw(st.sampled_from([Kind.VERTEX, Kind.VERTEX, Kind.EDGE, Kind.RANGE, Kind.LENGTH]))
        t = draw(st.integers(0, tmax))
        v = draw(st.sampled_from(free))
        if kind is Kind.EDGE:
            u = v
            v = draw(st.sampled_from([*grid.neighbors[u], u]))
            cons.append(Constraint(kind, 0, t, v, u))
        elif kind is Kind.RANGE:
            cons.append(Constraint(kind, 0, t + 1, v))
        else:
            cons.append(Constraint(kind, 0, t, v))
    others = [_walk(grid, rng, draw(st.integers(0, tmax))) for _ in range(draw(st.integers(0, 4)))]
    table = EMPTY_TABLE
    if others:  # the counts in the kernel's maps or in dicts (both searches read either)
        occ = Occupancy.empty(grid.size, _kernel.AVAILABLE and draw(st.booleans()))
        for p in others:
            occ.add(p)
        table = ConflictTable.from_occupancy(occ, others)
    relaxed = draw(st.booleans())
    return grid, costs, order, horizon, start, goal, cons, table, relaxed


def _run(search, env, start, goal, cons, table, relaxed, max_expansions=None):
    budget = Budget(max_expansions=max_expansions)
    try:
        out = search(env, start, goal, cons, table, budget, relaxed)
    except BudgetExceeded as exc:
        out = exc.reason
    return out, budget.expansions, env.horizon_hits


def _kernel_search(env, start, goal, cons, table, budget, relaxed):
    tab = env.kernel_table(goal, relaxed)
    assert tab is not None  # every drawn packing fits the kernel
    return plan_single_kernel(env, tab, start, cons, table, budget)


@needs_kernel
@settings(max_examples=300, deadline=None)
@given(queries(), st.sampled_from([None, None, 1, 7, 40]))
def test_kernel_equals_python(q, cap):
    grid, costs, order, horizon, start, goal, cons, table, relaxed = q
    compiled = AgentConstraints.compile(cons, grid.size, goal)
    got = [
        _run(
            search,
            LowLevelEnv(grid, order, costs, horizon),
            start,
            goal,
            compiled,
            table,
            relaxed,
            cap,
        )
        for search in (plan_single_python, _kernel_search)
    ]
    assert got[1] == got[0]


@needs_kernel
@settings(max_examples=100, deadline=None)
@given(st.one_of(worlds(), worlds(uniform=True)), st.data())
def test_kernel_heuristic_is_the_backward_dijkstra(world, data):
    grid, costs, order, _ = world
    env = LowLevelEnv(grid, order, costs)
    goal = data.draw(st.sampled_from([int(c) for c in np.flatnonzero(grid.passable.ravel())]))
    packed = backward_dijkstra(grid.neighbors, env.packing.move, goal)
    want = [None if h is None else _tiers(env, h) for h in packed]
    for relaxed in (False, True):
        tab = env.kernel_table(goal, relaxed)
        assert list(_kernel.extension().heuristic(tab)) == want
        # what LowLevelEnv.heuristic returns when the kernel is on
        assert _kernel.extension().packed(tab, env.packing.bits) == packed
        # the wait-aware bound's least step (the kernel's from the goal's component)
        least, _ = env.ranking(relaxed).decode(env.least_step(goal, relaxed))
        assert _kernel.extension().least_step(tab) == _tiers(env, least)


@needs_kernel
@settings(max_examples=150, deadline=None)
@given(worlds(), st.data())
def test_compiled_occupancy_counts_equal_the_python_ones(world, data):
    grid = world[0]
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    n = data.draw(st.integers(1, 5))
    paths = [_walk(grid, rng, data.draw(st.integers(0, 12))) for _ in range(n)]
    ops = data.draw(st.lists(st.tuples(st.integers(0, n - 1), st.sampled_from([1, -1, 2]))))
    py, c = Occupancy.empty(grid.size, False), Occupancy.empty(grid.size, True)
    assert isinstance(py.vertex, dict) and not isinstance(c.vertex, dict)
    for i, sign in [(i, 1) for i in range(n)] + ops:
        py.add(paths[i], sign)
        c.add(paths[i], sign)
        assert c.vertex == py.vertex and c.edge == py.edge
        assert 0 not in py.vertex.values()  # a key is there exactly while its count is not 0
        copy = c.copy()
        assert copy.vertex == py.vertex and copy.edge == py.edge
    # the conflict table built on either reads alike
    table_py = ConflictTable.from_occupancy(py, paths)
    table_c = ConflictTable.from_occupancy(c, paths)
    for t in range(14):
        for v in range(grid.size):
            assert table_c.later_visits(v, t) == table_py.later_visits(v, t)
            for u in (*grid.neighbors[v], v):
                assert table_c.step_conflicts(v, u, t) == table_py.step_conflicts(v, u, t)


@needs_kernel
@settings(max_examples=100, deadline=None)
@given(worlds())
def test_kernel_graph_has_the_grids_neighbours(world):
    grid, costs, order, _ = world
    env = LowLevelEnv(grid, order, costs)
    env.kernel_table(0)
    assert _kernel.extension().neighbors(env._kgraph) == grid.neighbors


@needs_kernel
@settings(max_examples=100, deadline=None)
@given(st.one_of(worlds(), worlds(uniform=True)), st.data())
def test_kernel_step_distances_are_the_breadth_first_ones(world, data):
    grid = world[0]
    target = data.draw(st.integers(0, grid.size - 1))  # blocked targets too
    banned = data.draw(st.sampled_from([-1, *grid.neighbors[target], target]))
    got = _kernel.extension().steps(grid.passable, grid.width, target, banned)
    assert got == grid.step_distances(target, banned)
    assert _kernel.step_distances(grid, target, banned) == got


def _tiers(env: LowLevelEnv, packed: int) -> tuple[int, ...]:
    bits, mask = env.packing.bits, (1 << env.packing.bits) - 1
    return tuple((packed >> (bits * i)) & mask for i in reversed(range(env.packing.width)))


@needs_kernel
def test_kernel_runs_no_constraints_and_shares_tables():
    g = Grid.from_strings(["....", ".@@.", "...."])
    env = LowLevelEnv(g, CostModel.unit(g).order())
    a, b = g.cell((0, 0)), g.cell((3, 2))
    assert env.kernel_table(b) is env.kernel_table(b)
    k = _kernel_search(env, a, b, None, EMPTY_TABLE, None, False)
    assert k == plan_single_python(env, a, b)
    assert k is not None and env.packing.unpack(k.cost) == (5,)


def test_kernel_declines_what_it_cannot_represent():
    g = Grid.from_strings(["..."])
    big = CostModel(g, (Objective("x", np.full((1, 3), float(2**41))),))
    env = LowLevelEnv(g, big.order(), big)
    if _kernel.AVAILABLE:
        assert env.kernel_table(2) is None  # too large a cell cost: the Python search runs
    sp = plan_single(env, 0, 2)
    assert sp is not None and env.packing.unpack(sp.cost) == (2**42,)


def _compiler() -> str | None:
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    return shutil.which(cc)


@pytest.mark.skipif(_compiler() is None, reason="no C compiler: the Python fallback is expected")
def test_the_install_built_the_kernel():
    """With a compiler on the machine, ``pip install -e .`` must have built the kernels
    (a silently failed optional build would leave every run on the slow path)."""
    assert _kernel.AVAILABLE, "rebuild it: make venv (or pip install -e .) with gcc present"


@pytest.mark.parametrize(
    ("mode", "expect"),
    [("python", "False"), ("auto", str(_kernel.AVAILABLE)), ("", str(_kernel.AVAILABLE))],
)
def test_mode_selects_the_implementation(mode, expect):
    env = {**os.environ, "MRCUSSP_KERNEL": mode}
    code = "from planner import _kernel; print(_kernel.ENABLED)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == expect


def test_a_bad_mode_is_a_clear_error():
    env = {**os.environ, "MRCUSSP_KERNEL": "fast"}
    out = subprocess.run(
        [sys.executable, "-c", "import planner.lastar"], env=env, capture_output=True, text=True
    )
    assert out.returncode != 0 and "MRCUSSP_KERNEL must be auto, python or c" in out.stderr
