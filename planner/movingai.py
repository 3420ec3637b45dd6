"""Parsers for MovingAI ``.map`` and ``.scen`` files and the paper's ``.cost`` layers.

The parsers take text; the ``load_*`` helpers read a path and call them, so the library
stays usable on in-memory data.

Example
-------
>>> g = parse_map("type octile\\nheight 2\\nwidth 3\\nmap\\n..@\\n...\\n")
>>> g.width, g.height
(3, 2)
>>> parse_scen("version 1\\n0\\tm.map\\t3\\t2\\t0\\t0\\t2\\t1\\t3.0\\n")
[ScenarioRow(start=(0, 0), goal=(2, 1), map_name='m.map', optimal_length=3.0)]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InvalidProblem
from planner.grid import XY, Grid


@dataclass(frozen=True)
class ScenarioRow:
    start: XY
    goal: XY
    map_name: str = ""
    optimal_length: float = 0.0


def parse_map(text: str, name: str = "") -> Grid:
    lines = [ln.rstrip("\r") for ln in text.splitlines()]
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip().lower() != "map":
        parts = lines[i].split(None, 1)
        if parts:
            header[parts[0].lower()] = parts[1].strip() if len(parts) > 1 else ""
        i += 1
    if i == len(lines):
        raise InvalidProblem(f"map {name or ''}: no 'map' line".replace("  ", " "))
    try:
        height, width = int(header["height"]), int(header["width"])
    except (KeyError, ValueError):
        raise InvalidProblem(f"map {name}: missing or bad 'height'/'width' header") from None
    rows = [ln for ln in lines[i + 1 :] if ln.strip()]
    if len(rows) < height:
        raise InvalidProblem(f"map {name}: {len(rows)} rows, header says {height}")
    rows = [r[:width] for r in rows[:height]]
    if any(len(r) != width for r in rows):
        raise InvalidProblem(f"map {name}: a row is shorter than width {width}")
    return Grid.from_strings(rows, name=name)


def parse_scen(text: str) -> list[ScenarioRow]:
    out = []
    for n, ln in enumerate(text.splitlines(), 1):
        parts = ln.split()
        if not parts or parts[0].lower() == "version":
            continue
        if len(parts) < 8:
            raise InvalidProblem(f"scenario line {n}: expected 9 fields, got {len(parts)}")
        try:
            sx, sy, gx, gy = (int(p) for p in parts[4:8])
            opt = float(parts[8]) if len(parts) > 8 else 0.0
        except ValueError:
            raise InvalidProblem(f"scenario line {n}: non-numeric coordinates") from None
        out.append(ScenarioRow((sx, sy), (gx, gy), parts[1], opt))
    return out


def parse_cost(text: str, width: int, height: int, name: str = "") -> np.ndarray:
    """A cost layer ``(height, width)``; raises when its size differs from the map's."""
    try:
        vals = [float(v) for v in text.split()]
    except ValueError:
        raise InvalidProblem(f"cost layer {name}: non-numeric value") from None
    if len(vals) != width * height:
        raise InvalidProblem(
            f"cost layer {name}: {len(vals)} values, the {width}x{height} map"
            f" needs {width * height}"
        )
    return np.array(vals, dtype=np.float64).reshape(height, width)


def _read(path: str | Path, what: str) -> str:
    p = Path(path)
    try:
        return p.read_text()
    except FileNotFoundError:
        raise InvalidProblem(f"{what} file not found: {p}") from None
    except (IsADirectoryError, UnicodeDecodeError, PermissionError) as exc:
        raise InvalidProblem(f"cannot read {what} file {p}: {exc}") from None


def load_map(path: str | Path) -> Grid:
    return parse_map(_read(path, "map"), name=Path(path).name)


def load_scen(path: str | Path) -> list[ScenarioRow]:
    return parse_scen(_read(path, "scenario"))


def load_cost(path: str | Path, grid: Grid) -> np.ndarray:
    return parse_cost(_read(path, "cost"), grid.width, grid.height, name=Path(path).name)
