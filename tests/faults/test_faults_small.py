"""The small refusals: each one line and a non-zero exit."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import ROOT, cli_here, one_line

from sil_sumo.metrics import EpisodeResult


@pytest.mark.parametrize("args, option", [
    (["learn", "--task", "x", "--timeout", "nan"], "--timeout"),
    (["attach", "--sumocfg", "x.sumocfg", "--vehicle", "v", "--until", "nan"], "--until"),
    (["run", "--scenario", "highd_25", "--policy", "keep", "--episodes", "100000000"], "--episodes"),
])
def test_nan_and_huge_options_are_one_line(args: list[str], option: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    t0 = time.perf_counter()
    code, err = cli_here(capsys, *args)
    assert code == 2 and option in one_line(err)
    assert time.perf_counter() - t0 < 5.0


def test_a_full_disk_names_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from sil_sumo.core import safe_io
    from sil_sumo.experiments.store import ResultStore

    def full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    store = ResultStore(tmp_path)
    store.lock()
    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space left on device") as e:
        store.append(EpisodeResult("s", "l2r", "replay", "keep", 0, 0))
    assert e.value.filename == str(tmp_path / "episodes.jsonl")
    with pytest.raises(OSError) as e:
        safe_io.write_text(tmp_path / "table.md", "x")
    assert e.value.filename == str(tmp_path / "table.md") and not list(tmp_path.glob(".table.md.*"))


def test_a_bad_cut_names_its_own_clause(tmp_path: Path) -> None:
    from sil_sumo.logic.rulebase import RuleError, parse_rules

    with pytest.raises(RuleError, match=r"x\.pl:3:1: a cut '!' inside"):
        parse_rules("h :- a, !, b.\nh :- c.\nh :- (d, ! ; e).\n", "x.pl", known=None)


def test_rules_from_stdin_keep_their_name_and_missing_safety_heads_warn(small_highd: Path, tmp_path: Path) -> None:
    paper = (ROOT / "tests" / "data" / "sil_rules_paper.pl").read_bytes()
    r = subprocess.run([sys.executable, "-m", "sil_sumo", "run", "--scenario", str(small_highd), "--policy", "sil",
                        "--episodes", "1", "--direction", "l2r", "--rules", "/dev/stdin", "--out", str(tmp_path / "o"),
                        "--quiet", "--seeds", "0"], input=paper, capture_output=True, timeout=300, cwd=ROOT)
    err = r.stderr.decode()
    assert r.returncode == 0, err
    assert "warning: /dev/stdin has no rule for rlcGap_isFatal" in err and "/dev/null" not in err


def test_ctrl_c_while_starting_is_one_line(tmp_path: Path) -> None:
    p = subprocess.Popen([sys.executable, "-m", "sil_sumo", "run", "--scenario", "highd_25", "--policy", "keep",
                          "--out", str(tmp_path / "o")], cwd=ROOT, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "SIL_SUMO_NETS": str(tmp_path / "nets")},
                         # A job started in the background of a shell inherits SIGINT ignored, and
                         # Python then installs no handler: give the child the default action.
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(0.4)                    # importing the command
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert "Traceback" not in err and p.returncode in (130, -signal.SIGINT), err
