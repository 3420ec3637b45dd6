"""Every example in README.md and docs/*.md marked runnable runs, and prints what the docs show.

The marker is the fenced block's info string: ```` ```sh runnable ```` (run by ``sh -e`` with
the project's ``mrcussp`` on ``PATH``) or ```` ```python runnable ```` (run by this
interpreter). Both run from the repository root, on the bundled data only. A block fenced
```` ```output ```` right after a runnable one is its expected stdout: compared line by
line after stripping trailing spaces, where ``...`` stands for any text (within a line, or,
alone on a line, for any number of lines). A runnable block must exit 0 and show its output.

Examples that cannot run here stay unmarked, and their text says why (``mrcussp demo``
starts a service and five robot processes, ``docs/scaling.md`` needs a Ray cluster, the
benchmarks need ``../shared`` and minutes). The ```` ```json ```` domain documents of
``docs/domain-format.md`` are loaded by ``tests/test_domain.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```\s*$", re.M | re.S)


@dataclass(frozen=True)
class Example:
    doc: Path
    line: int
    lang: str
    code: str
    expected: str | None

    @property
    def id(self) -> str:
        return f"{self.doc.relative_to(ROOT)}:{self.line}"


def examples(doc: Path) -> list[Example]:
    text = doc.read_text()
    blocks = [
        (text.count("\n", 0, m.start()) + 1, m.group(1).split(), m.group(2), m.end())
        for m in FENCE.finditer(text)
    ]
    out = []
    for i, (line, info, body, end) in enumerate(blocks):
        if len(info) < 2 or info[1] != "runnable":
            continue
        expected = None
        if i + 1 < len(blocks):
            nline, ninfo, nbody, _ = blocks[i + 1]
            between = text[end : text.index("```output", end)] if ninfo == ["output"] else "x"
            if ninfo == ["output"] and between.strip() == "":
                expected = nbody
        out.append(Example(doc, line, info[0], body, expected))
    return out


ALL = [e for d in DOCS for e in examples(d)]


def unmarked(doc: Path) -> list[tuple[int, str]]:
    """(line, the paragraph before it) of each shell or Python block not marked runnable."""
    text = doc.read_text()
    out, prev_end = [], 0
    for m in FENCE.finditer(text):
        info = m.group(1).split()
        if info[:1] in (["sh"], ["python"]) and "runnable" not in info:
            before = [p for p in text[prev_end : m.start()].split("\n\n") if p.strip()]
            out.append((text.count("\n", 0, m.start()) + 1, before[-1] if before else ""))
        prev_end = m.end()
    return out


def matches(expected: str, actual: str) -> bool:
    """``actual`` fits ``expected``, where ``...`` is any text (a line of it: any lines)."""
    parts = []
    for ln in expected.rstrip("\n").splitlines():
        if ln.strip() == "...":
            parts.append(r"(?:.*\n)*?")
        else:
            parts.append(".*?".join(re.escape(p) for p in ln.rstrip().split("...")) + r"[ \t]*\n")
    lines = [ln.rstrip() for ln in actual.splitlines()]
    return re.fullmatch("".join(parts), "\n".join(lines) + "\n") is not None


def run(ex: Example) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    if ex.lang == "sh":
        cmd = ["sh", "-e", "-c", ex.code]
    elif ex.lang == "python":
        cmd = [sys.executable, "-c", ex.code]
    else:
        raise AssertionError(f"{ex.id}: runnable blocks are sh or python, not {ex.lang!r}")
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


#: every page whose examples can run on the bundled data (the others need a server, a
#: cluster, several processes or ../shared: see the module docstring)
RUNNABLE_PAGES = {"README.md", "domain-format.md", "service.md", "missions.md"}


def test_the_docs_have_runnable_examples_that_show_their_output():
    assert {e.doc.name for e in ALL} >= RUNNABLE_PAGES
    assert {e.lang for e in ALL} == {"sh", "python"}
    assert [e.id for e in ALL if e.expected is None] == []


@pytest.mark.parametrize("page", sorted(RUNNABLE_PAGES))
def test_an_example_that_is_not_run_says_so(page: str):
    """On the pages with runnable examples, a shell or Python block left unmarked says, in
    the paragraph just before it, that it is not run (and why)."""
    doc = next(d for d in DOCS if d.name == page)
    silent = [line for line, before in unmarked(doc) if "not run" not in before]
    assert silent == [], f"{page}: blocks at lines {silent} are neither runnable nor say why"


@pytest.mark.parametrize("ex", ALL, ids=[e.id for e in ALL])
def test_example_runs_and_prints_what_the_docs_show(ex: Example):
    r = run(ex)
    assert r.returncode == 0, f"{ex.id} exited {r.returncode}:\n{r.stderr[-2000:]}"
    if ex.expected is not None:  # (always, by the test above)
        assert matches(ex.expected, r.stdout), (
            f"{ex.id}: output differs from the docs\n--- docs\n{ex.expected}\n--- got\n{r.stdout}"
        )


def test_the_matcher():
    assert matches("a ...\n...\nz\n", "a b c\nx\ny\nz\n")
    assert matches("a\n...\nz\n", "a\nz\n")
    assert not matches("a\nz\n", "a\nb\nz\n")
    assert not matches("total: time=256\n", "total: time=257\n")
