"""Executable style: the lint rules and the type check that pyproject.toml declares pass.

``ruff check`` (E, F, I, B and McCabe 15, today's offenders listed per file so that the list can
only shrink) and ``mypy`` (the layers in ``[tool.mypy] files``) run as the README's test command
runs them, so CI and a developer see the same verdict.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check_passes() -> None:
    if shutil.which("ruff") is None:
        pytest.fail("ruff is not installed: it is in the test extras (pip install -e '.[test]')")
    done = subprocess.run(["ruff", "check", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]


def test_mypy_passes(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "mypy_cache")],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
