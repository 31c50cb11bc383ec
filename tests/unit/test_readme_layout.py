"""The README's `## Layout` block against the tree: every path it names exists, and it names every part.

The block is an indented tree: a line at indent 0 names a path of the repository, at indent 2 a path
of `backend/bodyatlas/`, deeper a path inside the entry above it; more indented lines continue the
description. Paths also stand in the descriptions (`routes/`, `cli.py`, `ops/compose_test.sh`): each
must exist in its entry's folder, beside the entry, or in the repository.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "backend" / "bodyatlas"
# a path in a description: a name with a slash after it, or a file name with one of these endings
PATH_TOKEN = re.compile(r"(?<![\w./-])((?:[\w.-]+/)*\w[\w.-]*(?:/|\.(?:py|sh|yml|yaml|ts|md)))(?![\w/-])")


def layout_block(text: str) -> list[str]:
    section = text.split("\n## Layout\n", 1)[1].split("\n## ", 1)[0]
    return section.split("```", 2)[1].strip("\n").splitlines()


def entries(lines: list[str]) -> list[tuple[Path, str]]:
    """(the entry's path, its description with its continuation lines), in the block's order."""
    out: list[tuple[Path, str]] = []
    stack: list[tuple[int, Path]] = []  # (indent, folder) of the entries that are folders, outermost first
    for line in lines:
        indent = len(line) - len(line.lstrip(" "))
        name, _, description = line.strip().partition(" ")
        if indent > 4 or not name:  # a description's continuation
            out[-1] = (out[-1][0], out[-1][1] + " " + line.strip())
            continue
        while stack and stack[-1][0] >= indent:
            stack.pop()
        base = REPO if indent == 0 else stack[-1][1] if stack else PACKAGE
        path = base / name.rstrip("/")
        out.append((path, description.strip()))
        if name.endswith("/"):
            stack.append((indent, path))
    return out


def named_paths(lines: list[str]) -> dict[Path, str]:
    """Every path the block names (entries and the paths in their descriptions) -> the line it stands in."""
    named = {}
    for path, description in entries(lines):
        named[path] = path.name
        for token in PATH_TOKEN.findall(description):
            places = [path / token, path.parent / token, REPO / token] if path.is_dir() else \
                [path.parent / token, REPO / token]
            hit = next((p for p in places if p.exists()), None)
            named[hit or path / token] = f"{token} (in the line of {path.name})"
    return named


LINES = layout_block((REPO / "README.md").read_text())


def test_the_parser_reads_the_block():
    paths = [p for p, _ in entries(LINES)]
    assert PACKAGE in paths and PACKAGE / "worker" / "tasks" in paths and REPO / "benchmarks" in paths
    assert len(paths) > 15
    # a made-up block: a name that does not exist is reported, as the test below would
    fake = named_paths(["backend/bodyatlas/", "  nowhere/     gone.py and routes/", "frontend/      Vite"])
    assert PACKAGE / "nowhere" in fake and not (PACKAGE / "nowhere").exists()


def test_every_path_the_layout_names_exists():
    missing = sorted(f"{where} -> {p.relative_to(REPO)}" for p, where in named_paths(LINES).items() if not p.exists())
    assert not missing, f"the README's layout names paths that are not in the tree: {missing}"


def test_the_layout_names_every_folder_and_top_level_module():
    named = set(named_paths(LINES))
    tracked = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    top = {REPO / f.split("/")[0] for f in tracked if "/" in f and not f.startswith(".")}
    parts = {REPO / "backend"} | top  # backend/ is named by backend/bodyatlas/
    parts |= {p for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"}
    parts |= {p for p in PACKAGE.glob("*/*") if p.is_dir() and p.name != "__pycache__"}
    parts |= {p for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}
    named |= {p.parent for p in named if p.parent != REPO}  # a folder whose files are named is named
    unnamed = sorted(str(p.relative_to(REPO)) for p in parts if p not in named)
    assert not unnamed, f"the README's layout does not name: {unnamed}"
