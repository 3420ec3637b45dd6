"""The compiled kernels and which implementation runs.

Two hot loops have a C implementation beside the pure-Python reference, built by the
project's own install (``pip install -e .``, ``make venv``; ``setup.py``):

* ``_lastar.c``: LA*, :func:`planner.lastar.plan_single` (the reference is
  :func:`planner.lastar.plan_single_python`). Both pop the same states in the same order,
  so paths, costs, conflict counts, expansion counts and budget stops are equal. It also
  defines ``KeyCounts`` (``_keycounts.h`` over the hash map of ``_map.h``): a map of int
  keys to counts kept in C, which LA* reads in place where it copies any other set or
  dict of constraints per search. :class:`planner.constraints.Occupancy` (a CT node's
  counts, hence LA*'s conflict table) and :class:`planner.anytime.reservation.Reservation`
  keep their counts in them, updated by ``count`` (their Python loops in C); the
  references are ``Occupancy.add_python`` and ``Reservation._add_counts`` on dicts;
* ``_conflicts.c``: the scan of :func:`planner.cbs.conflicts.child_conflicts`, the
  conflicts of one group's new paths found from the others' counts, dicts or
  ``KeyCounts`` (the reference is ``child_conflicts_python``); both return the same list in
  the same order.

``tests/test_kernel.py`` checks LA* and the occupancy counts on random grids, costs and
constraints, ``tests/test_kernel_conflicts.py`` the conflict scans on random paths,
``tests/test_kernel_keys.py`` ``KeyCounts`` against dicts and a compiled reservation
against the Python one.

Which one runs is chosen once, at import, by the environment variable ``MRCUSSP_KERNEL``:

* unset or ``auto``: the C kernel when it was built, Python otherwise;
* ``python``: always the Python reference;
* ``c``: the C kernel, and an :class:`ImportError` saying so when it is not built.

``MRCUSSP_KERNEL_CONFLICTS`` (same values, default: ``MRCUSSP_KERNEL``'s) overrides the
choice for the conflict scan alone, so that its gain can be measured with the other
kernels on (``MRCUSSP_KERNEL_CONFLICTS=python``).

The C kernel represents a packed key as a vector of 64-bit words, one per packed field. A
problem whose step costs do not fit that (more than ``MAX_TIERS`` packed tiers, or a cell
cost of ``2**MAX_STEP_BITS`` quanta or more) runs the Python search instead; see
:func:`graph`.

>>> MODE in ("auto", "python", "c")
True
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType
from typing import Any

from planner.costs import Packing
from planner.grid import Grid

#: packed tiers the C kernel handles (its key has one more word, for conflicts)
MAX_TIERS = 7
#: a cell cost of this many bits or more leaves too little head-room in a 64-bit word
MAX_STEP_BITS = 40


def _load(name: str) -> ModuleType | None:
    try:
        return importlib.import_module(f"planner._kernel.{name}")
    except ImportError:  # not built (no compiler at install time): the Python code runs
        return None


_ext = _load("_lastar")
_conflicts = _load("_conflicts")


def _mode(var: str, default: str) -> str:
    mode = os.environ.get(var, default).strip().lower() or default
    if mode not in ("auto", "python", "c"):
        raise ValueError(f"{var} must be auto, python or c, got {mode!r}")
    return mode


#: the compiled modules were built and import
AVAILABLE = _ext is not None and _conflicts is not None
MODE = _mode("MRCUSSP_KERNEL", "auto")
if MODE == "c" and not AVAILABLE:
    raise ImportError(
        "MRCUSSP_KERNEL=c but the compiled kernels (planner._kernel._lastar, _conflicts)"
        " are not built: reinstall with a C compiler (pip install -e .) or unset"
        " MRCUSSP_KERNEL"
    )
#: the C kernels are used (by :func:`planner.lastar.plan_single`, ``Occupancy`` and
#: ``Reservation``)
ENABLED = AVAILABLE and MODE != "python"
#: the choice for the conflict scan (``MRCUSSP_KERNEL_CONFLICTS``, default ``MODE``)
CONFLICTS_MODE = _mode("MRCUSSP_KERNEL_CONFLICTS", MODE)
if CONFLICTS_MODE == "c" and _conflicts is None:
    raise ImportError(
        "the compiled conflict scan (planner._kernel._conflicts) is not built: reinstall"
        " with a C compiler (pip install -e .) or unset MRCUSSP_KERNEL(_CONFLICTS)"
    )
#: the compiled child-conflict scan when chosen, else ``None``
CONFLICTS: ModuleType | None = _conflicts if CONFLICTS_MODE != "python" else None


def extension() -> Any:
    """The compiled LA* module (raises :class:`ImportError` when it is not built)."""
    if _ext is None:
        raise ImportError("the compiled LA* kernel (planner._kernel._lastar) is not built")
    return _ext


def conflicts() -> Any:
    """The compiled conflict-scan module (raises :class:`ImportError` when not built)."""
    if _conflicts is None:
        raise ImportError("the compiled conflict scan (planner._kernel._conflicts) is not built")
    return _conflicts


def graph(grid: Grid, packing: Packing) -> Any | None:
    """The kernel's graph for ``grid`` under ``packing``; ``None`` when it does not fit the
    kernel (too many tiers or too large a cell cost), so the Python search must run.

    The kernel finds the neighbours itself, from ``grid.passable``, in the order of
    :attr:`planner.grid.Grid.neighbors` (``tests/test_kernel.py`` checks they are equal).
    """
    ext = extension()
    if packing.width > MAX_TIERS:
        return None
    move, wait = packing.tiers
    if int(max(move.max(), wait.max(), 1)).bit_length() >= MAX_STEP_BITS:
        return None
    return ext.graph(grid.passable, grid.width, move, wait, packing.width)


def step_distances(grid: Grid, target: int, banned: int = -1) -> list[int]:
    """:meth:`planner.grid.Grid.step_distances` (moves to ``target``, the edge
    ``banned``-``target`` cut), in C when the kernel is enabled; the same list."""
    if ENABLED:
        assert _ext is not None
        return _ext.steps(grid.passable, grid.width, target, banned)
    return grid.step_distances(target, banned)


def pack(packing: Packing, words: tuple[int, ...]) -> int:
    """The packed integer of a cost given as tiers, highest first (``Packing``'s layout)."""
    out = 0
    for w in words:
        out = (out << packing.bits) + w
    return out
