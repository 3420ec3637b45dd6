"""The paper's experiments: CSV/JSON into ``bench/results/``, PNG into ``docs/figures/``.

Experiments (paper figure in brackets); instances: :mod:`bench.paper_tasks` (five
generated instances per domain, :mod:`planner.instances`, with randomised starts):

1. ``entropy``: mean belief entropy H(b_t) versus time step, 5 and 35 robots, CIMOP vs
   ARVI vs SAIA (Fig. 3 i-ii); steps to collapse over *all* runs (a run that never
   collapses, or is killed, counts at the step cap ``--step-cap``) with the collapse
   rate beside it. Stage 1 only.
2. ``redundant``: cumulative entropy versus the share of redundant landmarks, 0-60 %, 5
   robots (Fig. 3 iii), summed to the step cap (a run that gives up keeps its entropy).
   Redundant as the paper defines it: each added landmark copies the observation set of
   another landmark (:func:`planner.instances.with_redundant`), so visiting one after the
   other gains nothing.
3. ``stage1time``: stage-1 planning seconds versus robots (Fig. 3 iv); shares the runs
   of ``entropy``.
4. ``success``: success rate versus planning-time budget, 15 instances (5 per domain),
   ``--success-robots`` robots (default 5, the paper's, and 20, where methods separate
   here), 3 objectives: LCBS, plain LCBS (the paper's
   Algorithm 4), BB-MO-CBS-1, MO-CBS, scalarised CBS (Fig. 4). Success = a plan whose
   total equals the lexicographic optimum under the instance's order, certified by LCBS
   (cross-checked against MO-CBS's frontier where MO-CBS completes). Each method runs
   once per instance with the largest budget and succeeds at budget B when it answered
   correctly within B seconds (the planners are deterministic).
5. ``ablation``: the same instances at the largest size, LCBS with one improvement off at
   a time, and plain.
6. ``total``: stage 1 + stage 2 seconds for the stage-1 x stage-2 combinations on the
   5-robot hardware variants, every context as the true one (Fig. 6).
7. ``salp35``: stage 2 of the built-in 35 salp robots, LCBS vs BB-MO-CBS-1 (the authors'
   C++ program was measured on it, issue #4).

Runs go through :mod:`bench.sweep` (parallel over the local cores, each killed at its
budget plus a grace, resumable). ``docs/results.md`` is rewritten at the end
(:mod:`bench.paper_report`).

    make bench-paper                                           # small, bounded defaults
    .venv/bin/python -m bench.paper_experiments --only success ablation
    BENCH_PAPER_ARGS="--budgets 120 60 30 10 5 1 --robots 5 10 15 20 25 30 35 \\
        --stage1-limit 60" make bench-paper                    # paper scale
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from bench.paper_report import STAGE1, write_results_md  # STAGE1: the registry's
from bench.paper_tasks import KNOBS
from bench.paper_tasks import solve_stage2 as solve_stage2  # re-exported: tests import it here
from bench.sweep import Run, ray_session, run_sweep

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
FIGURES = ROOT / "docs" / "figures"
DOMAINS = ("salp", "warehouse", "forestfire")
HARDWARE = ("salp-hardware", "warehouse-hardware")
STAGE2 = ("lcbs", "lcbs-plain", "bbmocbs-1", "mocbs", "scalarized")
ABLATION = ("lcbs", *(f"lcbs-no-{k}" for k in KNOBS), "lcbs-plain")
REDUNDANT_PCTS = (0, 20, 40, 60)
GRACE = 5.0  #: seconds past its budget before a run is killed
TASKS = "bench.paper_tasks"


# -- helpers ------------------------------------------------------------------------------
def _rows(done: dict[str, dict[str, Any]], runs: list[Run]) -> list[dict[str, Any]]:
    out = []
    for r in runs:
        row = done.get(r.key, {})
        res = row.get("result", {}) if row.get("ok") else {}
        out.append(
            {**r.kwargs, "ok": bool(row.get("ok")), "killed": bool(row.get("killed")), **res}
        )
    return out


def _write_csv(path: Path, rows: list[dict[str, Any]], cols: list[str]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([r.get(c) for c in cols])


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _mean(xs: list) -> float | None:
    xs = [x for x in xs if x is not None]
    return statistics.mean(xs) if xs else None


def _count(xs: Any) -> dict[str, int]:
    out: dict[str, int] = defaultdict(int)
    for x in xs:
        out[str(x)] += 1
    return dict(out)


def collapse_stats(rows: list[dict[str, Any]], cap: int) -> dict[str, Any]:
    """Steps to collapse over all ``rows``: a run that did not collapse counts at ``cap``."""
    steps = [
        r["collapse_step"] if r.get("ok") and r.get("collapse_step") is not None else cap
        for r in rows
    ]
    collapsed = sum(1 for r in rows if r.get("ok") and r.get("collapse_step") is not None)
    return {
        "runs": len(rows),
        "collapsed": collapsed,
        "collapse_rate": collapsed / len(rows) if rows else None,
        "mean_steps_all_runs": _mean(steps),
        "step_cap": cap,
        "killed": sum(1 for r in rows if r.get("killed")),
        "wrong": sum(1 for r in rows if r.get("ok") and r.get("correct") is False
                     and r.get("status") == "collapsed"),
    }  # fmt: skip


def cumulative_to_cap(row: dict[str, Any], cap: int) -> float | None:
    """Cumulative entropy up to the step cap: a run that stopped (or was killed) before
    collapsing keeps its last entropy until the cap; a killed run (no trace) is left out."""
    trace = row.get("entropy_trace") if row.get("ok") else None
    if not trace:
        return None
    last = trace[-1]
    return float(sum(trace) + (last * max(0, cap + 1 - len(trace)) if last > 0 else 0))


def _stage1_runs(args: argparse.Namespace, robots: list[int], pcts: tuple[int, ...]) -> list[Run]:
    return [
        Run(
            f"{d}/n{n}/p{p}/s{s}/{m}",
            f"{TASKS}:run_inference_task",
            dict(
                domain=d,
                robots=n,
                seed=s,
                method=m,
                limit=args.stage1_limit,
                step_cap=args.step_cap,
                redundant_pct=p,
            ),
            args.stage1_limit + GRACE,
        )  # fmt: skip
        for d in DOMAINS
        for n in robots
        for p in pcts
        for s in range(args.instances)
        for m in STAGE1
    ]


# -- Fig. 3 -------------------------------------------------------------------------------
def exp_inference(args: argparse.Namespace, sweep: dict[str, Any]) -> dict[str, Any]:
    robots = sorted(set(args.robots) | {5, 35})
    runs = _stage1_runs(args, robots, (0,))
    done = run_sweep(runs, RESULTS / "paper_inference.jsonl", label="entropy+stage1time", **sweep)
    rows = _rows(done, runs)
    _write_csv(
        RESULTS / "paper_stage1.csv",
        rows,
        ["domain", "robots", "seed", "method", "ok", "killed", "status", "correct", "seconds",
         "cumulative_entropy", "collapse_step"],
    )  # fmt: skip
    plt = _plt()
    summary: dict[str, Any] = {"entropy": {}, "stage1time": {}}

    def sel(d: str, n: int, m: str) -> list[dict[str, Any]]:
        return [r for r in rows if r["domain"] == d and r["robots"] == n and r["method"] == m]

    for n in robots:
        for d in DOMAINS:
            for m in STAGE1:
                summary["entropy"][f"{d}/{n}/{m}"] = collapse_stats(sel(d, n, m), args.step_cap)
    for n, fig_name in ((5, "fig3_i_entropy_5_robots.png"), (35, "fig3_ii_entropy_35_robots.png")):
        fig, axes = plt.subplots(1, len(DOMAINS), figsize=(12, 3.4), sharey=True)
        for ax, d in zip(axes, DOMAINS, strict=True):
            for m in STAGE1:
                traces = [r["entropy_trace"] for r in sel(d, n, m) if r["ok"]]
                if not traces:
                    continue
                horizon = max(len(t) for t in traces)
                mean = [
                    statistics.mean(t[i] if i < len(t) else t[-1] for t in traces)
                    for i in range(horizon)
                ]
                st = summary["entropy"][f"{d}/{n}/{m}"]
                ax.plot(range(horizon), mean, label=f"{m.upper()} ({st['collapsed']}/{st['runs']})")
            ax.set_title(f"{d}, {n} robots")
            ax.set_xlabel("time step")
            ax.set_xscale("symlog")
            ax.legend(fontsize=7)
        axes[0].set_ylabel("mean belief entropy H(b)")
        fig.tight_layout()
        fig.savefig(FIGURES / fig_name, dpi=110)
        plt.close(fig)
    fig, axes = plt.subplots(1, len(DOMAINS), figsize=(12, 3.4), sharey=True)
    for ax, d in zip(axes, DOMAINS, strict=True):
        for m in STAGE1:
            xs, ys = [], []
            for n in robots:
                secs = [r["seconds"] for r in sel(d, n, m) if r["ok"]]
                summary["stage1time"][f"{d}/{n}/{m}"] = {
                    "mean_seconds": _mean(secs),
                    "max_seconds": max(secs, default=None),
                    "runs": len(sel(d, n, m)),
                    "killed": sum(1 for r in sel(d, n, m) if r["killed"]),
                    # stopped by the stage-1 limit (a killed run overran it past the grace)
                    "over_limit": sum(
                        1 for r in sel(d, n, m) if r["killed"] or r.get("status") == "timeout"
                    ),
                }
                if secs:
                    xs.append(n)
                    ys.append(statistics.mean(secs))
            ax.plot(xs, ys, marker="o", label=m.upper())
        ax.set_title(d)
        ax.set_xlabel("robots")
        ax.set_yscale("log")
    axes[0].set_ylabel("mean stage-1 seconds")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "fig3_iv_stage1_time.png", dpi=110)
    plt.close(fig)
    return summary


def exp_redundant(args: argparse.Namespace, sweep: dict[str, Any]) -> dict[str, Any]:
    n = args.redundancy_robots
    runs = _stage1_runs(args, [n], REDUNDANT_PCTS)
    done = run_sweep(runs, RESULTS / "paper_redundant.jsonl", label="redundant", **sweep)
    rows = _rows(done, runs)
    _write_csv(
        RESULTS / "paper_redundant.csv",
        rows,
        ["domain", "robots", "redundant_pct", "seed", "method", "ok", "status", "correct",
         "landmarks", "redundant_landmarks", "cumulative_entropy", "collapse_step", "seconds"],
    )  # fmt: skip
    plt = _plt()
    summary: dict[str, Any] = {}
    fig, axes = plt.subplots(1, len(DOMAINS), figsize=(12, 3.4))
    for ax, d in zip(axes, DOMAINS, strict=True):
        for m in STAGE1:
            ys = []
            for p in REDUNDANT_PCTS:
                sel = [
                    r for r in rows if r["domain"] == d and r["redundant_pct"] == p
                    and r["method"] == m
                ]  # fmt: skip
                vals = [cumulative_to_cap(r, args.step_cap) for r in sel]
                ys.append(_mean(vals))
                summary[f"{d}/{p}/{m}"] = {
                    "mean_cumulative_entropy": _mean(vals),
                    "mean_cumulative_entropy_as_run": _mean(
                        [r["cumulative_entropy"] for r in sel if r["ok"]]
                    ),
                    **collapse_stats(sel, args.step_cap),
                }
            ax.plot(REDUNDANT_PCTS, ys, marker="o", label=m.upper())
        ax.set_title(f"{d}, {n} robots")
        ax.set_xlabel("redundant landmarks (% of all)")
        ax.set_yscale("log")
    axes[0].set_ylabel("mean cumulative entropy (to the step cap)")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "fig3_iii_redundant_landmarks.png", dpi=110)
    plt.close(fig)
    return summary


# -- Fig. 4 and the ablation ----------------------------------------------------------------
def _stage2_rows(
    args: argparse.Namespace,
    sweep: dict[str, Any],
    methods: tuple[str, ...],
    name: str,
    sizes: list[int],
) -> list[dict[str, Any]]:
    top = max(args.budgets)
    runs = [
        Run(
            f"{d}/n{n}/s{s}/{a}/b{top:g}",
            f"{TASKS}:run_stage2_task",
            dict(domain=d, robots=n, seed=s, algorithm=a, budget=top),
            top + GRACE,
        )
        for n in sizes
        for d in DOMAINS
        for s in range(args.instances)
        for a in methods
    ]
    # both experiments share one file: a run made for one is not repeated for the other
    done = run_sweep(runs, RESULTS / "paper_stage2.jsonl", label=name, **sweep)
    return _rows(done, runs)


def _certify(rows: list[dict[str, Any]]) -> tuple[dict[tuple[str, int, int], list], list[int]]:
    ref: dict[tuple[str, int, int], list] = {}
    mismatches = []
    for r in rows:
        if r["algorithm"] == "lcbs" and r.get("status") == "optimal":
            ref[(r["domain"], r["robots"], r["seed"])] = r["total"]
    for r in rows:
        want = ref.get((r["domain"], r["robots"], r["seed"]))
        r["certified"] = want is not None
        r["correct"] = bool(
            want is not None and r.get("status") == "optimal" and r["total"] == want
        )
        if r["algorithm"] == "mocbs" and r.get("complete") and r.get("frontier") and want:
            order = r["order"]
            best = min(r["frontier"], key=lambda v: [v[i] for i in order])
            if best != want:
                mismatches.append(r["seed"])
    return ref, mismatches


def exp_success(args: argparse.Namespace, sweep: dict[str, Any]) -> dict[str, Any]:
    budgets = sorted(args.budgets, reverse=True)
    sizes = sorted(args.success_robots)
    rows = _stage2_rows(args, sweep, STAGE2, "success", sizes)
    ref, mismatches = _certify(rows)
    _write_csv(
        RESULTS / "paper_success.csv",
        rows,
        ["domain", "robots", "seed", "algorithm", "budget", "ok", "killed", "status", "reason",
         "seconds", "total", "certified", "correct", "m_check"],
    )  # fmt: skip
    n_inst = len(DOMAINS) * args.instances
    plt = _plt()
    fig, axes = plt.subplots(1, len(sizes), figsize=(5.5 * len(sizes), 3.6), squeeze=False)
    styles = {"lcbs": ("o", "-", 9), "lcbs-plain": ("D", ":", 7), "bbmocbs-1": ("s", "-", 6)}
    per_size: dict[str, Any] = {}
    for ax, n in zip(axes[0], sizes, strict=True):
        sel = [r for r in rows if r["robots"] == n]
        table: dict[str, dict[str, float]] = defaultdict(dict)
        for a in STAGE2:
            for b in budgets:
                wins = sum(
                    1 for r in sel if r["algorithm"] == a and r["correct"]
                    and r["seconds"] is not None and r["seconds"] <= b
                )  # fmt: skip
                table[a][f"{b:g}"] = 100.0 * wins / n_inst
            mk, ls, size = styles.get(a, ("^" if a == "mocbs" else "x", "--", 7))
            ax.plot(budgets, [table[a][f"{b:g}"] for b in budgets], marker=mk, linestyle=ls,
                    markersize=size, label=a)  # fmt: skip
        ax.set_xscale("log")
        ax.set_xlabel("planning-time budget (s)")
        ax.set_ylim(-5, 105)
        ax.set_title(f"{n_inst} instances, {n} robots, 3 objectives")
        lcbs_secs = [r["seconds"] for r in sel if r["algorithm"] == "lcbs" and r["correct"]]
        per_size[str(n)] = {
            "certified": sum(1 for k in ref if k[1] == n),
            "success_percent": table,
            "lcbs_max_seconds": max(lcbs_secs) if lcbs_secs else None,
            "mocbs_complete": sum(
                1 for r in sel if r["algorithm"] == "mocbs" and r.get("complete")
            ),
            "scalarized_m_checks": dict(
                sorted(
                    _count(r.get("m_check") for r in sel if r["algorithm"] == "scalarized").items()
                )
            ),
        }
    axes[0][0].set_ylabel("success rate (%)")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIGURES / "fig4_success_rate.png", dpi=110)
    plt.close(fig)
    return {
        "budgets": budgets,
        "instances": n_inst,
        "sizes": per_size,
        "mocbs_lcbs_mismatches": mismatches,
    }


def exp_ablation(args: argparse.Namespace, sweep: dict[str, Any]) -> dict[str, Any]:
    n = max(args.success_robots)  # where the improvements matter
    rows = _stage2_rows(args, sweep, ABLATION, "ablation", [n])
    _certify(rows)
    _write_csv(
        RESULTS / "paper_ablation.csv",
        rows,
        ["domain", "seed", "algorithm", "budget", "ok", "killed", "status", "seconds", "total",
         "correct", "ct_nodes", "expansions"],
    )  # fmt: skip
    out = {}
    for a in ABLATION:
        sel = [r for r in rows if r["algorithm"] == a]
        good = [r for r in sel if r["correct"]]
        out[a] = {
            "runs": len(sel),
            "optimal": len(good),
            "mean_seconds": _mean([r["seconds"] for r in good]),
            "max_seconds": max((r["seconds"] for r in good), default=None),
            "ct_nodes": sum(r.get("ct_nodes") or 0 for r in good),
            "expansions": sum(r.get("expansions") or 0 for r in good),
        }
    return {"robots": n, "budget": max(args.budgets), "methods": out}


# -- Fig. 6 and the 35-robot salp stage 2 ------------------------------------------------
def exp_total(args: argparse.Namespace, sweep: dict[str, Any]) -> dict[str, Any]:
    from planner.builtin import load_builtin

    runs = [
        Run(
            f"{d}/{ctx}/{s1}+{s2}",
            f"{TASKS}:run_pipeline_task",
            dict(domain=d, context=ctx, stage1=s1, stage2=s2, limit=args.total_limit),
            2 * args.total_limit + GRACE,
        )
        for d in HARDWARE
        for ctx in load_builtin(d).context_names
        for s1 in STAGE1
        for s2 in STAGE2
    ]
    done = run_sweep(runs, RESULTS / "paper_total.jsonl", label="total", **sweep)
    rows = _rows(done, runs)
    for r in rows:
        r["combo"] = f"{r['stage1']}+{r['stage2']}"
    _write_csv(
        RESULTS / "paper_total.csv",
        rows,
        ["domain", "context", "stage1", "stage2", "ok", "killed", "stage1_status", "status",
         "stage1_seconds", "stage2_seconds", "total_seconds"],
    )  # fmt: skip
    summary: dict[str, Any] = {}
    combos = [f"{a}+{b}" for a in STAGE1 for b in STAGE2]
    s1m, s2m = [], []
    for c in combos:
        sel = [r for r in rows if r["combo"] == c]
        good = [r for r in sel if r["ok"] and r.get("status") == "optimal"]
        summary[c] = {
            "runs": len(sel),
            "solved": len(good),
            "mean_stage1_seconds": _mean([r["stage1_seconds"] for r in good]),
            "mean_stage2_seconds": _mean([r["stage2_seconds"] for r in good]),
            "max_total_seconds": max((r["total_seconds"] for r in good), default=None),
        }
        s1m.append(summary[c]["mean_stage1_seconds"] or 0.0)
        s2m.append(summary[c]["mean_stage2_seconds"] or 0.0)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 3.8))
    xs = range(len(combos))
    ax.bar(xs, s1m, label="stage 1")
    ax.bar(xs, s2m, bottom=s1m, label="stage 2")
    for x, c in zip(xs, combos, strict=True):
        if summary[c]["solved"] < summary[c]["runs"]:
            ax.text(x, s1m[x] + s2m[x], f"{summary[c]['solved']}/{summary[c]['runs']}",
                    ha="center", va="bottom", fontsize=7)  # fmt: skip
    ax.set_xticks(list(xs), combos, rotation=45, ha="right", fontsize=8)
    ax.set_yscale("symlog", linthresh=0.01)
    ax.set_ylabel("mean seconds (solved runs)")
    ax.set_title("hardware variants, 5 robots (labels: solved/runs where some failed)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(FIGURES / "fig6_total_time.png", dpi=110)
    plt.close(fig)
    return summary


def exp_salp35(args: argparse.Namespace, sweep: dict[str, Any]) -> dict[str, Any]:
    b = args.salp35_budget
    runs = [
        Run(
            f"salp/n35/{a}/b{b:g}",
            f"{TASKS}:run_salp35_task",
            dict(algorithm=a, budget=b),
            b + GRACE,
        )
        for a in ("lcbs", "bbmocbs-1")
    ]
    done = run_sweep(runs, RESULTS / "paper_salp35.jsonl", label="salp35", **sweep)
    rows = _rows(done, runs)
    _write_csv(
        RESULTS / "paper_salp35.csv",
        rows,
        ["algorithm", "budget", "ok", "killed", "context", "status", "reason", "seconds", "total"],
    )
    return {
        r["algorithm"]: {k: r.get(k) for k in ("status", "reason", "seconds", "total", "killed")}
        for r in rows
    }


EXPERIMENTS = {
    "success": exp_success,
    "ablation": exp_ablation,
    "total": exp_total,
    "salp35": exp_salp35,
    "entropy": exp_inference,  # also stage1time
    "redundant": exp_redundant,
}


def _run_experiments(
    args: argparse.Namespace,
    argv: list[str] | None,
    chosen: list[str],
    sweep: dict[str, Any],
    summary: dict[str, Any],
) -> None:
    for name in chosen:
        t0 = time.monotonic()
        print(f"== {name}", file=sys.stderr, flush=True)
        res = EXPERIMENTS[name](args, sweep)
        cmd_now = " ".join([".venv/bin/python -m bench.paper_experiments", *(argv or sys.argv[1:])])
        when = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        parts = ("entropy", "stage1time") if name == "entropy" else (name,)
        for part in parts:
            summary[part] = res[part] if name == "entropy" else res
            summary.setdefault("commands", {})[part] = [cmd_now, when]
        # written after every experiment: an interrupted run keeps what finished
        (RESULTS / "paper_summary.json").write_text(json.dumps(summary, indent=1))
        print(f"== {name}: {time.monotonic() - t0:.1f}s", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=sorted(EXPERIMENTS), default=None)
    ap.add_argument("--budgets", nargs="+", type=float, default=[10, 5, 1],
                    help="Fig. 4 budgets in seconds (paper: 120 60 30 10 5 1)")  # fmt: skip
    ap.add_argument("--instances", type=int, default=5, help="generated instances per domain")
    ap.add_argument("--robots", nargs="+", type=int, default=[5, 20, 35], help="Fig. 3 iv")
    ap.add_argument("--success-robots", nargs="+", type=int, default=[5, 20],
                    help="Fig. 4 sizes (paper: 5); the ablation runs at the largest")  # fmt: skip
    ap.add_argument("--redundancy-robots", type=int, default=5)
    ap.add_argument("--stage1-limit", type=float, default=20.0, help="seconds per stage-1 run")
    ap.add_argument("--step-cap", type=int, default=500, help="stage-1 steps before giving up")
    ap.add_argument("--total-limit", type=float, default=10.0, help="per stage, Fig. 6")
    ap.add_argument("--salp35-budget", type=float, default=30.0)
    ap.add_argument("--workers", type=int, default=None, help="default: all local cores")
    ap.add_argument(
        "--executor",
        choices=["local", "ray"],
        default="local",
        help="local processes (default) or Ray tasks (optional extra: pip install 'mrcussp[ray]')",
    )
    ap.add_argument(
        "--ray-address",
        default=None,
        help="--executor ray: a running cluster's head (host:port or auto); default: a private"
        " local cluster on 127.0.0.1 with --workers CPUs",
    )
    ap.add_argument("--fresh", action="store_true", help="ignore earlier results (no resume)")
    ap.add_argument("--no-docs", action="store_true", help="do not rewrite docs/results.md")
    ap.add_argument(
        "--docs-only",
        action="store_true",
        help="only rewrite docs/results.md from bench/results/paper_summary.json",
    )
    args = ap.parse_args(argv)
    if args.ray_address is not None and args.executor != "ray":
        ap.error("--ray-address needs --executor ray")
    if args.instances < 1 or args.step_cap < 1:
        ap.error("--instances and --step-cap must be at least 1")
    RESULTS.mkdir(parents=True, exist_ok=True)
    FIGURES.mkdir(parents=True, exist_ok=True)
    summary_path = RESULTS / "paper_summary.json"
    if args.docs_only:
        old = json.loads(summary_path.read_text())
        write_results_md(old, old.get("command", "(unknown)"))
        return 0
    chosen = args.only or list(EXPERIMENTS)
    if args.fresh:
        for f in RESULTS.glob("paper_*.jsonl"):
            f.unlink()
    sweep = {"workers": args.workers, "executor": args.executor}
    summary: dict[str, Any] = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    skip = ("fresh", "no_docs", "only", "docs_only")
    summary["settings"] = {k: v for k, v in vars(args).items() if k not in skip}
    with contextlib.ExitStack() as stack:
        if args.executor == "ray":  # one cluster for every experiment's sweep
            stack.enter_context(ray_session(args.ray_address, args.workers))
        _run_experiments(args, argv, chosen, sweep, summary)
    cmd = " ".join([".venv/bin/python -m bench.paper_experiments", *(argv or sys.argv[1:])])
    summary["command"] = cmd.strip()
    summary_path.write_text(json.dumps(summary, indent=1))
    if not args.no_docs:
        write_results_md(summary, summary["command"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
