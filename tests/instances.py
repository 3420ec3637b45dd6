"""Hypothesis strategies for small random MAPF instances with multi-objective layers."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from planner import CostModel, Grid, MapfProblem, Objective


@st.composite
def small_instances(
    draw,
    max_side: int = 6,
    max_agents: int = 3,
    max_objectives: int = 3,
    min_objectives: int = 1,
    values: tuple[int, ...] = (0, 0, 1, 2),
    uniform_first: bool = False,
):
    """A grid of at most ``max_side`` squared cells, 2..``max_agents`` robots, random layers.

    Layer values are drawn from ``values``; ``uniform_first`` makes objective 0 cost 1
    everywhere (like salp's energy), so that the other tiers decide among many ties.
    """
    w = draw(st.integers(2, max_side))
    h = draw(st.integers(2, max_side))
    free = draw(
        st.lists(st.sampled_from([True, True, True, False]), min_size=w * h, max_size=w * h)
    )
    cells = np.array(free, dtype=bool).reshape(h, w)
    free_xy = [(x, y) for y in range(h) for x in range(w) if cells[y, x]]
    k = draw(st.integers(2, max_agents))
    if len(free_xy) < k:
        cells[:, :] = True
        free_xy = [(x, y) for y in range(h) for x in range(w)]
    starts = draw(st.permutations(free_xy).map(lambda p: p[:k]))
    goals = draw(st.permutations(free_xy).map(lambda p: p[:k]))
    n = draw(st.integers(min_objectives, max_objectives))
    grid = Grid(cells)
    objs = []
    for i in range(n):
        if uniform_first and i == 0:
            objs.append(Objective("o0", np.ones((h, w))))
            continue
        vals = draw(st.lists(st.sampled_from(values), min_size=w * h, max_size=w * h))
        objs.append(Objective(f"o{i}", np.array(vals, dtype=float).reshape(h, w)))
    problem = MapfProblem(grid, CostModel(grid, tuple(objs)), starts, goals)
    order = tuple(draw(st.permutations(list(range(n)))))
    return problem, order
