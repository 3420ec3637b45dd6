"""Door-aware corridor reasoning (``LcbsConfig.door_corridor``, planner.cbs.corridor,
*Doors*): the extended chain's shape, its split next to a door, and LCBS stays optimal."""

from __future__ import annotations

from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st

from planner import Grid
from planner.cbs.corridor import CorridorIndex
from planner.cbs.lex import LexSearch
from planner.lcbs import LcbsConfig
from tests.oracle import assert_oracle_optimum
from tests.test_cbs_corridor import _layered

LIMIT = 120.0
DOORS = replace(LcbsConfig(), door_corridor=True)
PLAIN_CORRIDOR = replace(LcbsConfig(), door_corridor=False)

#: two 3x3 rooms joined by a one-cell door at (3, 1)
ROOMS = ["...@...", ".......", "...@..."]
#: two 2x3 rooms joined by a one-cell door at (2, 1): small enough for the oracle
SMALL = ["..@..", ".....", "..@.."]
LEFT = [(x, y) for x in range(2) for y in range(3)]
RIGHT = [(x, y) for x in range(3, 5) for y in range(3)]


def test_extended_chain_adds_the_two_cells_outside_the_corridor():
    g = Grid.from_strings(ROOMS)
    idx = CorridorIndex(g)
    door = idx.chain(g.cell((3, 1)))
    assert door == (g.cell((3, 1)),)
    ext = idx.extended(door)
    assert ext is not None and sorted(g.xy(c) for c in ext) == [(2, 1), (3, 1), (4, 1)]
    # a loop hanging off (2, 0): both ends of its chain lie next to that one cell
    loop = Grid.from_strings(["....", ".@.@", "...@"])
    lidx = CorridorIndex(loop)
    chain = lidx.chain(loop.cell((0, 0)))
    assert chain is not None and len(chain) == 7
    assert lidx.extended(chain) is None


def test_door_split_for_a_conflict_on_a_room_cell():
    g = Grid.from_strings(ROOMS)
    idx = CorridorIndex(g)
    row = [g.cell((x, 1)) for x in range(7)]
    # a waits two steps at (0,1) and walks to (6,1); b walks (6,1) -> (0,1): they meet
    # at (2,1) at time 4, a room cell next to the door, which is in no corridor
    pa = (row[0], row[0], *row)
    pb = tuple(row[6::-1])
    starts = (row[0], row[6])
    cells = (row[2],)
    assert idx.split(0, 1, cells, starts, (pa, pb)) is None
    sides = idx.split(0, 1, cells, starts, (pa, pb), doors=True)
    assert sides is not None
    sa, sb = sides
    # extended chain (2,1), (3,1), (4,1), K = 3: a's end x_2 = (4,1), b's end x_1 = (2,1)
    assert {g.xy(c.v) for c in sa} == {(4, 1)} and {c.agent for c in sa} == {0}
    assert {g.xy(c.v) for c in sb} == {(2, 1)} and {c.agent for c in sb} == {1}
    # A: t_b = d((6,1), (2,1)) = 4, t'_a = d((0,1), (4,1)) without (3,1)-(4,1) = inf
    # (the door is the only way): a not at (4,1) in [0, 4 + 3 - 1]
    assert sorted(c.t for c in sa) == list(range(7))
    # B: t_a = d((0,1), (4,1)) = 4: b not at (2,1) in [0, 4 + 3 - 1]
    assert sorted(c.t for c in sb) == list(range(7))
    # a robot starting in the door: no split (the proof needs both outside the interior)
    assert idx.split(0, 1, cells, (row[3], row[6]), (tuple(row[3:]), pb), doors=True) is None


@st.composite
def door_instances(draw):
    """Robots crossing the door both ways (at least one each way), 2-3 of them, with 1-2
    objectives of values 0-2 (zero-cost leads included) in a random order."""
    g = Grid.from_strings(SMALL)
    k = draw(st.integers(2, 3))
    ways = [True, False] + [draw(st.booleans()) for _ in range(k - 2)]
    starts: list[tuple[int, int]] = []
    goals: list[tuple[int, int]] = []
    for east in ways:
        src, dst = (LEFT, RIGHT) if east else (RIGHT, LEFT)
        starts.append(draw(st.sampled_from([c for c in src if c not in starts])))
        goals.append(draw(st.sampled_from([c for c in dst if c not in goals])))
    return _layered(draw, g, starts, goals)


@settings(max_examples=25, deadline=None)
@given(door_instances())
def test_lcbs_with_door_splits_equals_bruteforce_optimum(inst):
    problem, order = inst
    res = LexSearch(problem, order, LIMIT, None, DOORS).run()
    assert_oracle_optimum(problem, order, res)


def test_door_rule_changes_the_tree_on_enough_draws():
    """On at least a quarter of 20 draws the door rule takes a corridor split where the
    plain rule takes none (the split of a conflict next to the door), so the property
    above bites."""
    hits: list[bool] = []

    @settings(max_examples=20, deadline=None, database=None)
    @given(door_instances())
    def probe(inst):
        problem, order = inst
        on = LexSearch(problem, order, LIMIT, None, DOORS)
        on.run()
        off = LexSearch(problem, order, LIMIT, None, PLAIN_CORRIDOR)
        off.run()
        hits.append(on.corridor_splits > off.corridor_splits)

    probe()
    print(f"door rule changed the tree on {sum(hits)} of {len(hits)} draws")
    assert sum(hits) >= len(hits) // 4, (sum(hits), len(hits))


def test_steps_equals_the_distance_table_capped():
    """The A* step count the split uses is the BFS table's, and ``min`` with a cap."""
    g = Grid.from_strings(["..@...", ".@..@.", "...@..", "@.....", "..@.@."])
    cells = [c for c in range(g.size) if g.is_free(g.xy(c))]
    for target in cells:
        for banned in (-1, *g.neighbors[target]):
            for cap in (3, 1 << 30):
                idx = CorridorIndex(g)  # fresh: no full table to read from
                table = CorridorIndex(g).distance(target, banned)
                for source in cells:
                    d = table[source]
                    want = (d if d < cap else cap) if d >= 0 else -1
                    got = idx.steps(source, target, banned, cap)
                    # unreachable beyond the cap reads as the cap (both mean "not below it")
                    assert got == want or (d < 0 and got == cap), (source, target, banned)
