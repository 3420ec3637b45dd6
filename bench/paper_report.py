"""``docs/results.md`` from ``bench/results/paper_summary.json`` (:mod:`bench.paper_experiments`).

Every figure gets one comparison table with three labelled columns: what the paper
reports (:data:`PAPER`, from the paper's text, as collected in issue #13), what the
authors' C++ program gave when it was run on this machine (:data:`AUTHORS_CPP`, only where
it was measured: issue #4), and ours (this run). Then the detail tables of our run.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path
from typing import Any

from planner.algorithms import Stage1

DOCS = Path(__file__).resolve().parents[1] / "docs" / "results.md"
#: the hand-written closing note (per figure: where ours agrees with the paper, where not,
#: and why), appended verbatim; it is reviewed against the numbers at every rerun
NOTES = Path(__file__).with_name("paper_notes.md")
#: the stage-1 policies, in the registry's order (:mod:`planner.algorithms`)
STAGE1 = tuple(s.value for s in Stage1)
NOT_GIVEN = "not stated numerically"
NOT_RUN = "not measured"

#: the paper's reported numbers (paper text; the list in issue #13)
PAPER = {
    "fig3_5_cimop": "CIMOP under 20 steps (salp, warehouse)",
    "fig3_5_base": "ARVI, SAIA 60-80 steps (salp, warehouse); forest fire: several hundred",
    "fig3iv_35": "CIMOP under 2 min; ARVI over 40 min; SAIA over 80 min",
    "fig4": "LCBS 100 % down to 5 s; the baselines drop as the budget shrinks",
    "fig6_cimop": "CIMOP + LCBS under 6 s",
    "fig6_other": "other combinations 40-120 s",
}
#: the authors' C++ program as run on this machine (issue #4), with where it is recorded
AUTHORS_CPP = {
    "salp35": "their bbmocbs-k 3.2 s; their LCBS times out (issue #4; not in the paper)",
}


def _f(x: Any, nd: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def _three(rows: list[tuple[str, str, str, str]]) -> list[str]:
    out = [
        "| quantity | paper (reported) | authors' C++ program (measured here) | ours (this run) |",
        "|---|---|---|---|",
    ]
    out += [f"| {q} | {p} | {c} | {o} |" for q, p, c, o in rows]
    return out + [""]


def _steps(s: dict[str, Any], d: str, n: int, m: str) -> str:
    r = s.get("entropy", {}).get(f"{d}/{n}/{m}")
    if not r:
        return "-"
    return (
        f"{_f(r['mean_steps_all_runs'], 1)} (collapsed {r['collapsed']}/{r['runs']},"
        f" cap {r['step_cap']})"
    )


def _section_entropy(s: dict[str, Any], made_by: Any) -> list[str]:
    L = [
        "## Fig. 3 i-ii: belief entropy versus time step (5 and 35 robots)",
        "",
        "![entropy 5](figures/fig3_i_entropy_5_robots.png)",
        "![entropy 35](figures/fig3_ii_entropy_35_robots.png)",
        "",
        *made_by("entropy"),
        "Steps to collapse are means over **all** runs: a run that never collapsed (or was"
        " killed) counts at the step cap; the collapse rate is beside each mean.",
        "",
    ]
    rows = []
    for d in ("salp", "warehouse", "forestfire"):
        for m in STAGE1:
            p = PAPER["fig3_5_cimop"] if m == "cimop" else PAPER["fig3_5_base"]
            if m == "cimop" and d == "forestfire":
                p = NOT_GIVEN
            rows.append((f"steps to collapse, 5 robots, {d}, {m.upper()}", p, NOT_RUN,
                         _steps(s, d, 5, m)))  # fmt: skip
    L += _three(rows)
    L += ["| domain | robots | method | collapsed/runs | mean steps (all runs) | wrong |",
          "|---|---|---|---|---|---|"]  # fmt: skip
    for k, r in s["entropy"].items():
        d, n, m = k.split("/")
        L.append(
            f"| {d} | {n} | {m} | {r['collapsed']}/{r['runs']} |"
            f" {_f(r['mean_steps_all_runs'], 1)} | {r['wrong']} |"
        )
    return L + [""]


def _section_redundant(s: dict[str, Any], made_by: Any) -> list[str]:
    L = [
        "## Fig. 3 iii: cumulative entropy versus redundant landmarks",
        "",
        "![redundant](figures/fig3_iii_redundant_landmarks.png)",
        "",
        *made_by("redundant"),
        "Redundant as the paper defines it: each added landmark copies the observation set of"
        " another landmark (elsewhere on the map), so visiting one after the other gains"
        " nothing (`planner.instances.with_redundant`). x = share of all landmarks that are"
        " such copies. Cumulative entropy is summed up to the step cap: a run that gave up"
        " (no informative landmark left in its view, or a limit) keeps its last entropy until"
        " the cap, so a policy that stops early is not rewarded for it.",
        "",
    ]
    rows = []
    for d in ("salp", "warehouse", "forestfire"):
        for m in STAGE1:
            vals = [
                _f(s["redundant"].get(f"{d}/{p}/{m}", {}).get("mean_cumulative_entropy"), 1)
                for p in (0, 60)
            ]
            rows.append((f"cumulative entropy, {d}, {m.upper()}, 0 % -> 60 % redundant",
                         NOT_GIVEN, NOT_RUN, " -> ".join(vals)))  # fmt: skip
    L += _three(rows)
    L += ["| domain | redundant % | method | mean cumulative entropy | collapsed/runs |"
          " mean steps (all runs) |", "|---|---|---|---|---|---|"]  # fmt: skip
    for k, r in s["redundant"].items():
        d, p, m = k.split("/")
        L.append(
            f"| {d} | {p} | {m} | {_f(r['mean_cumulative_entropy'], 1)} |"
            f" {r['collapsed']}/{r['runs']} | {_f(r['mean_steps_all_runs'], 1)} |"
        )
    return L + [""]


def _time_cell(r: dict[str, Any]) -> str:
    """Mean seconds of the runs that returned, and how many ran over the stage-1 limit."""
    if not r:
        return "-"
    over = r.get("over_limit", r.get("killed", 0))
    mean = r.get("mean_seconds")
    text = "-" if mean is None else f"{mean:.3f} s"
    return text + (f" ({over}/{r['runs']} over the limit)" if over else "")


def _section_stage1time(s: dict[str, Any], made_by: Any) -> list[str]:
    t = s["stage1time"]
    L = [
        "## Fig. 3 iv: stage-1 planning time versus robots",
        "",
        "![stage1](figures/fig3_iv_stage1_time.png)",
        "",
        *made_by("stage1time"),
    ]
    ours = "; ".join(
        f"{d} " + ", ".join(f"{m.upper()} {_time_cell(t.get(f'{d}/35/{m}', {}))}"
                            for m in STAGE1)
        for d in ("salp", "warehouse", "forestfire")
    )  # fmt: skip
    L += _three([("stage-1 time, 35 robots (mean)", PAPER["fig3iv_35"], NOT_RUN, ours)])
    L += [
        "Mean seconds over the runs that returned; in brackets, runs stopped by the stage-1"
        " limit (`--stage1-limit`: the planner's timeout, or killed when it overran the limit"
        " by the grace) out of all runs.",
        "",
        "| domain | robots | CIMOP s | ARVI s | SAIA s |",
        "|---|---|---|---|---|",
    ]
    keys = sorted({tuple(k.split("/")[:2]) for k in t}, key=lambda x: (x[0], int(x[1])))

    for d, n in keys:
        cells = [_time_cell(t.get(f"{d}/{n}/{m}", {})) for m in STAGE1]
        L.append(f"| {d} | {n} | " + " | ".join(cells) + " |")
    return L + [""]


def _section_success(s: dict[str, Any], made_by: Any) -> list[str]:
    x = s["success"]
    b = x["budgets"]
    lo = f"{min(b):g}"
    L = [
        "## Fig. 4: success rate versus planning-time budget",
        "",
        "![success](figures/fig4_success_rate.png)",
        "",
        *made_by("success"),
        f"{x['instances']} generated instances ({x['instances'] // 3} per domain) per size,"
        " 3 objectives. Success"
        " = the plan's total equals the lexicographic optimum under the instance's order,"
        " certified by LCBS at the largest budget. Each method ran once per instance with the"
        " largest budget (killed 5 s past it); it counts at budget B when it returned the"
        " optimum within B seconds.",
        "",
    ]
    rows = []
    for n, y in x["sizes"].items():
        sp = y["success_percent"]
        ours = "; ".join(f"{a} {sp[a][lo]:.0f} %" for a in sp)
        paper = PAPER["fig4"] if n == "5" else "(the paper uses 5 robots)"
        rows.append((f"success at {lo} s, {n} robots", paper, NOT_RUN, ours))
    L += _three(rows)
    for n, y in x["sizes"].items():
        L += [f"**{n} robots** ({y['certified']} of {x['instances']} certified):", ""]
        L += ["| method | " + " | ".join(f"{v:g} s" for v in b) + " |", "|---|" + "---|" * len(b)]
        for a, row in y["success_percent"].items():
            L.append(f"| {a} | " + " | ".join(f"{row[f'{v:g}']:.0f} %" for v in b) + " |")
        L += [
            "",
            f"- slowest certified LCBS run: {_f(y['lcbs_max_seconds'])} s; MO-CBS completed its"
            f" frontier on {y['mocbs_complete']} of {x['instances']}; scalarised CBS M checks:"
            f" {y['scalarized_m_checks']}.",
            "",
        ]
    L += [
        f"- MO-CBS lex-minimum vs LCBS mismatches: {x['mocbs_lcbs_mismatches']}.",
        "- `lcbs-plain` is the paper's Algorithm 4 with LA* (see the ablation below for what"
        " it is here). BB-MO-CBS-1 has no preference order: its one plan is minimal in"
        " objective *index* order, so it fails where the context puts another objective"
        " first.",
        "",
    ]
    return L


def _section_ablation(s: dict[str, Any], made_by: Any) -> list[str]:
    x = s["ablation"]
    L = [
        "## Ablation: what each LCBS improvement buys (Fig. 4 instances)",
        "",
        *made_by("ablation"),
        f"The Fig. 4 instances ({x['robots']} robots), budget {x['budget']:g} s, one"
        " improvement switched off at a time; `lcbs-plain` is the preset `LcbsConfig.plain()`"
        " (the paper's Algorithm 4 with LA*: first conflict, no bounds, no bypass, no target"
        " or rectangle reasoning, conflicts as exact ties only; merging only where termination"
        " needs it). The paper has no ablation.",
        "",
        "| variant | optimal/runs | mean s (optimal) | max s | CT nodes (sum) | low-level"
        " expansions (sum) |",
        "|---|---|---|---|---|---|",
    ]
    for a, r in x["methods"].items():
        L.append(
            f"| {a} | {r['optimal']}/{r['runs']} | {_f(r['mean_seconds'])} |"
            f" {_f(r['max_seconds'])} | {r['ct_nodes']} | {r['expansions']} |"
        )
    return L + [""]


def _section_total(s: dict[str, Any], made_by: Any) -> list[str]:
    t = s["total"]
    L = [
        "## Fig. 6: total planning time (stage 1 + stage 2), hardware variants, 5 robots",
        "",
        "![total](figures/fig6_total_time.png)",
        "",
        *made_by("total"),
    ]
    cl = t.get("cimop+lcbs", {})
    others = [r["max_total_seconds"] for c, r in t.items() if c != "cimop+lcbs"]
    others = [v for v in others if v is not None]
    L += _three([
        ("CIMOP + LCBS, max total", PAPER["fig6_cimop"], NOT_RUN,
         f"{_f(cl.get('max_total_seconds'))} s ({cl.get('solved')}/{cl.get('runs')} solved)"),
        ("other combinations, range of their max totals", PAPER["fig6_other"], NOT_RUN,
         f"{_f(min(others) if others else None)}-{_f(max(others) if others else None)} s"),
    ])  # fmt: skip
    L += ["| stage 1 + stage 2 | solved/runs | mean stage 1 s | mean stage 2 s | max total s |",
          "|---|---|---|---|---|"]  # fmt: skip
    for c, r in t.items():
        L.append(
            f"| {c} | {r['solved']}/{r['runs']} | {_f(r['mean_stage1_seconds'])} |"
            f" {_f(r['mean_stage2_seconds'])} | {_f(r['max_total_seconds'])} |"
        )
    return L + [""]


def _section_salp35(s: dict[str, Any], made_by: Any) -> list[str]:
    x = s["salp35"]
    L = ["## Stage 2 of the 35 built-in salp robots", "", *made_by("salp35")]
    ours = "; ".join(
        f"{a} killed" if r.get("killed") else f"{a} {r.get('status')} {_f(r.get('seconds'), 2)} s"
        for a, r in x.items()
    )
    L += _three([("stage 2, 35 salp robots", "no such claim", AUTHORS_CPP["salp35"], ours)])
    L += ["| method | status | seconds | total |", "|---|---|---|---|"]
    for a, r in x.items():
        st = "killed" if r.get("killed") else f"{r.get('status')} ({r.get('reason')})"
        L.append(f"| {a} | {st} | {_f(r.get('seconds'))} | {r.get('total')} |")
    return L + [""]


SECTIONS = (
    ("success", _section_success),
    ("ablation", _section_ablation),
    ("total", _section_total),
    ("entropy", _section_entropy),
    ("redundant", _section_redundant),
    ("stage1time", _section_stage1time),
    ("salp35", _section_salp35),
)


def write_results_md(summary: dict[str, Any], command: str) -> None:
    s = summary
    cmds = s.get("commands", {})

    def made_by(name: str) -> list[str]:
        c = cmds.get(name)
        return [f"Made by `{c[0]}` ({c[1]}).", ""] if c else []

    L = [
        "# Paper experiments on this machine",
        "",
        "Generated by `bench/paper_experiments.py` (`make bench-paper`; do not edit by hand:"
        " rerun it). Each figure has one comparison table with three labelled columns: the"
        " **paper**'s reported number (its text; `bench/paper_report.py` `PAPER`), the"
        " **authors' C++ program** as measured on this machine (only where it was run:"
        " issue #4), and **ours** (the run named under the heading). Then the detail of our"
        " run. Times are wall-clock on a shared 2-core machine with other jobs running.",
        "",
        f"- last command: `{command}`",
        f"- machine: {platform.platform()}, {os.cpu_count()} cores, Python"
        f" {platform.python_version()}; finished {time.strftime('%Y-%m-%d %H:%M:%S %Z')}",
        f"- settings: {json.dumps(s.get('settings', {}))}",
        f"- instances: {s.get('settings', {}).get('instances', 5)} generated instances per"
        " domain (`planner.instances`, seeds 0, 1, ..., randomised starts, true context ="
        " seed mod 3); Fig. 6 on the built-in hardware"
        " variants; raw rows in `bench/results/paper_*.jsonl`, tables"
        " `bench/results/paper_*.csv`.",
        "",
    ]
    for key, fn in SECTIONS:
        if key in s:
            L += fn(s, made_by)
    if NOTES.exists():
        L += [NOTES.read_text().rstrip(), ""]
    DOCS.write_text("\n".join(L) + "\n")
