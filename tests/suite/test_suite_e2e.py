"""Two suite cases end to end through libsumo: the CLI, the result store, resume, the report."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from sil_sumo.cli import main

pytestmark = pytest.mark.e2e


def _rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines() if line.strip()]


def test_two_cases_run_store_resume_and_report(tmp_path: Path, nets_dir: Path, capsys) -> None:
    out = tmp_path / "suite"
    # lead_braking/120: 9 m/s2 from 0.8 s at 60 km/h (the CC driver cannot avoid it);
    # gap_acceptance/000: a fast car 10 m behind in the target lane.
    for case in ("lead_braking/120", "gap_acceptance/000"):
        assert main(["suite", "critical", "--policy", "sil", "--case", case, "--out", str(out),
                     "--quiet", "--no-figures"]) == 0
    rows = _rows(out)
    assert {(r["policy"], r["scenario"], r["episode"]) for r in rows} == {
        ("cc", "critical/lead_braking", 120), ("sil", "critical/lead_braking", 120),
        ("cc", "critical/gap_acceptance", 0), ("sil", "critical/gap_acceptance", 0)}
    for r in rows:
        assert r["status"] == "ok" and r["mode"] == "scripted"
        assert r["inputs"]["desired_speed_kmh"] == 110.0 and r["inputs"]["rss"] is True
        assert r["rss_checked_steps"] > 0 and r["extra"]["free_distance_m"] > 0
        assert r["extra"]["case"]["params"]
    cc = {r["scenario"]: r for r in rows if r["policy"] == "cc"}
    assert cc["critical/lead_braking"]["collided"]            # unpreventable by the reference driver
    assert not cc["critical/gap_acceptance"]["collided"]      # preventable (it keeps its lane)
    report = (out / "suite_report.md").read_text()
    assert "collisions in preventable cases" in report and "| sil |" in report
    # Resume: the same command runs nothing again.
    capsys.readouterr()
    assert main(["suite", "critical", "--policy", "sil", "--case", "gap_acceptance/000", "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    assert "sil: 0 cases run now (1 already stored)" in capsys.readouterr().out
    # Another desired speed is another input: refused in the same store.
    assert main(["suite", "critical", "--policy", "sil", "--case", "gap_acceptance/000", "--out", str(out),
                 "--quiet", "--desired-speed-kmh", "130"]) == 2


def test_bad_case_id_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    assert main(["suite", "critical", "--case", "nope/001", "--out", str(tmp_path)]) == 2
    assert "--case nope/001" in capsys.readouterr().err
