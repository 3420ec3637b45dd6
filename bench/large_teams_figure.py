"""The gap-against-time figure of issue #16, drawn from ``bench/large_teams.py``'s JSON rows.

One line per row (map, k, objectives): the leading objective's gap in % of the certified
bound, ``100 (total - bound) / bound``, as a step function of the seconds since the solve
started, from the row's ``trace`` (every improvement of the plan and every rise of the
bound). Rows from before the trace carried the bound use the row's final bound.

    python -m bench.large_teams_figure rows.jsonl --out docs/figures/large_teams_gap.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def curve(row: dict) -> tuple[list[float], list[float]]:
    """``(seconds, leading gap %)`` points of one row, extended to the row's end."""
    lead = [row["objectives"].index(n) for n in row["order"]][0]
    xs: list[float] = []
    ys: list[float] = []
    for point in row["trace"]:
        t, total = point[0], point[1]
        bound = point[2] if len(point) > 2 else row["lower_bound"]
        b = bound[lead]
        xs.append(float(t))
        ys.append(100.0 * (total[lead] - b) / b if b else 0.0)
    if xs:
        xs.append(max(float(row["seconds"]), xs[-1]))
        ys.append(ys[-1])
    return xs, ys


def label(row: dict) -> str:
    return f"{row['map']} k={row['k']} {len(row['objectives'])} obj"


def draw(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    cmap = plt.get_cmap("tab20")
    colours = [cmap(i) for i in range(20)]
    for n, row in enumerate(rows):
        xs, ys = curve(row)
        if xs:
            c = colours[n % len(colours)]
            ls = "-" if len(row["objectives"]) == 1 else "--"
            ax.step(xs, ys, where="post", label=label(row), color=c, ls=ls)
            ax.plot(xs[:1], ys[:1], "o", color=c, ms=4)
    ax.axhline(5.0, color="grey", ls=":", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("seconds since the solve started (dot: first valid plan)")
    ax.set_ylabel("leading-objective gap to the certified bound (%)")
    ax.set_title("anytime (LaCAM first plan + LNS), loaded 2-core machine")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", type=Path, help="JSONL written by bench.large_teams --out")
    ap.add_argument("--out", type=Path, default=Path("docs/figures/large_teams_gap.png"))
    args = ap.parse_args(argv)
    rows = [json.loads(line) for line in args.rows.read_text().splitlines() if line.strip()]
    draw([r for r in rows if r.get("trace")], args.out)
    print(f"{args.out}: {len(rows)} rows")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
