"""The anytime loop: first plan, certified bound, large-neighbourhood search (MAPF-LNS).

Paper notation: ``theta`` is the lexicographic order; ``c_i`` robot i's cost vector,
``c_i*`` its LA* optimum alone on the map; every vector is packed under ``theta`` into one
integer (:class:`planner.costs.Packing`), so sums and comparisons are exact lexicographic
ones.

Algorithm (Li et al. 2021, MAPF-LNS, with the lexicographic order in place of
sum-of-costs):

1. ``LB = sum_i c_i*``: a certified lower bound. Each ``c_i >=_theta c_i*`` and lexicographic
   order is compatible with addition, so every conflict-free plan has
   ``sum_i c_i >=_theta LB``. ``c_i* = h_{g_i}(s_i)`` is read off the per-goal
   cost-to-go tables (:mod:`.distance`), with no search. Its leading component bounds
   the leading objective's total outright; a lower component bounds that objective only
   among plans tied above it.
2. A first plan by LaCAM with PIBT under the order (:mod:`.lacam`, Okumura 2022/2023):
   fast on hundreds of robots but greedy; when it fails (a plan past the ``horizon``, or no
   plan within its share of the budget, half of what is left) by prioritised planning
   with LA* (:mod:`.prioritized`) instead (:attr:`AnytimeConfig.first`). After a LaCAM
   plan, prioritised planning gets an eighth of what is left (``polish_share``): on moderately
   dense teams it starts LNS from a far lower total (random-32-32-10, 200 robots: 6599 ->
   4863 against a bound of 4379), on dense ones it fails and LaCAM's plan stays. Then,
   if ``restart_share`` is set (off by default), LaCAM is re-run from other seeds in that
   share of what is left (:func:`.lacam.lacam_restarts`: each run stops once its certified
   cost bound reaches the best total so far).
2b. The bound is raised by the LCBS optima of disjoint groups of conflicting robots
   (:func:`.bound.group_bound`, ``group_sizes``), or, with no group sizes, of pairs over a
   matching (:func:`.bound.pairwise_bound`); it stays certified. It runs once, when only a
   ``pairwise_share`` of what was left before LNS remains (``bound_last``; LNS iterations
   stop short of that point), or before LNS: LNS gains most early on, so the bound's
   seconds cost the plan least at the end.
3. Repeat until the budget ends or the plan's total equals ``LB`` (then it is proved
   lexicographically optimal: status ``optimal``): destroy a neighbourhood
   (:mod:`.neighbourhood`, kind chosen by ALNS weights; by another roulette, joined by the
   robots that cross its robots' goals late, :func:`.neighbourhood.with_goal_crossers`;
   optionally of an adaptive size), replan its robots in a random order
   by *prioritised planning* with the others fixed as moving obstacles, and keep the new
   paths only if the packed total does not increase (``accept_ties``; else only if it
   strictly decreases): an equal total is a plateau move, whatever ties it is the best
   total so far, so the anytime curve still never rises. Each
   robot's LA* search gets the cost limit under which the neighbourhood can still win
   (:func:`.prioritized.plan_in_order`), so a hopeless one stops early. An
   iteration that spends more than ``iteration_expansions`` LA* expansions per free cell
   is given up.

Replanner: prioritised planning with LA*, MAPF-LNS's own default replanner. It is NOT LCBS:
the public LCBS API (:func:`planner.lcbs.lcbs`) takes no fixed external paths, so a
neighbourhood cannot be re-solved optimally against the fixed robots with it.

On budget expiry the answer is ``feasible`` with the best plan found (never an empty
timeout once a plan exists), its total, ``LB`` and the gap.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence

from planner.anytime.bound import GroupBound, PairwiseBound, group_bound, pairwise_bound
from planner.anytime.config import (
    DEFAULT_SECONDS,
    AnytimeConfig,
    AnytimeSolve,
    FirstPlan,
    Progress,
    neighbourhood_size,
)
from planner.anytime.distance import DistanceTables
from planner.anytime.lacam import Exhausted, lacam, lacam_restarts
from planner.anytime.neighbourhood import (
    SIZES,
    Adaptive,
    Kind,
    PlanIndex,
    by_area,
    by_cost,
    by_random,
    by_random_walk,
    with_goal_crossers,
)
from planner.anytime.prioritized import Stalled, first_plan, optima, plan_in_order
from planner.anytime.reservation import Reservation
from planner.budget import Budget, BudgetExceeded
from planner.costs import Number
from planner.lastar import LowLevelEnv, SinglePath
from planner.problem import MapfProblem
from planner.result import PlanResult, SearchStats, Status, StopReason


def anytime(
    problem: MapfProblem,
    order: Sequence[int] | None = None,
    *,
    time_limit: float | None = None,
    max_expansions: int | None = None,
    horizon: int | None = None,
    config: AnytimeConfig | None = None,
    on_progress: Callable[[Progress], None] | None = None,
) -> AnytimeSolve:
    """Anytime lexicographic planning under ``order`` with a certified lower bound.

    Stops at ``time_limit`` seconds or ``max_expansions`` LA* expansions (with neither,
    after :data:`DEFAULT_SECONDS`), or at once when the gap is 0. ``on_progress`` is called
    with the first plan and with every improvement.
    """
    cfg = config or AnytimeConfig()
    seconds = time_limit
    if seconds is None and max_expansions is None:
        seconds = DEFAULT_SECONDS
    budget = Budget(seconds, max_expansions)
    cm = problem.costs
    lex = cm.order(order)
    env = LowLevelEnv(problem.grid, lex, cm, horizon)
    pk = env.packing
    starts, goals = problem.start_cells, problem.goal_cells
    k = problem.num_agents
    rng = random.Random(cfg.seed)
    names = cm.names

    def result(status: Status, reason: StopReason, **kw: object) -> PlanResult:
        return PlanResult(
            status=status,
            reason=reason,
            order=lex.ranks,
            objective_names=names,
            horizon=horizon,
            algorithm="anytime",
            stats=SearchStats(
                seconds=budget.elapsed(),
                low_level_searches=searches,
                low_level_expansions=budget.expansions,
            ),
            **kw,  # type: ignore[arg-type]
        )

    searches = 0
    tables = DistanceTables(env)
    opt: list[SinglePath | None] = []
    if horizon is None:  # c_i* = h_{g_i}(s_i): no search
        tables.prefetch(goals)
        budget.check()
        h0 = [int(tables.row(g)[s]) for s, g in zip(starts, goals, strict=True)]
        reachable = all(x != tables.unreachable for x in h0)
        best_single = [tables.packed(x) for x in h0]
    else:  # the horizon caps arrival times: the optimum within it is an LA* search
        try:
            opt = optima(env, starts, goals, budget)
        except BudgetExceeded as stop:
            return AnytimeSolve(result(Status.TIMEOUT, stop.reason))
        searches = k
        reachable = all(p is not None for p in opt)
        best_single = [p.cost for p in opt if p is not None]
    if not reachable:
        # a robot that cannot reach its goal alone (within the horizon) cannot in any plan
        limited = horizon is not None
        return AnytimeSolve(
            result(Status.INFEASIBLE, StopReason.EXHAUSTED, horizon_limited=limited)
        )
    lb_q = pk.unpack(sum(best_single))
    lower = cm.to_units(lb_q)

    def units(packed_total: int) -> tuple[tuple[Number, ...], tuple[Number, ...]]:
        q = pk.unpack(packed_total)
        return cm.to_units(q), cm.to_units(tuple(a - b for a, b in zip(q, lb_q, strict=True)))

    trace: list[Progress] = []

    def report(it: int, kind: str, packed_total: int, planner: str = "") -> None:
        tot, gap = units(packed_total)
        p = Progress(budget.elapsed(), it, tot, lower, gap, kind, planner)
        trace.append(p)
        if on_progress is not None:
            on_progress(p)

    paths: dict[int, SinglePath] | None = None
    restarts = 0
    method = FirstPlan.LACAM
    if cfg.first is FirstPlan.LACAM:
        try:
            paths = _first_by_lacam(env, tables, starts, goals, budget, horizon, cfg.seed)
        except Exhausted:  # LaCAM is complete: no plan exists
            return AnytimeSolve(result(Status.INFEASIBLE, StopReason.EXHAUSTED, lower_bound=lower))
        except BudgetExceeded as stop:  # the whole budget went on LaCAM
            return AnytimeSolve(result(Status.TIMEOUT, stop.reason, lower_bound=lower))
    if paths is not None:
        res = Reservation(env.grid.size)
        for a, p in paths.items():
            res.add(a, p.cells)
    else:
        method = FirstPlan.PRIORITIZED
        sign = 1 if cfg.shortest_first else -1
        priority = sorted(range(k), key=lambda a: sign * best_single[a])
        try:
            if not opt:
                opt = optima(env, starts, goals, budget)
                searches += k
            alone = [p for p in opt if p is not None]
            paths, res, restarts = first_plan(env, starts, goals, priority, alone, rng, budget)
        except BudgetExceeded as stop:
            return AnytimeSolve(result(Status.TIMEOUT, stop.reason, lower_bound=lower))
        searches += k
    first_s = budget.elapsed()
    cur: dict[int, SinglePath] = dict(paths)
    total = sum(p.cost for p in cur.values())
    report(0, "first", total, method.value)
    if method is FirstPlan.LACAM and cfg.polish_share > 0 and horizon is None and k > 1:
        # PIBT is greedy: prioritised planning, when it succeeds in its share of the
        # budget, usually starts LNS from a much lower total (kept only if lower)
        sign = 1 if cfg.shortest_first else -1
        priority = sorted(range(k), key=lambda a: sign * best_single[a])
        alone = [
            SinglePath(tables.descend(starts[a], goals[a]), best_single[a], 0) for a in range(k)
        ]
        share = _share(budget, cfg.polish_share)
        try:
            pp, pp_res, restarts = first_plan(
                env, starts, goals, priority, alone, rng, share, int(cfg.polish_failures * k)
            )
            searches += k
            pp_total = sum(p.cost for p in pp.values())
            if pp_total < total:
                cur, res, total = dict(pp), pp_res, pp_total
                report(0, FirstPlan.PRIORITIZED.value, total)
        except (BudgetExceeded, Stalled):
            pass
        finally:
            budget.expansions += share.expansions
    lacam_again = method is FirstPlan.LACAM and horizon is None and pk.unpack(total) != lb_q
    if lacam_again and cfg.restart_share > 0 and k > 1:
        share = _share(budget, cfg.restart_share)  # a best-of-many over LaCAM's seeds
        for again in lacam_restarts(env, tables, starts, goals, total, budget=share, seed=cfg.seed):
            cur, total = dict(enumerate(again)), sum(p.cost for p in again)
            res = Reservation(env.grid.size)
            for a, p in cur.items():
                res.add(a, p.cells)
            report(0, "restart", total, method.value)
        budget.expansions += share.expansions
    # the bound is raised once, in the last ``pairwise_share`` of what is left now
    # (``bound_last``), or here, before LNS
    bound_due = cfg.pairwise_share > 0 and k > 1 and pk.unpack(total) != lb_q
    reserve = _share(budget, cfg.pairwise_share)  # its size: time and expansions
    if bound_due and not cfg.bound_last:
        raised = _raised_bound(problem, env, tables, _share(budget, cfg.pairwise_share), cfg)
        budget.expansions += raised[1]
        bound_due = False
        if raised[0] is not None:
            lb_q = raised[0]
            lower = cm.to_units(lb_q)
            report(0, "bound", total)
    adaptive: Adaptive[Kind] = Adaptive(rng, cfg.gamma)
    hood_size = cfg.neighbourhood or neighbourhood_size(k, problem.grid.free_cells)
    arms = sorted({min(n, k) for n in SIZES}) if cfg.adaptive_size else [min(hood_size, k)]
    sizes: Adaptive[int] = Adaptive(rng, cfg.gamma, arms=arms)
    crossing: Adaptive[bool] = Adaptive(rng, cfg.gamma, arms=(False, True))
    tabu: set[int] = set()
    lead_unit = 1 << (pk.bits * (pk.width - 1))  # one unit of the leading tier, packed
    it = accepted = 0
    tie = 1 if cfg.accept_ties else 0  # accept new paths of equal total (a plateau move)
    reason = StopReason.SOLVED
    size_v = problem.grid.size
    index = PlanIndex(size_v)  # who is where in ``cur``
    for a in range(k):
        index.add(a, cur[a].cells)
    after: list[int] = []  # solo arrival times
    if cfg.goal_crossers:
        after = [len(tables.descend(starts[a], goals[a])) - 1 for a in range(k)]
    cells = [cur[a].cells for a in range(k)]  # kept up to date with ``cur``
    delays = [(cur[a].cost - best_single[a]) // lead_unit for a in range(k)]
    try:
        while pk.unpack(total) != lb_q:
            it += 1
            budget.check()
            if bound_due and _left(budget, reserve):  # the bound's turn
                raised = _raised_bound(problem, env, tables, _share(budget, 1.0), cfg)
                budget.expansions += raised[1]
                bound_due = False
                if raised[0] is not None:
                    lb_q = raised[0]
                    lower = cm.to_units(lb_q)
                    report(it, "bound", total)
                    if pk.unpack(total) == lb_q:
                        break
            kind = adaptive.choose()
            size = sizes.choose() if len(arms) > 1 else arms[0]
            if kind is Kind.COST:
                hood = by_cost(delays, size, rng)
            elif kind is Kind.RANDOM_WALK:
                hood = by_random_walk(problem.grid, cells, delays, size, tabu, rng, index)
            elif kind is Kind.AREA:
                hood = by_area(problem.grid, index, size, rng)
            else:
                hood = by_random(k, size, rng)
            cross = cfg.goal_crossers and crossing.choose()
            if cross:
                last = res.last_time  # (``res`` holds every path here)
                hood = with_goal_crossers(hood, goals, after, index.who, size_v, last, 2 * size)
            old = sum(cur[a].cost for a in hood)
            for a in hood:
                res.remove(a)
            replan = sorted(hood)
            rng.shuffle(replan)
            step = _share(budget, 1.0)  # this iteration's budget, capped below
            if bound_due:  # ... and ending where the bound's share begins
                _cut(step, reserve)
            if cfg.iteration_expansions is not None:
                cap = max(100_000, cfg.iteration_expansions * problem.grid.free_cells)
                step.max_expansions = (
                    cap if step.max_expansions is None else min(step.max_expansions, cap)
                )
            try:
                new, failed = plan_in_order(
                    env, starts, goals, replan, res, step, cap=old + tie, lower=best_single
                )
            except BudgetExceeded:  # too costly a neighbourhood: give it up
                new, failed = {}, -1
            finally:
                budget.expansions += step.expansions
            budget.check()
            searches += len(new) + (failed is not None)
            gain = 0
            if failed is None and sum(p.cost for p in new.values()) < old + tie:
                gain = old - sum(p.cost for p in new.values())
                for a in new:
                    index.remove(a, cur[a].cells)
                for a, p in new.items():
                    index.add(a, p.cells)
                cur.update(new)
                for a in new:
                    cells[a] = new[a].cells
                    delays[a] = (new[a].cost - best_single[a]) // lead_unit
                total -= gain
                accepted += gain > 0  # improvements (a tie is kept but not counted)
            else:
                for a in new:
                    res.remove(a)
                for a in hood:
                    res.add(a, cur[a].cells)
            adaptive.update(kind, gain / lead_unit / len(hood))
            if cfg.goal_crossers:
                crossing.update(cross, gain / lead_unit / len(hood))
            if len(arms) > 1:  # improvement per thousand expansions of this iteration
                sizes.update(size, 1000 * gain / lead_unit / max(step.expansions, 1))
            if gain:
                report(it, kind.value, total)
    except BudgetExceeded as stop:
        reason = stop.reason  # ``cur`` is still the best complete plan
    status = Status.OPTIMAL if pk.unpack(total) == lb_q else Status.FEASIBLE
    if status is Status.OPTIMAL:
        reason = StopReason.SOLVED
    grid = problem.grid
    plan = tuple(tuple(grid.xy(c) for c in cur[a].cells) for a in range(k))
    costs = tuple(cm.to_units(pk.unpack(cur[a].cost)) for a in range(k))
    out = result(
        status,
        reason,
        paths=plan,
        costs=costs,
        total=units(total)[0],
        lower_bound=lower,
    )
    return AnytimeSolve(
        out,
        tuple(trace),
        first_s,
        it,
        accepted,
        restarts,
        {kd.value: w for kd, w in adaptive.weights.items()},
        method.value,
    )


def _first_by_lacam(
    env: LowLevelEnv,
    tables: DistanceTables,
    starts: Sequence[int],
    goals: Sequence[int],
    budget: Budget,
    horizon: int | None,
    seed: int,
) -> dict[int, SinglePath] | None:
    """LaCAM's plan under half of what is left of ``budget`` (``None``: it did not fit).

    Raises :class:`.lacam.Exhausted` (no plan exists) only without a horizon, and
    :class:`BudgetExceeded` when the whole budget is spent.
    """
    share = _share(budget, 1 / 2)
    try:
        plan = lacam(env, tables, starts, goals, budget=share, seed=seed)
    except BudgetExceeded:
        plan = None
    except Exhausted:
        if horizon is not None:  # the horizon may still leave PP nothing: let it say so
            plan = None
        else:
            raise
    finally:
        budget.expansions += share.expansions
    if plan is None or (horizon is not None and max(len(p.cells) for p in plan) - 1 > horizon):
        budget.check()  # nothing left for prioritised planning: a timeout
        return None
    return dict(enumerate(plan))


def _raised_bound(
    problem: MapfProblem,
    env: LowLevelEnv,
    tables: DistanceTables,
    share: Budget,
    cfg: AnytimeConfig,
) -> tuple[tuple[int, ...] | None, int]:
    """The raised bound (``None``: not raised) and the expansions it took, in ``share``.

    Pairs over a matching (:func:`.bound.pairwise_bound`) get half of ``share``, conflict
    groups (:func:`.bound.group_bound`) the rest, and the larger bound under the order is
    kept (a maximum of lower bounds is one). Neither dominates: random-32-32-10 with 400
    robots, groups of 32 raise the solo sum 8629 to 8740 and pairs to 8658;
    warehouse-20-40-10-2-2 with 300 robots and 3 objectives, pairs raise the leading tier
    by 2 and groups (whose LCBS stop on their budgets there) not at all.
    """
    ranks = env.order.ranks
    first = _share(share, 1 / 2 if cfg.group_sizes else 1.0)
    best: PairwiseBound | GroupBound = pairwise_bound(
        problem, env, tables, first, max_pairs=cfg.max_pairs
    )
    share.expansions += first.expansions
    if best.infeasible:  # (cannot be: a plan exists)
        return None, share.expansions
    if cfg.group_sizes:
        rest = _share(share, 1.0)
        gb = group_bound(problem, env, tables, rest, sizes=cfg.group_sizes)
        share.expansions += rest.expansions
        if not gb.infeasible and [gb.bound[o] for o in ranks] > [best.bound[o] for o in ranks]:
            best = gb
    if best.bound == best.solo:
        return None, share.expansions
    return best.bound, share.expansions


def _left(budget: Budget, reserve: Budget) -> bool:
    """Whether no more than ``reserve``'s time or expansions are left of ``budget``."""
    if reserve.seconds is not None and budget.seconds is not None:
        if budget.seconds - budget.elapsed() <= reserve.seconds:
            return True
    if reserve.max_expansions is not None and budget.max_expansions is not None:
        return budget.max_expansions - budget.expansions <= reserve.max_expansions
    return False


def _cut(step: Budget, reserve: Budget) -> None:
    """Shorten ``step`` (a fresh share of all that is left) by ``reserve``'s size."""
    if step.seconds is not None and reserve.seconds is not None:
        step.seconds = max(step.seconds - reserve.seconds, 0.0)
    if step.max_expansions is not None and reserve.max_expansions is not None:
        step.max_expansions = max(step.max_expansions - reserve.max_expansions, 0)


def _share(budget: Budget, fraction: float) -> Budget:
    """A fresh budget of ``fraction`` of what is left of ``budget`` (time and expansions)."""
    left_s = None if budget.seconds is None else (budget.seconds - budget.elapsed()) * fraction
    left_x = None
    if budget.max_expansions is not None:
        left_x = int((budget.max_expansions - budget.expansions) * fraction)
    return Budget(left_s, left_x)
