"""The versioned JSON domain file format (``mrcussp-domain``, version 1) of the MR-CUSSP
problem model, :mod:`planner.domain_model`, whose names this module re-exports: read
(:func:`parse_domain`, :func:`load_domain`) and written (:func:`domain_to_dict`,
:func:`save_domain`).

File format (documented in ``docs/domain-format.md``)::

    {"format": "mrcussp-domain", "version": 1, "name": ..., "map": "x.map" | {"rows": [...]},
     "objectives": [{"name": ..., "file": "x.cost" | "values": [[...]], "wait_cost": null}],
     "contexts": [{"name": ..., "order": [objective names], "prior": 1.0}],
     "landmarks": [{"name": ..., "cell": [x, y], "configuration": "chain",
                    "team_size": k, "slots": [[dx, dy], ...], "observations": [[...], ...]}],
     "robots": {"starts": [[x, y], ...], "goals": [[x, y], ...]},
     "motion": {"slip": 0.0},
     "fire": {"spots": [[x, y], ...], "wind": "east", ...}}      # optional, planner.fire

Paths in the file are relative to the file's directory. Every check raises
:class:`planner.errors.InvalidProblem` with a message naming the offending entry; an
unknown key anywhere is rejected by name (a typo never silently means the default).
With a ``fire``, the file's layers are the base layers (:attr:`Domain.base_costs`) and
:attr:`Domain.costs` adds the fire at :attr:`Domain.fire_step` (:meth:`Domain.at_step`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from planner.costs import CostModel, Objective
from planner.domain_model import Configuration, Context, Domain, Landmark
from planner.errors import InvalidProblem
from planner.fire import parse_fire
from planner.grid import XY, Grid
from planner.jsonread import get, only, xy, xy_list
from planner.movingai import load_cost, load_map
from planner.observation import noise_to_dict, parse_noise

__all__ = [
    "FORMAT",
    "VERSION",
    "Configuration",
    "Context",
    "Domain",
    "Landmark",
    "cost_text",
    "domain_to_dict",
    "load_domain",
    "map_text",
    "parse_domain",
    "save_domain",
]

FORMAT = "mrcussp-domain"
VERSION = 1

# the keys each object of the file may have (anything else is rejected, by name)
TOP_KEYS = (
    "format", "version", "name", "description", "map", "objectives", "contexts",
    "landmarks", "robots", "motion", "fire",
)  # fmt: skip
MAP_KEYS = ("rows",)
OBJECTIVE_KEYS = ("name", "file", "values", "wait_cost")
CONTEXT_KEYS = ("name", "order", "prior")
LANDMARK_KEYS = ("name", "cell", "configuration", "team_size", "slots", "observations", "noise")
ROBOT_KEYS = ("starts", "goals")
MOTION_KEYS = ("slip",)


def _parse_map(ref: Any, base: Path, allow_files: bool) -> Grid:
    """``"map"``: a MovingAI file name, or inline ``{"rows": ["..@", "..."]}``."""
    if isinstance(ref, str):
        if not allow_files:
            raise InvalidProblem(
                "domain file: 'map' must be inline ({\"rows\": [...]}) in an inline domain;"
                " file names are not allowed"
            )
        return load_map(base / ref)
    if not isinstance(ref, Mapping):
        raise InvalidProblem("domain file: 'map' must be a file name or {\"rows\": [...]}")
    only(ref, MAP_KEYS, "map")
    rows = get(ref, "rows", "map")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, str) for r in rows):
        raise InvalidProblem("map.rows: expected a non-empty list of strings (MovingAI rows)")
    if not rows[0]:
        raise InvalidProblem("map.rows: rows must not be empty")
    try:
        return Grid.from_strings(rows)
    except InvalidProblem as exc:
        raise InvalidProblem(f"map.rows: {exc}") from None


def parse_domain(obj: Any, base_dir: str | Path = ".", allow_files: bool = True) -> Domain:
    """Build a :class:`Domain` from the decoded JSON ``obj``; files relative to ``base_dir``.

    With ``allow_files=False`` (domains received over a network) the domain must be fully
    inline: an inline ``map`` (``{"rows": [...]}``) and objectives with ``values``; any file
    reference raises :class:`InvalidProblem`.
    """
    base = Path(base_dir)
    if not isinstance(obj, Mapping):
        raise InvalidProblem("domain file: expected a JSON object")
    only(obj, TOP_KEYS, "domain file")
    if obj.get("format") != FORMAT:
        raise InvalidProblem(f"domain file: 'format' must be {FORMAT!r}, got {obj.get('format')!r}")
    if obj.get("version") != VERSION:
        raise InvalidProblem(
            f"domain file: unsupported version {obj.get('version')!r} (this reader: {VERSION})"
        )
    name = str(obj.get("name", "domain"))
    grid = _parse_map(get(obj, "map", "domain file"), base, allow_files)
    objs = []
    raw_objs = get(obj, "objectives", "domain file")
    if not isinstance(raw_objs, list) or not raw_objs:
        raise InvalidProblem("domain file: 'objectives' must be a non-empty list")
    for i, o in enumerate(raw_objs):
        where = f"objectives[{i}]"
        only(o, OBJECTIVE_KEYS, where)
        oname = get(o, "name", where)
        if "file" in o:
            if not allow_files:
                raise InvalidProblem(
                    f"{where}: 'file' is not allowed in an inline domain; give 'values'"
                )
            layer = load_cost(base / str(o["file"]), grid)
        elif "values" in o:
            try:
                layer = np.asarray(o["values"], dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidProblem(f"{where}: 'values' must be rows of numbers") from None
        else:
            raise InvalidProblem(f"{where}: needs 'file' or 'values'")
        wc = o.get("wait_cost")
        if wc is not None and (isinstance(wc, bool) or not isinstance(wc, (int, float))):
            raise InvalidProblem(f"{where}: 'wait_cost' must be a number or null")
        objs.append(Objective(str(oname), layer, None if wc is None else float(wc)))
    costs = CostModel(grid, tuple(objs))
    contexts = []
    raw_ctx = get(obj, "contexts", "domain file")
    if not isinstance(raw_ctx, list):
        raise InvalidProblem("domain file: 'contexts' must be a list")
    for i, c in enumerate(raw_ctx):
        where = f"contexts[{i}]"
        only(c, CONTEXT_KEYS, where)
        order = get(c, "order", where)
        if not isinstance(order, list) or not all(isinstance(s, str) for s in order):
            raise InvalidProblem(f"{where}: 'order' must be a list of objective names")
        prior = c.get("prior", 1.0)
        if isinstance(prior, bool) or not isinstance(prior, (int, float)):
            raise InvalidProblem(f"{where}: 'prior' must be a number")
        contexts.append(Context(str(get(c, "name", where)), tuple(order), float(prior)))
    landmarks = []
    raw_lm = obj.get("landmarks", [])
    if not isinstance(raw_lm, list):
        raise InvalidProblem("domain file: 'landmarks' must be a list")
    for i, lm in enumerate(raw_lm):
        where = f"landmarks[{i}]"
        only(lm, LANDMARK_KEYS, where)
        cell = xy(get(lm, "cell", where), f"{where}.cell")
        try:
            cfg = Configuration(get(lm, "configuration", where))
        except ValueError:
            raise InvalidProblem(
                f"{where}: configuration must be one of {[c.value for c in Configuration]}"
            ) from None
        offs = xy_list(get(lm, "slots", where), f"{where}.slots")
        slots = tuple((cell[0] + dx, cell[1] + dy) for dx, dy in offs)
        k = lm.get("team_size", len(slots))
        if k != len(slots):
            raise InvalidProblem(f"{where}: team_size {k} but {len(slots)} slots")
        raw_obs = get(lm, "observations", where)
        if not isinstance(raw_obs, list) or not all(
            isinstance(m, list) and all(isinstance(s, str) for s in m) for m in raw_obs
        ):
            raise InvalidProblem(f"{where}: 'observations' must be a list of lists of contexts")
        members = tuple(frozenset(m) for m in raw_obs)
        lm_name = str(lm.get("name", f"L{i}"))
        noise = None
        if lm.get("noise") is not None:
            ctx_names = tuple(c.name for c in contexts)
            noise = parse_noise(lm["noise"], lm_name, members, ctx_names)
        landmarks.append(Landmark(lm_name, cell, cfg, slots, members, noise))
    robots = only(get(obj, "robots", "domain file"), ROBOT_KEYS, "robots")
    starts = xy_list(get(robots, "starts", "robots"), "robots.starts")
    goals = xy_list(get(robots, "goals", "robots"), "robots.goals")
    motion = only(obj.get("motion", {}), MOTION_KEYS, "motion")
    slip = motion.get("slip", 0.0)
    if isinstance(slip, bool) or not isinstance(slip, (int, float)):
        raise InvalidProblem("motion.slip must be a number")
    fire = None if obj.get("fire") is None else parse_fire(obj["fire"])
    return Domain(
        name=name,
        grid=grid,
        costs=costs if fire is None else fire.apply(costs, 0),
        contexts=tuple(contexts),
        landmarks=tuple(landmarks),
        starts=starts,
        goals=goals,
        slip=float(slip),
        description=str(obj.get("description", "")),
        fire=fire,
        base_costs=None if fire is None else costs,
    )


def load_domain(path: str | Path) -> Domain:
    """Read a domain file (see the module docstring)."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise InvalidProblem(f"domain file not found: {p}") from None
    except (IsADirectoryError, UnicodeDecodeError, PermissionError) as exc:
        raise InvalidProblem(f"cannot read domain file {p}: {exc}") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidProblem(f"domain file {p}: not valid JSON ({exc})") from None
    return parse_domain(obj, p.parent)


def domain_to_dict(
    domain: Domain, map_file: str, layer_files: Sequence[str] | None = None
) -> dict[str, Any]:
    """The JSON object of ``domain``; layers inline unless ``layer_files`` names files."""
    objs: list[dict[str, Any]] = []
    base = domain.base_costs or domain.costs  # the fire is written as its spots, not layers
    for i, o in enumerate(base.objectives):
        entry: dict[str, Any] = {"name": o.name}
        if layer_files is not None:
            entry["file"] = layer_files[i]
        else:
            entry["values"] = [[_num(v) for v in row] for row in o.layer.tolist()]
        if o.wait_cost is not None:
            entry["wait_cost"] = o.wait_cost
        objs.append(entry)
    return {
        "format": FORMAT,
        "version": VERSION,
        "name": domain.name,
        "description": domain.description,
        "map": map_file,
        "objectives": objs,
        "contexts": [
            {"name": c.name, "order": list(c.order), "prior": c.prior} for c in domain.contexts
        ],
        "landmarks": [
            {
                "name": lm.name,
                "cell": list(lm.cell),
                "configuration": lm.configuration.value,
                "team_size": lm.team_size,
                "slots": [list(o) for o in lm.offsets()],
                "observations": [
                    [c for c in domain.context_names if c in m] for m in lm.observations
                ],
                **({} if lm.noise is None else {"noise": noise_to_dict(lm.noise)}),
            }
            for lm in domain.landmarks
        ],
        "robots": {
            "starts": [list(s) for s in domain.starts],
            "goals": [list(g) for g in domain.goals],
        },
        "motion": {"slip": domain.slip},
        **({} if domain.fire is None else {"fire": domain.fire.to_dict()}),
    }


def _num(v: float) -> int | float:
    return int(v) if float(v).is_integer() else float(v)


def map_text(grid: Grid, marks: Mapping[XY, str] | None = None) -> str:
    """MovingAI text of ``grid`` (``.`` free, ``@`` blocked, ``marks`` override cells)."""
    marks = marks or {}
    rows = []
    for y in range(grid.height):
        row = []
        for x in range(grid.width):
            ch = marks.get((x, y))
            row.append(ch if ch is not None else ("." if grid.passable[y, x] else "@"))
        rows.append("".join(row))
    head = f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n"
    return head + "\n".join(rows) + "\n"


def cost_text(layer: np.ndarray) -> str:
    """A ``.cost`` file: one row of the layer per line."""
    return "\n".join(" ".join(str(_num(v)) for v in row) for row in layer.tolist()) + "\n"


def save_domain(domain: Domain, path: str | Path) -> Path:
    """Write ``path`` (JSON) plus its map and one ``.cost`` file per objective beside it."""
    p = Path(path)
    stem = p.stem
    map_file = f"{stem}.map"
    marks = {lm.cell: "L" for lm in domain.landmarks}
    (p.parent / map_file).write_text(map_text(domain.grid, marks))
    files = []
    for o in (domain.base_costs or domain.costs).objectives:
        fname = f"{stem}-{o.name}.cost"
        (p.parent / fname).write_text(cost_text(o.layer))
        files.append(fname)
    p.write_text(json.dumps(domain_to_dict(domain, map_file, files), indent=1) + "\n")
    return p
