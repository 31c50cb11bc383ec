"""The CI lock check (.ci/check_lock.py) fails on a lock that no longer matches pyproject.toml."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("check_lock", ROOT / ".ci" / "check_lock.py")
check_lock = importlib.util.module_from_spec(spec)
spec.loader.exec_module(check_lock)

PYPROJECT = """
[project]
name = "x"
dependencies = ["numpy>=1.26", "manifold3d>=3.0,<5", "uvloop>=0.19; sys_platform == 'nonexistent'"]
[project.optional-dependencies]
worker = ["torch==2.13.0"]
"""


def run(tmp_path, lock_text, capsys):
    (tmp_path / "pyproject.toml").write_text(PYPROJECT)
    (tmp_path / "requirements.lock").write_text(lock_text)
    rc = check_lock.main(["--lock", str(tmp_path / "requirements.lock"),
                          "--pyproject", str(tmp_path / "pyproject.toml"), "--no-installed"])
    return rc, capsys.readouterr().out


def test_a_matching_lock_passes(tmp_path, capsys):
    rc, out = run(tmp_path, "numpy==2.4.6\nmanifold3d==4.0.0\ntorch==2.13.0+cpu\n", capsys)
    assert rc == 0, out
    assert "lock check: ok" in out


@pytest.mark.parametrize("lock, sentence", [
    ("numpy==2.4.6\ntorch==2.13.0+cpu\n", "manifold3d is required"),  # unpinned
    ("numpy==1.20.0\nmanifold3d==3.5.5\ntorch==2.13.0+cpu\n", "outside"),  # below the range
    ("numpy==2.4.6\nmanifold3d==5.0.0\ntorch==2.13.0+cpu\n", "outside"),  # above the range
    ("numpy>=2\nmanifold3d==3.5.5\ntorch==2.13.0+cpu\n", "not an exact pin"),
    ("numpy==2.4.6\nnumpy==2.4.7\nmanifold3d==3.5.5\ntorch==2.13.0\n", "pinned twice"),
])
def test_a_lock_out_of_step_fails_with_a_sentence(tmp_path, capsys, lock, sentence):
    rc, out = run(tmp_path, lock, capsys)
    assert rc == 1
    assert sentence in out


def test_the_repository_lock_matches_its_pyproject(capsys):
    rc = check_lock.main(["--lock", str(ROOT / "backend/requirements.lock"),
                          "--pyproject", str(ROOT / "backend/pyproject.toml"), "--no-installed"])
    assert rc == 0, capsys.readouterr().out
