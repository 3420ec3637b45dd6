"""Brute-force lexicographic oracle: Dijkstra over joint states, written independently of
the planner (tuple cost vectors, layers read directly, no packing, no CBS).

A joint state is (positions, parked mask). With no constraints the transitions do not
depend on time, so the joint-state graph is finite and Dijkstra with lexicographically
compared cost vectors (non-negative, so monotone) returns the optimum or proves there is
none.
"""

from __future__ import annotations

import heapq
import itertools

from planner.problem import MapfProblem


def oracle_total(problem: MapfProblem, order: tuple[int, ...]) -> tuple[float, ...] | None:
    grid = problem.grid
    objs = problem.costs.objectives
    n = len(objs)
    starts, goals = problem.starts, problem.goals
    k = len(starts)
    full = (1 << k) - 1

    def step_cost(a, b):
        wait = a == b
        vec = []
        for o in objs:
            if wait and o.wait_cost is not None:
                vec.append(float(o.wait_cost))
            else:
                vec.append(float(o.layer[b[1], b[0]]))
        return vec

    def key(vec):
        return tuple(vec[i] for i in order)

    def moves(xy):
        x, y = xy
        out = [xy]
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nxt = (x + dx, y + dy)
            if grid.is_free(nxt):
                out.append(nxt)
        return out

    def parks(pos, mask):
        opts = [mask]
        for i in range(k):
            if not mask >> i & 1 and pos[i] == goals[i]:
                opts += [m | (1 << i) for m in opts]
        return opts

    dist = {}
    heap = []
    cnt = itertools.count()
    zero = [0.0] * n
    for m in parks(tuple(starts), 0):
        s = (tuple(starts), m)
        dist[s] = key(zero)
        heapq.heappush(heap, (key(zero), next(cnt), s, zero))
    while heap:
        d, _, s, vec = heapq.heappop(heap)
        if dist.get(s) != d:
            continue
        pos, mask = s
        if mask == full:
            return tuple(vec)
        options = [[pos[i]] if mask >> i & 1 else moves(pos[i]) for i in range(k)]
        for nxt in itertools.product(*options):
            if len(set(nxt)) < k:
                continue
            if any(
                nxt[i] == pos[j] and nxt[j] == pos[i] and pos[i] != pos[j]
                for i in range(k)
                for j in range(i + 1, k)
            ):
                continue
            nvec = list(vec)
            for i in range(k):
                if not mask >> i & 1:
                    c = step_cost(pos[i], nxt[i])
                    for j in range(n):
                        nvec[j] += c[j]
            for m in parks(nxt, mask):
                ns = (nxt, m)
                kd = key(nvec)
                if ns not in dist or kd < dist[ns]:
                    dist[ns] = kd
                    heapq.heappush(heap, (kd, next(cnt), ns, nvec))
    return None
