"""The real CLI end to end: run, explain, resume after a kill, bad input."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from helpers import run_cli, store_rows

pytestmark = pytest.mark.e2e


cli = run_cli
rows = store_rows


def test_run_prints_the_table_and_explain_reads_it_back(small_highd, tmp_path):
    out = tmp_path / "run"
    r = cli("run", "--scenario", str(small_highd), "--policy", "sil", "--episodes", "2",
            "--direction", "l2r", "--out", str(out), "--explain", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "SR_c (%)" in r.stdout and "SYNTHETIC" in r.stdout and "paper" in r.stdout
    got = rows(out)
    assert len(got) == 2 and all(g["status"] == "ok" for g in got)
    assert (out / "episodes.parquet").exists()
    t = got[0]["start_time_s"] + 1.0
    e = cli("explain", "--run", str(out), "--episode", str(got[0]["episode"]), "--time", str(t))
    assert e.returncode == 0, e.stderr
    assert "decision: " in e.stdout and "front" in e.stdout and "(h" in e.stdout


def test_kill_and_rerun_completes_without_duplicates(small_highd, tmp_path):
    out = tmp_path / "killed"
    args = [sys.executable, "-m", "sil_sumo", "run", "--scenario", str(small_highd), "--policy", "keep",
            "--episodes", "6", "--direction", "both", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy())
    deadline = time.time() + 300
    while time.time() < deadline and len(rows(out)) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = rows(out)
    assert 2 <= len(before) < 12, "the kill came too late to test resuming"
    r = cli(*args[3:])
    assert r.returncode == 0, r.stderr
    after = rows(out)
    keys = [(x["direction"], x["seed"], x["episode"]) for x in after]
    assert len(after) == 12 and len(set(keys)) == 12
    assert after[:len(before)] == before            # finished rows untouched


def test_bad_input_exits_2_with_one_line(tmp_path, small_highd):
    r = cli("run", "--scenario", "no_such_scenario", "--policy", "keep")
    assert r.returncode == 2 and "no such scenario" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('[scenario]\nname = "x"\ndataset = "highd"\n[episode]\ntrack_length_m = "long"\n')
    r = cli("run", "--scenario", str(bad), "--policy", "keep")
    assert r.returncode == 2 and "track_length_m" in r.stderr and "Traceback" not in r.stderr
    r = cli("run", "--scenario", str(small_highd), "--policy", "sil", "--rules", str(tmp_path / "nope.pl"))
    assert r.returncode == 2 and "nope.pl" in r.stderr and "Traceback" not in r.stderr
