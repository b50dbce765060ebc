"""Helpers the tests share: the repository root, the CLI (in this process or as a child), a result
store's rows, and a scenario file built from a shipped one with some fields changed."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

#: The checkout's root (tests/ lives directly in it).
ROOT = Path(__file__).resolve().parents[1]
#: Small input files the tests read (rule files, golden rows).
DATA = ROOT / "tests" / "data"


def cli_here(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str]:
    """The CLI in this process (for refusals that happen before any simulation starts): exit code, stderr."""
    from sil_sumo.cli import main

    code = main(list(args))
    return code, capsys.readouterr().err


def run_cli(*args: str, env: dict[str, str] | None = None, timeout: float = 600,
            **kw: Any) -> subprocess.CompletedProcess:
    """``python -m sil_sumo ARGS`` as a child process (text output captured); ``env`` replaces os.environ."""
    return subprocess.run([sys.executable, "-m", "sil_sumo", *args], capture_output=True, text=True,
                          env=env if env is not None else os.environ.copy(), timeout=timeout, **kw)


def one_line(err: str) -> str:
    """The one ``error: ...`` line of ``err``; fails on a traceback or more than one error line."""
    lines = [x for x in err.strip().splitlines() if x.startswith("error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def store_rows(out: Path) -> list[dict]:
    """The rows of the result store in folder ``out`` (none when it has no episodes.jsonl yet)."""
    p = out / "episodes.jsonl"
    return [json.loads(x) for x in p.read_text().splitlines()] if p.exists() else []


def scenario_variant(path: Path, base: str = "highd_25", **sections: dict[str, Any]) -> Path:
    """Write ``path``: scenario ``base`` with fields changed per section, e.g.
    ``scenario_variant(p, scenario={"name": "x"}, data={"synthetic_duration_s": 60.0})``."""
    from sil_sumo.core.scenario import load_scenario, save_scenario

    s = load_scenario(base)
    for section, changes in sections.items():
        attr = "info" if section == "scenario" else section
        s = dataclasses.replace(s, **{attr: dataclasses.replace(getattr(s, attr), **changes)})
    return save_scenario(s, path)
