"""LCBS on MovingAI benchmark maps: success rate and median seconds at a time budget.

    python -m bench.lcbs_movingai --ladder [--budget 20] [--instances 5] [--max-k K]
                                  [--maps ...] [--jobs 1] [--out FILE]
    python -m bench.lcbs_movingai [--robots 5,10,20,30,40,50] [--budget 30] [--instances 5]
                                  [--objectives 1,3] [--maps ...] [--jobs 2] [--out FILE]
                                  [--ablation]

``--ladder`` (issue #14) is the shared scenarios' ladder against CBSH2-RTC: room-32-32-4,
maze-32-32-2 and empty-32-32, one objective (sum of costs), k = 10, 20, 30, ... until no
instance of a k is solved (or ``--max-k``). Each row shows LCBS's count and median seconds
next to CBSH2-RTC's, read from ``../shared/data/peers/cbsh2rtc-shared.jsonl`` (never
hard-coded), the ratio of the two medians over the instances both solved (and the same
with LCBS's CPU seconds of the solve, ``time.process_time``, which a loaded machine inflates
far less than wall seconds), and whether every instance both solved has LCBS's sum of costs
equal to CBSH2-RTC's proven optimum (a mismatch makes the command exit 1).

Maps with scenarios (room-32-32-4, maze-32-32-2, empty-32-32) use instance i = the first N
rows of ``<map>-even-i.scen``; random-32-32-10 and warehouse-20-40-10-2-2 use seeded random
distinct starts and goals. With 3 objectives the layers are seeded random integers 1-5 and
the order is 0,1,2. Each run is a separate process bounded by the budget (the planner's own
deadline; the process is killed at budget + 10 s and reported ``killed``). A run whose
process raises or dies is reported ``crashed`` with the first line of its error, never as a
timeout. Seconds are the solve alone (no process start or file parsing), like CBSH2-RTC's
``runtime`` column. A map/objective series stops growing N once no instance of a size is
solved. ``--ablation`` reruns the 3-objective, 20-robot random-32-32-10 instances with each
speed-up switched off in turn. The data live in ``../shared`` beside the clone
(``MRCUSSP_SHARED`` overrides); without them the command says so in one line and exits 2.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import random
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, fields, replace
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.lcbs import ConflictRank, LcbsConfig

if TYPE_CHECKING:
    from planner import MapfProblem

ROOT = Path(__file__).resolve().parents[1]
#: the reference data (``../shared`` beside the clone; ``MRCUSSP_SHARED`` overrides it)
SHARED = Path(os.environ.get("MRCUSSP_SHARED", ROOT.parent / "shared"))
DATA = SHARED / "data" / "movingai"
PEERS = SHARED / "data" / "peers" / "cbsh2rtc-shared.jsonl"
SCEN_MAPS = ("room-32-32-4", "maze-32-32-2", "empty-32-32")
RANDOM_MAPS = ("random-32-32-10", "warehouse-20-40-10-2-2")


@dataclass(frozen=True)
class Run:
    map: str
    robots: int
    objectives: int
    instance: int
    budget: float
    variant: str = "default"


@dataclass(frozen=True)
class Reference:
    """One row of CBSH2-RTC's table (``../shared/docs/peer-cbsh2rtc.md``)."""

    map: str
    instance: int  #: ``<map>-even-<instance>.scen``
    k: int
    solved: bool
    seconds: float | None  #: CBSH2-RTC's own runtime (no process start)
    soc: int | None  #: its proven optimal sum of costs when solved


def load_reference(path: Path = PEERS) -> dict[tuple[str, int, int], Reference]:
    """CBSH2-RTC's rows by ``(map, instance, k)``; raises ``FileNotFoundError``."""
    out = {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        r = json.loads(line)
        inst = int(str(r["scen"]).rsplit("-", 1)[1])
        solved = bool(r["solved"])
        ref = Reference(
            r["map"],
            inst,
            int(r["k"]),
            solved,
            float(r["runtime_s"]) if solved and r.get("runtime_s") is not None else None,
            int(r["soc"]) if solved and r.get("soc") is not None else None,
        )
        out[(ref.map, ref.instance, ref.k)] = ref
    return out


def build_problem(run: Run) -> MapfProblem:
    from planner import CostModel, MapfProblem, Objective
    from planner.movingai import load_map, load_scen

    grid = load_map(DATA / f"{run.map}.map")
    if run.map in SCEN_MAPS:
        rows = load_scen(DATA / "scen" / f"{run.map}-even-{run.instance}.scen")[: run.robots]
        starts, goals = [r.start for r in rows], [r.goal for r in rows]
    else:
        rng = random.Random(1000 * run.instance + run.robots)
        free = [
            (x, y) for y in range(grid.height) for x in range(grid.width) if grid.is_free((x, y))
        ]
        starts, goals = rng.sample(free, run.robots), rng.sample(free, run.robots)
    if run.objectives == 1:
        costs = CostModel.unit(grid)
    else:
        lrng = np.random.default_rng(run.instance)
        objs = tuple(
            Objective(f"o{i}", lrng.integers(1, 6, size=(grid.height, grid.width)).astype(float))
            for i in range(run.objectives)
        )
        costs = CostModel(grid, objs)
    return MapfProblem(grid, costs, tuple(starts), tuple(goals))


#: LcbsConfig overrides by variant (values of each field's own type)
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "no-pairwise": {"pairwise": False},
    "no-heuristic": {"heuristic": False, "pairwise": False},
    "no-bypass": {"bypass": False},
    "no-target": {"target_reasoning": False},
    "no-rectangle": {"rectangle": False},
    "no-relaxed": {"conflict_rank": ConflictRank.EXACT},
    "relaxed": {"conflict_rank": ConflictRank.RELAXED},
    "first-conflict": {"max_evaluated": 1, "heuristic": False, "pairwise": False},
    "no-corridor": {"corridor": False},
    "no-door": {"door_corridor": False},
    # WDG's cover instead of the matching (planner.cbs.wdg; off by default, see
    # docs/benchmarks.md)
    "wdg": {"wdg": True},
    "no-disjoint": {"disjoint": False},
    "no-mutex": {"mutex": False},
    # mo3b: the pairwise optima reused across nodes off; the whole-tree merges at 1024 splits
    "no-pair-reuse": {"pairwise_reuse": False},
    "tree-merge-1024": {"tree_merge_threshold": 1024},
    # the paper's plain LCBS (LcbsConfig.plain()): every technique off at once
    "plain": {f.name: getattr(LcbsConfig.plain(), f.name) for f in fields(LcbsConfig)},
}


def _solve(run: Run, conn: Connection) -> None:
    """Child process: solve ``run`` and send one dict; an exception is sent as a crash."""
    try:
        from planner import LcbsConfig, lcbs, validate_plan

        problem = build_problem(run)
        cfg = replace(LcbsConfig(), **VARIANTS[run.variant])
        t0, c0 = time.perf_counter(), time.process_time()
        res = lcbs(problem, time_limit=run.budget, config=cfg)
        secs, cpu = time.perf_counter() - t0, time.process_time() - c0
        valid = res.solved and validate_plan(problem, res.paths, res.costs) == []
        out = {
            "status": res.status.value,
            "valid": valid,
            "seconds": secs,
            "cpu_seconds": cpu,
            "ct_expanded": res.stats.ct_expanded,
            "low_level_searches": res.stats.low_level_searches,
            "total": list(res.total),
        }
    except BaseException as exc:  # noqa: BLE001 - reported to the parent as a crash
        out = {"status": "crashed", "valid": False, "error": _first_line(exc)}
    conn.send(out)
    conn.close()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def execute(run: Run) -> dict:
    """Run one solve in its own process: its dict, or ``killed`` / ``crashed`` with why."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_solve, args=(run, child), daemon=True)
    t0 = time.perf_counter()
    proc.start()
    child.close()  # the child holds the only write end now: its death closes the pipe
    out = None
    try:
        if parent.poll(run.budget + 10):
            out = parent.recv()
    except (EOFError, OSError):
        out = None  # the child died without a word
    proc.join(5)
    alive = proc.is_alive()
    if alive:
        proc.kill()
        proc.join()
    wall = time.perf_counter() - t0
    if out is None and alive:
        out = {"status": "killed", "valid": False, "seconds": wall}
    elif out is None:
        out = {"status": "crashed", "valid": False, "error": f"exit code {proc.exitcode}"}
    if out["status"] == "crashed":
        out.setdefault("seconds", wall)
    return {**asdict(run), **out}


def _summary(rows: list[dict]) -> str:
    ok = sum(1 for r in rows if r["valid"])
    med = statistics.median(r["seconds"] for r in rows)
    text = f"solved {ok}/{len(rows)}  median {med:6.2f}s"
    for what in ("killed", "crashed"):
        bad = [r for r in rows if r["status"] == what]
        if bad:
            text += f"  {what} {len(bad)}"
    for r in rows:
        if r["status"] == "crashed":
            text += f"\n    instance {r['instance']} crashed: {r['error']}"
    return text


def _series(
    maps: list[str],
    objectives: list[int],
    robots: list[int],
    instances: int,
    budget: float,
    jobs: int,
    variant: str = "default",
) -> list[dict]:
    results = []
    with ThreadPoolExecutor(jobs) as pool:  # each thread drives one solver process
        for m in maps:
            for n_obj in objectives:
                for k in robots:
                    runs = [Run(m, k, n_obj, i, budget, variant) for i in range(1, instances + 1)]
                    rows = list(pool.map(execute, runs))
                    results.extend(rows)
                    print(
                        f"  {m:24s} obj={n_obj} N={k:3d} [{variant}] {_summary(rows)}", flush=True
                    )
                    if not any(r["valid"] for r in rows):
                        break
    return results


def table(results: list[dict]) -> str:
    groups: dict[tuple, list] = {}
    for r in results:
        groups.setdefault((r["map"], r["objectives"], r["robots"], r["variant"]), []).append(r)
    lines = [
        f"{'map':24s} {'obj':>3s} {'N':>4s} {'variant':>15s} {'solved':>7s} {'median s':>9s}"
        f" {'crashed':>7s}"
    ]
    for (m, o, k, v), rows in sorted(groups.items()):
        ok = sum(1 for r in rows if r["valid"])
        med = statistics.median(r["seconds"] for r in rows)
        bad = sum(1 for r in rows if r["status"] == "crashed")
        lines.append(f"{m:24s} {o:3d} {k:4d} {v:>15s} {ok:3d}/{len(rows):<3d} {med:9.2f} {bad:7d}")
    return "\n".join(lines)


# -- the shared ladder against CBSH2-RTC (issue #14) ------------------------------------------
def ladder(
    maps: list[str], instances: int, budget: float, jobs: int, max_k: int | None, step: int = 10
) -> list[dict]:
    """k = step, 2 step, ... per map until no instance of a k is solved (or ``max_k``)."""
    results = []
    with ThreadPoolExecutor(jobs) as pool:
        for m in maps:
            k = step
            while max_k is None or k <= max_k:
                runs = [Run(m, k, 1, i, budget) for i in range(1, instances + 1)]
                rows = list(pool.map(execute, runs))
                results.extend(rows)
                print(f"  {m:14s} k={k:3d} {_summary(rows)}", flush=True)
                if not any(r["valid"] for r in rows):
                    break
                k += step
    return results


def _median(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def ladder_rows(results: list[dict], refs: dict[tuple[str, int, int], Reference]) -> list[dict]:
    """One row per (map, k): LCBS next to CBSH2-RTC, ratio of medians, optimum check."""
    groups: dict[tuple[str, int], list[dict]] = {}
    for r in results:
        groups.setdefault((r["map"], r["robots"]), []).append(r)
    out = []
    for (m, k), rows in groups.items():
        theirs = {r["instance"]: refs.get((m, r["instance"], k)) for r in rows}
        known = [v for v in theirs.values() if v is not None]
        ref_ok = [v for v in known if v.solved]
        both = [
            (r, v)
            for r in rows
            if r["valid"] and (v := theirs[r["instance"]]) is not None and v.solved
        ]
        lcbs_both = _median([r["seconds"] for r, _ in both])
        cpu_both = _median([r["cpu_seconds"] for r, _ in both if "cpu_seconds" in r])
        ref_both = _median([v.seconds for _, v in both if v.seconds is not None])
        mismatches = [
            {"instance": r["instance"], "lcbs": r["total"], "cbsh2rtc": v.soc}
            for r, v in both
            if r["total"] != [v.soc]
        ]
        out.append(
            {
                "map": m,
                "k": k,
                "instances": len(rows),
                "lcbs_solved": sum(1 for r in rows if r["valid"]),
                "lcbs_median_s": _median([r["seconds"] for r in rows if r["valid"]]),
                "killed": sum(1 for r in rows if r["status"] == "killed"),
                "crashed": [
                    {"instance": r["instance"], "error": r["error"]}
                    for r in rows
                    if r["status"] == "crashed"
                ],
                "invalid": [
                    r["instance"] for r in rows if r["status"] == "optimal" and not r["valid"]
                ],
                # None: the reference table has no row for this k
                "cbsh2rtc_solved": len(ref_ok) if len(known) == len(rows) else None,
                "cbsh2rtc_median_s": (
                    _median([v.seconds for v in ref_ok if v.seconds is not None]) if known else None
                ),
                "cbsh2rtc_only": sorted(
                    r["instance"]
                    for r in rows
                    if not r["valid"] and (v := theirs[r["instance"]]) and v.solved
                ),
                "both": len(both),
                "lcbs_median_both_s": lcbs_both,
                "lcbs_median_both_cpu_s": cpu_both,
                "cbsh2rtc_median_both_s": ref_both,
                "ratio_of_medians": (
                    lcbs_both / ref_both if lcbs_both is not None and ref_both else None
                ),
                "cpu_ratio_of_medians": (
                    cpu_both / ref_both if cpu_both is not None and ref_both else None
                ),
                "soc_checked": len(both),
                "soc_mismatches": mismatches,
            }
        )
    return out


def ladder_overall(results: list[dict], refs: dict[tuple[str, int, int], Reference]) -> dict:
    """Totals over the whole ladder, on the instances that have a reference row."""
    pairs = [(r, refs.get((r["map"], r["instance"], r["robots"]))) for r in results]
    known = [(r, v) for r, v in pairs if v is not None]
    both = [(r, v) for r, v in known if r["valid"] and v.solved]
    ratios = [r["seconds"] / v.seconds for r, v in both if v.seconds]
    cpu = [r["cpu_seconds"] / v.seconds for r, v in both if v.seconds and "cpu_seconds" in r]
    return {
        "instances_with_reference": len(known),
        "lcbs_solved": sum(1 for r, _ in known if r["valid"]),
        "cbsh2rtc_solved": sum(1 for _, v in known if v.solved),
        "both": len(both),
        "cbsh2rtc_only": sum(1 for r, v in known if v.solved and not r["valid"]),
        "lcbs_only": sum(1 for r, v in known if r["valid"] and not v.solved),
        "median_of_ratios": _median(ratios),
        #: the same with LCBS's CPU seconds of the solve (what a loaded machine inflates
        #: least; CBSH2-RTC's are its own run's runtime)
        "median_of_cpu_ratios": _median(cpu),
        "soc_mismatches": sum(1 for r, v in both if r["total"] != [v.soc]),
    }


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "—" if x is None else format(x, spec)


def ladder_table(rows: list[dict]) -> str:
    """The ladder as a Markdown table (readable in a terminal too)."""
    lines = [
        "| map | k | LCBS solved | LCBS median s | CBSH2-RTC solved | CBSH2-RTC median s"
        " | both | ratio of medians (both) | CPU ratio (both) | sum of costs = CBSH2-RTC"
        " | crashed |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        n = r["instances"]
        ref = "—" if r["cbsh2rtc_solved"] is None else f"{r['cbsh2rtc_solved']}/{n}"
        soc = f"{r['soc_checked'] - len(r['soc_mismatches'])}/{r['soc_checked']}"
        if r["soc_mismatches"]:
            soc += " MISMATCH"
        lines.append(
            f"| {r['map']} | {r['k']} | {r['lcbs_solved']}/{n} | {_fmt(r['lcbs_median_s'])}"
            f" | {ref} | {_fmt(r['cbsh2rtc_median_s'])} | {r['both']}"
            f" | {_fmt(r['ratio_of_medians'])} | {_fmt(r['cpu_ratio_of_medians'])} | {soc}"
            f" | {len(r['crashed'])} |"
        )
    return "\n".join(lines)


def _need(path: Path, what: str) -> None:
    """Say in one line what is missing and exit 2."""
    if not path.exists():
        raise SystemExit(
            f"bench.lcbs_movingai: {what} not found at {path} (put shared/ beside the clone,"
            " or set MRCUSSP_SHARED)"
        )


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--ladder", action="store_true", help="the shared ladder vs CBSH2-RTC")
    ap.add_argument("--max-k", type=int, default=None, help="ladder: stop after this k")
    ap.add_argument("--robots", default="5,10,20,30,40,50")
    ap.add_argument("--objectives", default="1,3")
    ap.add_argument("--maps", default=None)
    ap.add_argument("--instances", type=int, default=5)
    ap.add_argument("--budget", type=float, default=None, help="seconds (ladder 20, else 30)")
    ap.add_argument("--jobs", type=int, default=None, help="parallel solves (ladder 1, else 2)")
    ap.add_argument("--ablation", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    name = "lcbs_ladder" if a.ladder else "lcbs_movingai"
    out = Path(a.out or ROOT / "bench" / "results" / f"{name}.json")
    budget = a.budget if a.budget is not None else (20.0 if a.ladder else 30.0)
    jobs = a.jobs if a.jobs is not None else (1 if a.ladder else 2)
    default_maps = SCEN_MAPS if a.ladder else SCEN_MAPS + RANDOM_MAPS
    maps = a.maps.split(",") if a.maps else list(default_maps)
    try:
        _need(DATA, "the MovingAI maps")
        if a.ladder:
            _need(PEERS, "CBSH2-RTC's reference table")
            _need(DATA / "scen", "the MovingAI scenarios")
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2
    t0 = time.time()
    meta = {
        "machine": platform.platform(),
        "cpus": mp.cpu_count(),
        "load_avg_start": os.getloadavg(),
        "budget": budget,
        "jobs": jobs,
        "command": "python -m bench.lcbs_movingai " + " ".join(sys.argv[1:]),
    }
    code = 0
    if a.ladder:
        refs = load_reference(PEERS)
        results = ladder(maps, a.instances, budget, jobs, a.max_k)
        rows = ladder_rows(results, refs)
        overall = ladder_overall(results, refs)
        print()
        print(ladder_table(rows))
        print(
            f"\nover the {overall['instances_with_reference']} instances with a reference row:"
            f" LCBS solved {overall['lcbs_solved']}, CBSH2-RTC {overall['cbsh2rtc_solved']},"
            f" both {overall['both']} (CBSH2-RTC only {overall['cbsh2rtc_only']}, LCBS only"
            f" {overall['lcbs_only']}); median of per-instance ratios LCBS/CBSH2-RTC"
            f" {_fmt(overall['median_of_ratios'])} (CPU seconds:"
            f" {_fmt(overall['median_of_cpu_ratios'])}); sum-of-costs mismatches"
            f" {overall['soc_mismatches']}"
        )
        payload: dict = {"meta": meta, "overall": overall, "rows": rows, "results": results}
        bad = [r for r in rows if r["soc_mismatches"] or r["crashed"] or r["invalid"]]
        if bad:
            print(
                f"\n{len(bad)} rows with a cost mismatch, an invalid plan or a crash",
                file=sys.stderr,
            )
            code = 1
    else:
        objectives = [int(x) for x in a.objectives.split(",")]
        if a.ablation:
            results = []
            for v in VARIANTS:
                results += _series(["random-32-32-10"], [3], [20], a.instances, budget, jobs, v)
        else:
            robots = [int(x) for x in a.robots.split(",")]
            results = _series(maps, objectives, robots, a.instances, budget, jobs)
        print()
        print(table(results))
        payload = {"meta": meta, "results": results}
        if any(r["status"] == "crashed" for r in results):
            code = 1
    meta["wall_seconds"] = time.time() - t0
    meta["load_avg_end"] = os.getloadavg()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(payload, indent=1))
    print(f"\nwrote {out}")
    return code


if __name__ == "__main__":
    sys.exit(main())
