"""Rows stay identical for the same seeds across refactorings.

A fixed set of episodes on the shared small HighD scenario (every traffic mode, both
directions, the ``keep`` and ``sil`` policies, both protocols) is compared field by field with
``tests/data/golden_rows.json``, recorded by the code before the change. When behaviour changes
on purpose (new rules, new thresholds), rerun with ``SIL_SUMO_UPDATE_GOLDEN=1`` and say why in
the commit message.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest
from helpers import DATA

from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import run_episode

pytestmark = pytest.mark.e2e

GOLDEN = DATA / "golden_rows.json"
#: Fields that are not a function of the spec: wall-clock time, and where the scenario lives.
VOLATILE = ("wall_s", "scenario")

CASES = [(mode, direction, policy, protocol, episode)
         for mode in ("replay", "reactive", "hybrid")
         for direction, policy, episode in (("l2r", "keep", 0), ("l2r", "sil", 1), ("r2l", "sil", 2))
         for protocol in ("strict",)] + [
    ("replay", "l2r", "sil", "paper", 3),
    # Episodes in which SIL changes lane (most free-flow episodes on 900 m have none).
    ("reactive", "r2l", "sil", "strict", 14), ("reactive", "r2l", "sil", "strict", 16)]


def _normal(value):
    """JSON-stable values: inf/nan as strings (json has neither), floats exactly."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, dict):
        return {k: _normal(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_normal(v) for v in value]
    return value


def _rows(scenario: Path) -> dict[str, dict]:
    out = {}
    for mode, direction, policy, protocol, episode in CASES:
        spec = EpisodeSpec(str(scenario), direction, mode, policy, 7, episode, protocol=protocol)
        row = run_episode(spec).row()
        for k in VOLATILE:
            row.pop(k, None)
        out["/".join((mode, direction, policy, protocol, str(episode)))] = _normal(row)
    return out


def test_rows_are_identical_to_the_recorded_ones(small_highd: Path) -> None:
    rows = _rows(small_highd)
    if os.environ.get("SIL_SUMO_UPDATE_GOLDEN"):
        GOLDEN.write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n")
    golden = json.loads(GOLDEN.read_text())
    assert sorted(rows) == sorted(golden)
    assert all(r["status"] == "ok" for r in rows.values()), rows
    for key, row in rows.items():
        diff = {k: (golden[key].get(k), v) for k, v in row.items() if golden[key].get(k) != v}
        assert not diff, f"{key}: (recorded, now) {diff}"
