"""Fails when backend/requirements.lock no longer matches backend/pyproject.toml or the environment.

Three checks, each printed with what it found:
1. every requirement of the project (base and every extra, markers evaluated here) is pinned
   in the lock with `==`, at a version its specifier admits;
2. every locked package is installed at its locked version (the lock installed as written);
3. `pip check`: the installed set is consistent (no requirement of an installed package broken).

Usage: python .ci/check_lock.py [--lock backend/requirements.lock] [--pyproject backend/pyproject.toml]
Exit 0 when all hold, 1 with one sentence per problem otherwise.
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import subprocess
import sys
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version


def read_lock(path: Path) -> tuple[dict[str, Version], list[str]]:
    pins: dict[str, Version] = {}
    problems = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if "==" not in line:
            problems.append(f"{path}:{n}: '{line}' is not an exact pin (name==version)")
            continue
        name, version = (x.strip() for x in line.split("==", 1))
        key = canonicalize_name(name)
        if key in pins:
            problems.append(f"{path}:{n}: {name} is pinned twice")
        pins[key] = Version(version)
    return pins, problems


def project_requirements(path: Path) -> list[Requirement]:
    project = tomllib.loads(path.read_text())["project"]
    reqs = [Requirement(r) for r in project.get("dependencies", [])]
    for extra, items in project.get("optional-dependencies", {}).items():
        reqs += [Requirement(r) for r in items]
    return [r for r in reqs if r.marker is None or r.marker.evaluate({"extra": ""})]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lock", type=Path, default=Path("backend/requirements.lock"))
    ap.add_argument("--pyproject", type=Path, default=Path("backend/pyproject.toml"))
    ap.add_argument("--no-installed", action="store_true", help="skip checks 2 and 3 (no environment)")
    args = ap.parse_args(argv)

    pins, problems = read_lock(args.lock)
    reqs = project_requirements(args.pyproject)
    for req in reqs:
        pin = pins.get(canonicalize_name(req.name))
        if pin is None:
            problems.append(f"{req.name} is required by {args.pyproject} but not pinned in {args.lock}")
        elif not req.specifier.contains(pin, prereleases=True):
            problems.append(f"{args.lock} pins {req.name}=={pin}, outside {args.pyproject}'s '{req.specifier}'")
    print(f"lock check: {len(reqs)} project requirements, {len(pins)} pins")

    if not args.no_installed:
        missing = 0
        for key, pin in sorted(pins.items()):
            try:
                have = Version(md.version(key))
            except md.PackageNotFoundError:
                problems.append(f"{key}=={pin} is locked but not installed (the lock did not install)")
                missing += 1
                continue
            if have != pin:
                problems.append(f"{key} is installed at {have}, the lock pins {pin}")
        print(f"lock check: {len(pins) - missing} of {len(pins)} locked packages installed")
        pip = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True)
        if pip.returncode != 0:
            problems += [f"pip check: {line}" for line in pip.stdout.splitlines() if line.strip()]

    for p in problems:
        print(f"lock check: FAIL: {p}")
    if not problems:
        print("lock check: ok")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
