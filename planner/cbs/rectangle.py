"""Rectangle reasoning: barrier constraints for two robots on shortest routes (Li et al.
AAAI 2019), in its lexicographic form for LCBS (see :func:`rectangle_split`).
"""

from __future__ import annotations

from collections.abc import Sequence

from planner.cbs.conflicts import Conflict, Side
from planner.constraints import Constraint, Kind


def violates(path: Sequence[int], side: Side) -> bool:
    """Is the robot of ``path`` (parked at its end afterwards) at one of the cells?"""
    end = len(path) - 1
    return any(path[c.t if c.t < end else end] == c.v for c in side)


def rectangle_split(
    w: int,
    starts: Sequence[int],
    goals: Sequence[int],
    paths: Sequence[Sequence[int]],
    c: Conflict,
) -> tuple[Side, Side] | None:
    """Barrier constraints for a vertex conflict of two robots on shortest routes.

    Applies when both robots reach the conflict cell ``v`` at time ``t`` equal to their
    Manhattan distance from their starts, coming from the same quadrant. Mirror the grid
    so both move right and down; then one robot (*top*) starts in column ``X0`` at row
    ``Y0 - D`` and the other (*left*) in row ``Y0`` at column ``X0 - D``. For a rectangle
    ``R = [X0, X1] x [Y0, Y1]`` around ``v``, barrier ``B_top`` is "not at ``(x, Y1)`` at
    its earliest time" for every ``x`` in ``[X0, X1]`` and ``B_left`` "not at ``(X1, y)``
    at its earliest time" for every ``y`` in ``[Y0, Y1]``.

    Soundness: a robot at a cell at its Manhattan distance from its start got there
    monotonically, so top violating ``B_top`` crosses ``R`` top to bottom and left
    violating ``B_left`` crosses it left to right; two 4-connected crossings of a
    rectangle share a cell, and both are there at their earliest times, which are equal
    (both equal the distance from the start, and the ``D`` offsets cancel). So every
    conflict-free plan satisfies ``B_top`` or ``B_left``: the two children lose no
    solution. Both current paths violate their barrier (checked), so each child
    excludes them. The rectangle reaches toward the goals so that the barriers cut all
    the robots' shortest routes (the conflict turns cardinal); obstacles do not matter.
    """

    if c.kind is not Kind.VERTEX:
        return None
    a, b, t, v = c.a, c.b, c.t, c.v
    vx, vy = v % w, v // w
    sa, sb, ga, gb = starts[a], starts[b], goals[a], goals[b]
    ax, ay, bx, by = sa % w, sa // w, sb % w, sb // w
    if abs(vx - ax) + abs(vy - ay) != t or abs(vx - bx) + abs(vy - by) != t:
        return None
    if (vx - ax) * (vx - bx) < 0 or (vy - ay) * (vy - by) < 0:
        return None  # they come from opposite sides
    fx = -1 if vx < ax or vx < bx else 1
    fy = -1 if vy < ay or vy < by else 1
    if (ax - bx) * fx >= 0:  # in the mirrored frame a starts right of b: a is top
        top, left, tx, ty, lx, ly, gt, gl = a, b, ax, ay, bx, by, ga, gb
    else:
        top, left, tx, ty, lx, ly, gt, gl = b, a, bx, by, ax, ay, gb, ga
    tx, ty, lx, ly = tx * fx, ty * fy, lx * fx, ly * fy
    x0, y0 = tx, ly
    far_x = min((gt % w) * fx, (gl % w) * fx)
    far_y = min((gt // w) * fy, (gl // w) * fy)
    for x1, y1 in ((max(vx * fx, far_x), max(vy * fy, far_y)), (vx * fx, vy * fy)):
        s_top = tuple(
            Constraint(Kind.VERTEX, top, (x - x0) + (y1 - ty), (y1 * fy) * w + x * fx, other=left)
            for x in range(x0, x1 + 1)
        )
        s_left = tuple(
            Constraint(Kind.VERTEX, left, (x1 - lx) + (y - y0), (y * fy) * w + x1 * fx, other=top)
            for y in range(y0, y1 + 1)
        )
        if violates(paths[top], s_top) and violates(paths[left], s_left):
            return (s_top, s_left) if top == a else (s_left, s_top)
    return None
