"""Robotarium scripts from mrcussp missions: the mission, its checks, and the script text.

A :class:`Mission` is what a script needs: a domain, the robots' cells step by step (both
stages), and the belief over time. It comes from a finished live mission's replay
(:func:`mission_from_replay`, the JSON ``mrcussp demo`` writes) or from a simulated
``mrcussp run`` (:func:`mission_from_run`). :func:`export_script` checks it and writes the
script (the template :mod:`mrcussp.robotarium.script` with the mission's data block).

Guarantee: a script is written only for trajectories the planner's validator accepts
(every step a wait or a 4-connected move onto a free cell, no vertex or swap conflict) on a
grid that fits the 3.2 m x 2.0 m arena at 0.2 m per cell; anything else raises
:class:`ExportError` naming the first problem.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

from planner.arena import ARENA_M, CELL_M, MAX_CELLS, fits
from planner.belief import update
from planner.domain import Domain
from planner.grid import XY
from planner.observation import bayes_update, team_likelihood
from planner.problem import MapfProblem
from planner.validate import validate_plan

MAX_ROBOTS = 50  #: the simulator's limit
BEGIN, END = "# --- mission data (generated) ---", "# --- end of mission data ---"


class ExportError(ValueError):
    """The mission cannot become a Robotarium script (the message says why)."""


@dataclass(frozen=True)
class Mission:
    domain: Domain
    robots: tuple[str, ...]
    waypoints: tuple[tuple[XY, ...], ...]  #: ``waypoints[t][i]``: robot i's cell at step t
    belief: tuple[tuple[int, tuple[float, ...]], ...]  #: (step, probs in context order)
    title: str


def _pad(paths: Sequence[Sequence[XY]]) -> tuple[tuple[XY, ...], ...]:
    """Per-step joint cells; a path that ends early stays at its last cell."""
    if not paths or any(not p for p in paths):
        raise ExportError("every robot needs a trajectory of at least one cell")
    horizon = max(len(p) for p in paths)
    full = [list(p) + [p[-1]] * (horizon - len(p)) for p in paths]
    return tuple(tuple(full[i][t] for i in range(len(full))) for t in range(horizon))


def _cells(raw: Any, robot: str) -> list[XY]:
    try:
        return [(int(c[0]), int(c[1])) for c in raw]
    except (TypeError, ValueError, IndexError, KeyError):
        raise ExportError(f"trajectory of {robot!r} is not a list of [x, y] cells") from None


def mission_from_replay(replay: Mapping[str, Any], domain: Domain) -> Mission:
    """A mission from a replay document (``format: mrcussp-mission-replay``)."""
    if replay.get("format") != "mrcussp-mission-replay":
        raise ExportError("not a mission replay (its 'format' is not mrcussp-mission-replay)")
    trajs = replay.get("trajectories")
    if not isinstance(trajs, dict) or not trajs:
        raise ExportError("the replay has no trajectories")
    robots = tuple(trajs)
    paths = [_cells(trajs[r], r) for r in robots]
    names = domain.context_names
    belief = [(0, tuple(domain.prior.probs))]
    for ev in replay.get("events", []):
        if isinstance(ev, dict) and ev.get("type") == "belief":
            data = ev.get("data", {})
            b = data.get("belief", {})
            if set(b) != set(names):
                raise ExportError(f"belief event names {sorted(b)}, the domain has {names}")
            belief.append((int(data.get("step", 0)), tuple(float(b[c]) for c in names)))
    info = replay.get("mission", {})
    title = (
        f"{info.get('id', 'mission')}: {domain.name}, true context {info.get('true_context')},"
        f" inferred {info.get('inferred_context')}"
    )
    return Mission(domain, robots, _pad(paths), tuple(belief), title)


def mission_from_run(domain: Domain, result: Any) -> Mission:
    """A mission from a :class:`planner.pipeline.PipelineResult` (the belief replayed from
    its observations with Eq. 1; it ends at the run's final belief)."""
    robots = tuple(f"r{i}" for i in range(len(result.trajectories)))
    b = domain.prior
    belief = [(0, tuple(b.probs))]
    index = {lm.name: i for i, lm in enumerate(domain.landmarks)}
    for o in result.inference.observations:
        if o.readings:  # a noisy landmark: the team's readings' likelihoods, as the run did
            model = domain.observation_model(index[o.landmark])
            b = bayes_update(b, team_likelihood(model, o.readings), o.landmark)
        else:
            b = update(b, o.member)
        belief.append((o.time, tuple(b.probs)))
    title = (
        f"mrcussp run {domain.name}: true context {result.true_context},"
        f" inferred {result.inferred_context}, seed {result.seed}"
    )
    return Mission(domain, robots, _pad(result.trajectories), tuple(belief), title)


def check(mission: Mission) -> None:
    """Raise :class:`ExportError` unless the mission fits the arena and is conflict-free."""
    g = mission.domain.grid
    if not fits((g.width, g.height)):
        raise ExportError(
            f"a {g.width}x{g.height} grid does not fit the {ARENA_M[0]} m x {ARENA_M[1]} m arena"
            f" at {CELL_M} m per cell (at most {MAX_CELLS[0]}x{MAX_CELLS[1]})"
        )
    n = len(mission.robots)
    if not 1 <= n <= MAX_ROBOTS:
        raise ExportError(f"{n} robots: the Robotarium takes 1..{MAX_ROBOTS}")
    paths = [[step[i] for step in mission.waypoints] for i in range(n)]
    problem = MapfProblem(
        g, mission.domain.costs, tuple(p[0] for p in paths), tuple(p[-1] for p in paths)
    )
    bad = validate_plan(problem, paths)
    if bad:
        raise ExportError(
            f"the trajectories are not a valid joint plan ({len(bad)} violations),"
            f" first: {bad[0].kind}: {bad[0].message}"
        )


def wait_for(before: Sequence[XY], after: Sequence[XY]) -> list[list[int]]:
    """For one step: ``out[i]`` lists the robots that must leave robot i's next cell first.

    Robot i waits for j when i moves into the cell j holds before the step. Each robot waits
    for at most one other and is waited for by at most one, so the waits form chains and
    cycles; robots on a cycle (a rotation, never a swap in a valid plan) wait for no one.

    >>> wait_for([(0, 0), (1, 0)], [(1, 0), (2, 0)])
    [[1], []]
    >>> wait_for([(0, 0), (1, 0), (1, 1), (0, 1)], [(1, 0), (1, 1), (0, 1), (0, 0)])
    [[], [], [], []]
    """
    holder = {c: j for j, c in enumerate(before)}
    nxt: dict[int, int] = {}
    for i, c in enumerate(after):
        j = holder.get(c)
        if j is not None and j != i and before[i] != c:
            nxt[i] = j
    on_cycle: set[int] = set()
    for i in nxt:
        seen = [i]
        j = nxt[i]
        while j in nxt and j not in seen:
            seen.append(j)
            j = nxt[j]
        if j == i:
            on_cycle.update(seen)
    return [[] if i in on_cycle or i not in nxt else [nxt[i]] for i in range(len(after))]


def _data_block(mission: Mission, headless: bool) -> str:
    d = mission.domain
    g = d.grid
    steps = mission.waypoints
    still: list[list[int]] = [[] for _ in mission.robots]
    waits = [still] + [wait_for(steps[t - 1], steps[t]) for t in range(1, len(steps))]
    obstacles = [(x, y) for y in range(g.height) for x in range(g.width) if not g.is_free((x, y))]
    landmarks = [(lm.name, list(lm.slots)) for lm in d.landmarks]
    belief = [(t, [round(p, 6) for p in probs]) for t, probs in mission.belief]
    lines = [
        BEGIN,
        f"TITLE = {mission.title!r}",
        f"SHOW_FIGURE = {not headless}",
        f"SIM_IN_REAL_TIME = {not headless}",
        f"COLUMNS, ROWS = {g.width}, {g.height}",
        f"ROBOTS = {list(mission.robots)!r}",
        "#: WAYPOINTS[t][i]: robot i's cell (col, row) at step t",
        "WAYPOINTS = [",
        *(f"    {list(s)!r}," for s in steps),
        "]",
        "#: WAIT_FOR[t][i]: robots that must leave robot i's step-t cell before it enters",
        "WAIT_FOR: list[list[list[int]]] = [",
        *(f"    {w!r}," for w in waits),
        "]",
        f"OBSTACLES = {obstacles!r}",
        "#: (name, slot cells)",
        f"LANDMARKS = {landmarks!r}",
        f"CONTEXTS = {list(d.context_names)!r}",
        "#: (step, probabilities in CONTEXTS order): the belief from that step on",
        f"BELIEF = {belief!r}",
        END,
    ]
    return "\n".join(lines)


def export_script(mission: Mission, *, headless: bool = False) -> str:
    """The script's text: the template with ``mission``'s data (checked first)."""
    check(mission)
    template = resources.files("mrcussp.robotarium").joinpath("script.py").read_text()
    head, rest = template.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    head = head.replace(
        "(the template of ``mrcussp robotarium export``)", "(by ``mrcussp robotarium export``)"
    )
    return head + _data_block(mission, headless) + tail
