"""planner/ is a pure library: no web, zenoh, pydantic, logging handlers, plotting or print."""

from __future__ import annotations

import ast
from pathlib import Path

PLANNER = Path(__file__).resolve().parents[1] / "planner"
FORBIDDEN = {
    "fastapi",
    "zenoh",
    "pydantic",
    "pydantic_settings",
    "matplotlib",
    "uvicorn",
    "starlette",
    "httpx",
    "service",
    "schemas",
    "robot_agent",
    "mrcussp",
}


def _modules():
    files = sorted(PLANNER.rglob("*.py"))
    assert files, "planner sources not found"
    return files


def test_planner_imports_nothing_forbidden():
    bad = []
    for f in _modules():
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for n in names:
                if n.split(".")[0] in FORBIDDEN:
                    bad.append(f"{f.name}: imports {n}")
    assert bad == []


def test_planner_has_no_print_exit_or_logging_handlers():
    bad = []
    for f in _modules():
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                fn = node.func
                name = (
                    fn.id
                    if isinstance(fn, ast.Name)
                    else fn.attr
                    if isinstance(fn, ast.Attribute)
                    else ""
                )
                if name in {
                    "print",
                    "exit",
                    "basicConfig",
                    "StreamHandler",
                    "FileHandler",
                    "addHandler",
                    "deepcopy",
                }:
                    bad.append(f"{f.name}:{node.lineno}: {name}()")
    assert bad == []
