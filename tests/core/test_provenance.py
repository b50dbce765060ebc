"""Code provenance in every row, and ``verify``."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import run_cli

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.provenance import UNKNOWN, code_hash, code_provenance, compared, describe_code
from sil_sumo.core.spec import EpisodeSpec, spec_inputs
from sil_sumo.experiments.report import code_lines
from sil_sumo.experiments.store import ResultStore
from sil_sumo.experiments.verify import sample_rows
from sil_sumo.metrics import EpisodeResult


def test_code_hash_follows_the_sources(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    (pkg / "notes.txt").write_text("not code")
    h0 = code_hash({"pkg": pkg})
    (pkg / "notes.txt").write_text("still not code")
    assert code_hash({"pkg": pkg}) == h0
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    assert code_hash({"pkg": pkg}) != h0


def test_installed_code_is_hashed_once_with_its_git_state() -> None:
    p = code_provenance()
    assert p is code_provenance()           # once per process
    assert len(p["code_sha256"]) == 64 and p["package_version"]
    if "git_commit" in p:                    # a checkout (the test suite runs from one)
        assert len(p["git_commit"]) == 40 and isinstance(p["git_dirty"], bool)
    assert "git_commit" not in compared(p) and "code_sha256" in compared(p)


def _row(store: ResultStore, spec: EpisodeSpec, inputs: dict) -> None:
    res = EpisodeResult(scenario=spec.scenario, direction=spec.direction, mode=spec.mode, policy=spec.policy,
                        seed=spec.seed, episode=spec.episode, protocol=spec.protocol, status="ok")
    store.append(res, inputs)


def test_a_store_made_by_other_code_is_refused_in_one_line(tmp_path: Path) -> None:
    mine = code_provenance()
    spec = EpisodeSpec("highd_25", "l2r", "replay", "keep", 0, 0, inputs=tuple(sorted(mine.items())))
    store = ResultStore(tmp_path / "s")
    _row(store, spec, {**spec_inputs(spec), "code_sha256": "0" * 64})
    with pytest.raises(SilSumoError) as err:
        store.check_inputs([spec])
    msg = str(err.value)
    assert "\n" not in msg and "code_sha256" in msg and "verify" in msg
    # Another commit of the same sources is the same code: not refused.
    other = ResultStore(tmp_path / "t")
    _row(other, spec, {**spec_inputs(spec), "git_commit": "f" * 40, "git_dirty": True})
    other.check_inputs([spec])


def test_report_says_which_code_made_each_cell(tmp_path: Path) -> None:
    mine = code_provenance()
    base = {"mode": "replay", "protocol": "strict", "scenario": "highd_25", "policy": "sil", "status": "ok"}
    rows = [dict(base, direction="l2r", inputs={"protocol": "strict"}),
            dict(base, direction="r2l", inputs={"protocol": "strict", **mine})]
    lines, warn = code_lines(rows)
    text = "\n".join(lines)
    assert UNKNOWN in text and describe_code(mine) in text
    assert len(warn) == 1 and "l2r" in warn[0] and UNKNOWN in warn[0]


def test_sample_is_spread_over_the_cells() -> None:
    rows = [{"mode": "replay", "protocol": "strict", "scenario": s, "direction": "l2r", "policy": "sil",
             "seed": e // 10, "episode": e, "status": "ok"} for s in ("a", "b", "c") for e in range(30)]
    got = sample_rows(rows, 7)
    per = {s: sum(r["scenario"] == s for r in got) for s in "abc"}
    assert per == {"a": 3, "b": 2, "c": 2}
    a = sorted(r["episode"] for r in got if r["scenario"] == "a")
    assert a[0] < 10 and a[-1] >= 20      # spread over the cell, not its first keys


@pytest.mark.e2e
def test_verify_finds_identical_and_tampered_rows(small_highd: Path, tmp_path: Path) -> None:
    out = tmp_path / "store"
    env = os.environ.copy()
    run = [sys.executable, "-m", "sil_sumo", "run", "--scenario", str(small_highd), "--policy", "keep",
           "--episodes", "2", "--direction", "l2r", "--out", str(out), "--quiet"]
    assert subprocess.run(run, capture_output=True, text=True, env=env, timeout=600).returncode == 0
    rows = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert all(r["inputs"]["code_sha256"] == code_provenance()["code_sha256"] for r in rows)
    verify = [sys.executable, "-m", "sil_sumo", "verify", str(out), "--sample", "2", "--quiet"]
    ok = subprocess.run(verify, capture_output=True, text=True, env=env, timeout=600)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "2 of 2 rerun rows identical" in ok.stdout
    write = subprocess.run(verify + ["--write"], capture_output=True, text=True, env=env, timeout=600)
    assert write.returncode == 0 and "2 of 2 rerun rows identical" in (out / "verify.md").read_text()
    rep = subprocess.run([sys.executable, "-m", "sil_sumo", "report", str(out), "--no-figures"],
                         capture_output=True, text=True, env=env, timeout=600)
    assert rep.returncode == 0, rep.stderr
    assert "verify.md" in (out / "report.md").read_text() and "Code that made the rows" in rep.stderr
    rows[1]["distance_m"] += 1.0
    (out / "episodes.jsonl").write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
    bad = subprocess.run(verify, capture_output=True, text=True, env=env, timeout=600)
    assert bad.returncode == 1
    assert "distance_m" in bad.stdout and "DIFFERENT" in bad.stdout and "1 of 2 rerun rows identical" in bad.stdout


def test_a_field_the_stored_row_lacks_is_not_a_difference() -> None:
    """A metric added to the rows after a store was made is listed, not compared; a stored null is compared."""
    from sil_sumo.experiments.verify import _diff_fields

    got = _diff_fields({"distance_m": 1.0, "tet_s": None, "extra": {}}, {"distance_m": 1.0, "tet_s": 0.0,
                                                                       "tit_s2": 0.0, "extra": {}}, "")
    assert got == {"distance_m": True, "tet_s": False, "tit_s2": None}


def test_verify_reruns_rows_of_another_rule_base_only_with_that_file(small_highd: Path, tmp_path: Path) -> None:
    """Rows made with rule file A: verify skips them while another rule base is installed, and
    reruns them identically with ``--rules A`` (a file of another hash is not used)."""
    from sil_sumo.policies.sil import DEFAULT_RULES

    rules_a = tmp_path / "rules_a.pl"
    rules_a.write_text(Path(DEFAULT_RULES).read_text() + "\n% the rule base these rows were made with\n")
    out = tmp_path / "store"
    run = run_cli("run", "--scenario", str(small_highd), "--policy", "sil", "--rules", str(rules_a),
                  "--episodes", "2", "--direction", "l2r", "--out", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    rows = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    for r in rows:   # as if made by the default rules of that time: no rules option in the row
        r["inputs"].pop("policy_options", None)
    (out / "episodes.jsonl").write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
    skipped = run_cli("verify", str(out), "--sample", "2", "--quiet")
    assert skipped.returncode == 1 and "rules file differs" in skipped.stdout, skipped.stdout
    ok = run_cli("verify", str(out), "--sample", "2", "--quiet", "--rules", str(rules_a))
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "2 of 2 rerun rows identical" in ok.stdout and "used for 2 rows" in ok.stdout
    other = tmp_path / "other.pl"
    other.write_text(rules_a.read_text() + "% another file\n")
    assert "rules file differs" in run_cli("verify", str(out), "--sample", "2", "--quiet", "--rules", str(other)).stdout


@pytest.mark.e2e
def test_paper_r2l_sign_is_an_input_of_the_rows(small_highd: Path, tmp_path: Path) -> None:
    """--paper-r2l-sign as-coded is recorded in the rows; a rerun with the other sign into the
    same store is refused in one line (the key is the same, the rows would not be)."""
    out = tmp_path / "signs"
    env = os.environ.copy()
    base = [sys.executable, "-m", "sil_sumo", "run", "--scenario", str(small_highd), "--policy", "authors",
            "--protocol", "paper", "--episodes", "1", "--direction", "r2l", "--out", str(out), "--quiet"]
    first = subprocess.run(base + ["--paper-r2l-sign", "as-coded"], capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == 0, first.stderr
    row = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    assert row["inputs"]["paper_r2l_sign"] == "as-coded" and row["policy"] == "authors"
    again = subprocess.run(base + ["--paper-r2l-sign", "fixed"], capture_output=True, text=True, env=env, timeout=600)
    assert again.returncode == 2
    err = again.stderr.strip().splitlines()[-1]
    assert "paper_r2l_sign" in err and "other inputs" in err
