"""A PNG of a mission's trajectories from its replay document (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from planner.domain import Domain


def plot_replay(domain: Domain, replay: dict[str, Any], path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = domain.grid
    fig, ax = plt.subplots(figsize=(max(6.0, g.width * 0.45), max(4.0, g.height * 0.45)))
    blocked = [[0.0 if g.is_free((x, y)) else 1.0 for x in range(g.width)] for y in range(g.height)]
    ax.imshow(blocked, cmap="Greys", vmin=0, vmax=1.6, origin="upper")
    for lm in domain.landmarks:
        xs = [s[0] for s in lm.slots]
        ys = [s[1] for s in lm.slots]
        ax.scatter(xs, ys, marker="s", s=120, facecolors="none", edgecolors="tab:orange")
        ax.annotate(lm.name, lm.cell, textcoords="offset points", xytext=(4, 6), fontsize=8)
    cmap = plt.get_cmap("tab10")
    split = replay.get("stage2_start", {})
    for k, (robot, traj) in enumerate(replay["trajectories"].items()):
        c = cmap(k % 10)
        s = split.get(robot, len(traj) - 1)
        off = (k - len(replay["trajectories"]) / 2) * 0.04
        xs = [p[0] + off for p in traj]
        ys = [p[1] + off for p in traj]
        ax.plot(xs[: s + 1], ys[: s + 1], "-", color=c, lw=1.8, label=f"{robot} stage 1")
        ax.plot(xs[s:], ys[s:], "--", color=c, lw=1.8)
        ax.plot(xs[0], ys[0], "o", color=c, ms=7)
        ax.plot(xs[-1], ys[-1], "*", color=c, ms=12)
    info = replay["mission"]
    ax.set_title(
        f"{info['domain']}: {info['status']}, context {info['inferred_context']}"
        f" (solid: inference, dashed: LCBS)",
        fontsize=9,
    )
    ax.set_xticks(range(g.width))
    ax.set_yticks(range(g.height))
    ax.tick_params(labelsize=6)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
