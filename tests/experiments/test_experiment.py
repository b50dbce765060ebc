"""The paper's experiment: plan, paper-shaped table, figures, report re-rendering, resume after a
kill, failed-episode footnote, unavailable baselines, Ray rows identical to local (real libsumo)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import ROOT

from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments.batch import execute
from sil_sumo.experiments.paper import Manifest, PaperConfig, check_policies, experiment_plan, run_experiment
from sil_sumo.experiments.report import render_report, render_table_csv, render_table_md
from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import EpisodeResult


def _cfg(small_highd: Path, **kw) -> PaperConfig:
    base = dict(episodes=2, seeds=(0, 1), policies=("sil", "keep"), modes=("replay",), highd=str(small_highd),
                ngsim="", sample_episodes=1, train=False)
    base.update(kw)
    return PaperConfig(**base)


def test_plan_covers_every_cell_once_in_seed_order(small_highd, tmp_path):
    cfg = _cfg(small_highd, episodes=3, policy_episodes=(("keep", 1),), modes=("replay", "reactive"))
    specs = experiment_plan(cfg, tmp_path)
    keys = [s.key() for s in specs]
    assert len(keys) == len(set(keys))
    # 2 modes x 2 seeds x 2 directions x (3 sil + 1 keep)
    assert len(specs) == 2 * 2 * 2 * 4
    assert [s.mode for s in specs[:16]] == ["replay"] * 16
    assert [s.seed for s in specs[:8]] == [0] * 8          # whole seeds first
    explained = [s for s in specs if s.explain]
    assert {(s.seed, s.episode) for s in explained} == {(0, 0)}
    assert all(s.record_dir.endswith("records/highd_test") for s in explained)


def _row(direction: str, policy: str, seed: int, ep: int, **kw) -> dict:
    base = dict(synthetic=True, end_reason="track_length", distance_m=2100.0, time_s=65.0, lane_changes=1)
    r = EpisodeResult("highd_25", direction, "replay", policy, seed, ep, **(base | kw))
    return r.row()


def test_table_is_shaped_like_the_papers_with_ci_paper_figures_and_failed_footnote():
    rows = [_row(d, p, s, e, time_s=60.0 + s) for d in ("l2r", "r2l") for p in ("sil", "dnnil")
            for s in range(3) for e in range(4)]
    rows.append(EpisodeResult("highd_25", "l2r", "replay", "sil", 0, 99, status="failed",
                              error="RuntimeError: boom").row())
    rows.append(_row("l2r", "dnnil", 1, 7, collided=True, at_fault=True, collision_class="into_leader",
                     end_reason="collision"))
    md = render_table_md(rows)
    assert "SYNTHETIC traffic" in md
    header = next(line for line in md.splitlines() if line.startswith("| Metric"))
    assert header.split(" | ")[1:] == ["HighD L2R SIL", "HighD L2R DNNIL", "HighD R2L SIL", "HighD R2L DNNIL |"]
    t_row = next(line for line in md.splitlines() if line.startswith("| T (s)"))
    # seeds 0, 1, 2 -> mean 61, t(2) * sd / sqrt(3) = 4.303 * 1 / 1.732 = 2.48
    assert "61.00 ± 2.48 (paper 64.84)" in t_row
    at_fault = next(line for line in md.splitlines() if line.startswith("| at-fault"))
    assert "0.3 ± 1.4" in at_fault                      # one at-fault collision in 3 seeds (dnnil l2r)
    assert "Failed episodes: 1" in md and "s0/e99" in md and "RuntimeError: boom" in md
    csv = render_table_csv(rows).splitlines()
    assert csv[0].startswith("mode,protocol,dataset,scenario,direction,policy,metric,mean,ci95,paper")
    assert any(line.startswith("replay,strict,highd,highd_25,l2r,sil,SR_c,100.0,") and ",100," in line for line in csv)


def test_unavailable_baseline_is_left_out_with_a_reason(small_highd, tmp_path, monkeypatch):
    monkeypatch.setenv("SIL_SUMO_MODELS", str(tmp_path / "models"))
    ok, missing = check_policies(_cfg(small_highd, policies=("sil", "dnnil", "nosuch")), say=lambda m: None)
    assert ok == ["sil"]
    assert "no dnnil checkpoint" in missing["dnnil"] and "train --policy dnnil" in missing["dnnil"]
    assert "unknown policy" in missing["nosuch"]


@pytest.mark.e2e
def test_experiment_end_to_end_report_rerender_and_failed_footnote(small_highd, tmp_path, monkeypatch):
    monkeypatch.setenv("SIL_SUMO_MODELS", str(tmp_path / "models"))
    out = tmp_path / "exp"
    cfg = _cfg(small_highd, policies=("sil", "keep", "dnnil"), episodes=1)
    summary = run_experiment(cfg, out, say=lambda m: None)
    assert summary["run"] == 8 and "dnnil" in summary["unavailable"]
    rows = ResultStore(out).all_rows()
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    assert len(list((out / "steps").glob("*.parquet"))) == 4      # one sample per cell, condensed
    # A real failure through the real runner (a rule file that does not exist) -> footnote.
    bad = EpisodeSpec(str(small_highd), "l2r", "replay", "sil", 0, 50, policy_options=(("rules", "/nonexistent.pl"),))
    execute([bad], ResultStore(out))
    info = render_report(out)
    md = (out / "table.md").read_text()
    assert "Failed episodes: 1" in md and "s0/e50" in md
    assert "Policy dnnil not run" in md
    figs = {Path(p).name for p in info["figures"]}
    assert {"bars_replay.png", "profiles_replay.png", "rules_replay.png"} <= figs
    assert any(n.startswith("spacetime_") for n in figs)
    for p in info["figures"]:
        assert Path(p).stat().st_size > 10_000 and Path(p).read_bytes()[:4] == b"\x89PNG"
    report = (out / "report.md").read_text()
    assert "figures/bars_replay.png" in report
    # 'report DIR' re-renders the same table from the rows, without running an episode.
    before = (out / "episodes.jsonl").read_bytes()
    (out / "table.md").unlink()
    res = subprocess.run([sys.executable, "-m", "sil_sumo", "report", str(out), "--no-figures"],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (out / "table.md").read_text() == md
    assert (out / "episodes.jsonl").read_bytes() == before
    assert Manifest.read(out).config["highd"] == str(small_highd)


def test_report_of_missing_dir_is_a_one_line_error(tmp_path):
    res = subprocess.run([sys.executable, "-m", "sil_sumo", "report", str(tmp_path / "nothing")],
                         capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert res.returncode == 2
    assert res.stderr.startswith("error: ") and "episodes.jsonl" in res.stderr and len(res.stderr.splitlines()) == 1


@pytest.mark.e2e
def test_killed_experiment_resumes_without_redoing_or_duplicating(small_highd, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "sil_sumo", "experiment", "paper", "--highd", str(small_highd), "--ngsim", "none",
           "--policies", "sil", "keep", "--episodes", "3", "--seeds", "2", "--modes", "replay", "--samples", "0",
           "--out", str(out), "--no-figures", "--quiet", "--no-train"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=dict(os.environ))
    store_file = out / "episodes.jsonl"
    deadline = time.time() + 90
    while time.time() < deadline:
        if store_file.exists() and store_file.read_bytes().count(b"\n") >= 3:
            break
        if proc.poll() is not None:
            pytest.fail(f"experiment ended before the kill: {proc.stderr.read().decode()[-500:]}")
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    before = store_file.read_bytes()
    finished = before[: before.rfind(b"\n") + 1]
    n_before = finished.count(b"\n")
    assert 3 <= n_before < 24
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stderr
    assert f"{n_before} already done" in res.stderr
    after = store_file.read_bytes()
    assert after.startswith(finished)                       # finished rows untouched
    rows = [json.loads(line) for line in after.splitlines()]
    keys = [(r["direction"], r["policy"], r["seed"], r["episode"]) for r in rows]
    assert len(keys) == len(set(keys)) == 2 * 2 * 2 * 3      # complete, no duplicates
    assert "Failed episodes: none." in (out / "table.md").read_text()


@pytest.mark.e2e
def test_ray_backend_gives_rows_identical_to_local(small_highd, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is the optional distributed backend (pip install -e '.[ray]')")
    cfg = _cfg(small_highd, policies=("sil",), seeds=(3,), episodes=1, sample_episodes=0)
    run_experiment(cfg, tmp_path / "local", say=lambda m: None)
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        address = ray.get_runtime_context().gcs_address
        run_experiment(cfg, tmp_path / "ray", backend="ray", workers=2, ray_address=address, say=lambda m: None)
    finally:
        ray.shutdown()

    def norm(out: Path) -> list:
        return sorted(json.dumps({k: v for k, v in r.items() if k != "wall_s"}, sort_keys=True)
                      for r in ResultStore(out).all_rows())

    assert len(norm(tmp_path / "ray")) == 2
    assert norm(tmp_path / "local") == norm(tmp_path / "ray")


def test_bad_policy_episodes_is_a_one_line_error(tmp_path):
    res = subprocess.run([sys.executable, "-m", "sil_sumo", "experiment", "paper", "--policy-episodes", "gail",
                          "--out", str(tmp_path / "x")], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert res.returncode == 2
    assert res.stderr.strip() == "error: --policy-episodes 'gail': expected POLICY=N with N >= 1"
    assert not (tmp_path / "x").exists()                     # nothing half-written


def test_both_protocols_into_one_store_and_one_report(small_highd, tmp_path):
    out = tmp_path / "both"
    cfg = _cfg(small_highd, policies=("keep",), episodes=1, seeds=(0,), protocols=("strict", "paper"),
               sample_episodes=0)
    summary = run_experiment(cfg, out, say=lambda m: None)
    assert summary["run"] == 4                                    # 2 protocols x 2 directions
    rows = ResultStore(out).all_rows()
    assert sorted(r["protocol"] for r in rows) == ["paper", "paper", "strict", "strict"]
    paper = [r for r in rows if r["protocol"] == "paper"]
    assert all(r["start_time_s"] == 0.0 and abs(r["track_length_m"] - 5 * 1335 / 3.25) < 1e-6 for r in paper)
    assert all(r["regime"] in ("free", "congested") for r in rows)
    render_report(out, figures=False)
    md = (out / "table.md").read_text()
    assert "## replay traffic, strict protocol" in md and "## replay traffic, paper protocol" in md
    assert "SR_c,AV" in md and "min TTC" in md
    csv = (out / "table.csv").read_text().splitlines()
    assert any(line.startswith("replay,paper,highd,") for line in csv)


def test_experiment_rows_carry_their_inputs_and_a_mix_is_refused(small_highd, tmp_path):
    """Each cell's rows record data source and rules hash; a store made from other inputs is refused."""
    from sil_sumo.core.errors import SilSumoError
    from sil_sumo.experiments.paper import cell_inputs

    cfg = _cfg(small_highd, episodes=1, seeds=(0,), policies=("sil",))
    inputs = cell_inputs(cfg, {})
    (cell,) = inputs.values()
    assert cell["data"].startswith("synthetic") and len(cell["rules_sha256"]) == 64
    specs = experiment_plan(cfg, tmp_path, inputs=inputs)
    assert all(dict(s.inputs) == cell for s in specs)
    store = ResultStore(tmp_path)
    stale = dict(cell, rules_sha256="0" * 64)       # rows of an earlier rule file
    store.append(EpisodeResult(specs[0].scenario, specs[0].direction, "replay", "sil", 0, 0),
                 {"protocol": "strict", **stale})
    with pytest.raises(SilSumoError, match="rules_sha256"):
        ResultStore(tmp_path).check_inputs(specs)


def test_report_lists_each_at_fault_collision_and_off_road_end():
    from sil_sumo.experiments.report import incident_lines

    trace = [{"explanation": "LLC: front_isBusy (h6)"}]
    rows = [_row("l2r", "sil", 0, e) for e in range(4)]
    rows.append(_row("l2r", "sil", 0, 4, collided=True, at_fault=True, collision_class="cut_in",
                     end_reason="collision", extra={"collision": {"time_s": 12.5, "trace": trace}}))
    rows.append(_row("r2l", "sil", 1, 0, end_reason="off_road"))
    rows.append(_row("l2r", "keep", 0, 0, collided=True, at_fault=False, collision_class="rear_ended",
                     end_reason="collision"))
    text = "\n".join(incident_lines(rows))
    assert "2 in 7 episodes" in text
    assert "| replay | strict | highd_25 | l2r | sil | 5 | cut_in 1 |" in text
    assert "| replay | strict | highd_25 | r2l | sil | 1 | off_road 1 |" in text
    assert "| replay | highd_25 | l2r | s0/e4 | 12.5 | collision | cut_in | LLC: front_isBusy (h6) |" in text
    assert "rear_ended" not in text                      # not at fault: not an incident
    assert incident_lines(rows[:4])[-2] == "None in 4 episodes."
