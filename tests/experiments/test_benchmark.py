"""The benchmark table: intervals (Student t, delta method, Wilson), the marks, the suite's and the
highway episodes' sections, the ALKS table from stored rows, and `experiment benchmark` end to end
(real libsumo) with `report` re-rendering it."""
from __future__ import annotations

import gzip
import json
import math
import shutil
from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.experiments.alks import alks_table, report_from_rows
from sil_sumo.experiments.benchmark import (
    MARK_HIGHER,
    MARK_LOWER,
    Estimate,
    highway_section,
    ratio_estimate,
    share_estimate,
    suite_estimates,
    suite_section,
)
from sil_sumo.metrics import EpisodeResult


def test_share_interval_is_wilson_by_hand() -> None:
    # 0 of 372: p = 0, centre = (z²/2n) / (1 + z²/n), half = z sqrt(z²/4n²) / (1 + z²/n) -> upper = z²/n / (1 + z²/n).
    z, n = 1.959964, 372
    e = share_estimate(0, n)
    assert e.mean == 0.0 and e.bounds is not None
    assert e.bounds[0] == 0.0 and e.bounds[1] == pytest.approx(100 * (z * z / n) / (1 + z * z / n), rel=1e-9)
    e5 = share_estimate(5, 372)
    assert e5.bounds is not None and e5.bounds[0] < 5 / 372 * 100 < e5.bounds[1]


def test_ratio_interval_is_the_delta_method_by_hand() -> None:
    num, den = [1.0, 3.0, 0.0, 4.0], [1000.0, 2000.0, 500.0, 1500.0]
    e = ratio_estimate(num, den, 1000.0)
    r = sum(num) / sum(den)
    z = [(a - r * b) / (sum(den) / 4) for a, b in zip(num, den, strict=True)]
    mz = sum(z) / 4
    sd = math.sqrt(sum((x - mz) ** 2 for x in z) / 3)
    assert e.mean == pytest.approx(r * 1000.0)
    assert e.ci == pytest.approx(3.182 * sd / 2 * 1000.0)     # Student t, 3 degrees of freedom


def test_marks_only_beyond_both_intervals() -> None:
    a, b, c = Estimate(10.0, 1.0, 5), Estimate(7.0, 1.5, 5), Estimate(8.0, 1.5, 5)
    assert a.beyond(b) == 1 and b.beyond(a) == -1
    assert a.beyond(c) == 0                                   # 9 <= 9.5: they overlap
    assert Estimate(math.nan, 0.0, 5).beyond(a) == 0 and Estimate(3.0, 0.1, 1).beyond(a) == 0


def _case(policy: str, fam: str, i: int, collided: bool, dist: float = 500.0, **kw) -> dict:
    r = EpisodeResult(f"critical/{fam}", "l2r", "scripted", policy, 0, i, collided=collided, distance_m=dist,
                      time_s=20.0, mean_speed_mps=dist / 20.0, end_reason="collision" if collided else "time_limit",
                      min_ttc_s=0.0 if collided else 3.0, **kw).row()
    r["extra"] = {"case": {"id": f"{fam}/{i:03d}"}, "progress": 0.9 if policy == "sil" else 0.5}
    return r


def test_suite_section_counts_preventable_cases_by_cc_and_marks_the_gaps() -> None:
    rows = []
    for i in range(40):
        cc_coll = i < 10                                      # cases 0-9: unpreventable
        rows.append(_case("cc", "cut_in_left", i, cc_coll))
        rows.append(_case("sil", "cut_in_left", i, i < 5))     # only unpreventable ones
        rows.append(_case("keep", "cut_in_left", i, i < 25, rss_created=2 if i % 2 else 0))
    est = suite_estimates(rows)
    assert est["sil"]["coll_prev"].mean == 0.0 and est["keep"]["coll_prev"].mean == pytest.approx(15 / 30 * 100)
    assert est["keep"]["coll_prev"].beyond(est["sil"]["coll_prev"]) == 1
    md = "\n".join(suite_section(rows))
    keep_line = next(line for line in md.splitlines() if line.startswith("| keep |"))
    assert "15 / 30" in keep_line and MARK_HIGHER in keep_line
    sil_line = next(line for line in md.splitlines() if line.startswith("| sil |"))
    assert "0 / 30" in sil_line and MARK_HIGHER not in sil_line and MARK_LOWER not in sil_line
    assert "keep > sil" in md


def _ep(policy: str, seed: int, ep: int, dist: float) -> dict:
    r = EpisodeResult("highd_25", "l2r", "reactive", policy, seed, ep, distance_m=dist, time_s=70.0,
                      start_speed_mps=30.0, track_length_m=2100.0, end_reason="track_length", tet_s=0.0,
                      induced_hard_brakes=0, induced_severe_brakes=0).row()
    r["inputs"] = {"desired_speed_kmh": 110.0}
    return r


def test_highway_section_gives_intervals_over_seeds_and_marks() -> None:
    rows = [_ep("sil", s, e, 2000.0 + 10 * s + e) for s in range(5) for e in range(3)]
    rows += [_ep("keep", s, e, 1500.0 + 10 * s + e) for s in range(5) for e in range(3)]
    rows += [_ep("gail", s, e, 1995.0 + 12 * s - e) for s in range(5) for e in range(3)]
    md = "\n".join(highway_section(rows))
    assert "V_d 110 km/h" in md and "Units: the seeds (5)" in md
    line = {p: next(x for x in md.splitlines() if x.startswith(f"| {p} |")) for p in ("keep", "sil", "gail")}
    assert MARK_LOWER in line["keep"] and "±" in line["keep"]
    assert MARK_LOWER not in line["gail"] and MARK_HIGHER not in line["gail"]
    assert "sil > keep" in md and "gail > keep" in md


def test_alks_table_re_renders_from_the_committed_store() -> None:
    store = ROOT / "results" / "suite" / "alks"
    rows = [json.loads(line) for line in gzip.open(store / "episodes.jsonl.gz", "rt")]
    assert alks_table(report_from_rows(rows, store)) == (store / "alks_table.md").read_text()


@pytest.mark.e2e
def test_experiment_benchmark_end_to_end_and_report_rerenders(small_highd: Path, tmp_path: Path) -> None:
    from sil_sumo.experiments.benchmark_run import BenchmarkConfig, render_folder, run_benchmark

    suite = tmp_path / "suite"
    suite.mkdir()
    src = ROOT / "results" / "suite" / "critical_v110" / "episodes.jsonl.gz"
    rows = [json.loads(line) for line in gzip.open(src, "rt")]
    keep = [r for r in rows if r["scenario"] == "critical/cut_in_left"]
    (suite / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in keep))
    cfg = BenchmarkConfig(policies=("keep", "sil"), speeds_kmh=(110.0,), highd=str(small_highd), ngsim="",
                          directions=("l2r",), seeds=2, episodes=1, suite=str(suite))
    out = tmp_path / "bench"
    got = run_benchmark(cfg, out, say=lambda m: None)
    md = got["report"].read_text()
    assert "(a) The critical suite" in md and "72 cases" in md
    assert "V_d 110 km/h: highd_test L2R, reactive traffic" in md
    assert any(line.startswith("| keep |") for line in md.splitlines())
    assert any(line.startswith("| sil |") for line in md.splitlines())
    stored = [json.loads(line) for line in (out / "reactive_v110" / "episodes.jsonl").read_text().splitlines()]
    assert {(r["mode"], r["policy"], r["direction"], r["seed"]) for r in stored} == {
        ("reactive", p, "l2r", s) for p in ("keep", "sil") for s in (0, 1)}
    (out / "benchmark.md").unlink()
    info = render_folder(out)
    assert info["main"].read_text() == md
    # a suite store renders its own report with the benchmark table
    shutil.copy(suite / "episodes.jsonl", tmp_path / "episodes.jsonl")
    info = render_folder(suite, figures=False)
    assert "## Benchmark: the critical suite" in Path(info["main"]).read_text()
