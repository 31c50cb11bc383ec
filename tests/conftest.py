"""Shared fixtures: where the ANSUR II training split lives, the template."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

# `make test` runs two test processes (pytest-xdist, whole files to each): each gets its own Redis
# database, the base one (BODYATLAS_TEST_REDIS, db 11 by default) + its index, so the Celery workers
# of one process never take the other's tasks and one's flush leaves the other's queue alone.
_worker = os.environ.get("PYTEST_XDIST_WORKER", "")
if _worker.startswith("gw"):
    _base = os.environ.get("BODYATLAS_TEST_REDIS", "redis://127.0.0.1:6379/11")
    _match = re.fullmatch(r"(.*/)(\d+)", _base)
    _db = int(_match.group(2)) if _match else 0
    os.environ["BODYATLAS_TEST_REDIS"] = f"{_match.group(1) if _match else _base.rstrip('/') + '/'}" \
                                         f"{(_db + int(_worker[2:])) % 16}"

REPO = Path(__file__).resolve().parents[1]
ANSUR_DIR = REPO.parent / "shared" / "data" / "ansur2"


@pytest.fixture(scope="session")
def ansur_dir() -> Path:
    if not (ANSUR_DIR / "ANSUR_II_MALE_train.csv").exists():
        pytest.fail(f"ANSUR II data not found at {ANSUR_DIR} (../shared/data/ansur2 beside the repo)")
    return ANSUR_DIR


@pytest.fixture(scope="session")
def template():
    from bodyatlas.body.template import load_template

    return load_template()
