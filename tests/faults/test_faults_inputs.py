"""Inputs are frozen for a run: the rules are read once and travel with the episodes, the
scenario folder is pinned (a reconversion is refused while a run uses it, a first conversion
happens once), and an episode whose converted scenario changed fails outside the policy."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import ROOT, run_cli

from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments import failures
from sil_sumo.experiments.failures import CAUSE_INPUT, run_spec


def cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return run_cli(*args, env=env, timeout=300, cwd=ROOT)


def test_the_rules_are_read_once_per_run(small_highd: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture) -> None:
    from sil_sumo.cli import main

    rules = tmp_path / "rules.pl"
    shutil.copy(ROOT / "rules" / "sil_rules.pl", rules)
    sha = hashlib.sha256(rules.read_bytes()).hexdigest()
    real = failures.RUNNER

    def edit_then_run(spec):
        res = real(spec)
        rules.write_text("this is not a rule base.\n")      # edited while the run goes on
        return res

    monkeypatch.setattr(failures, "RUNNER", edit_then_run)
    out = tmp_path / "run"
    code = main(["run", "--scenario", str(small_highd), "--policy", "sil", "--episodes", "2", "--direction",
                 "l2r", "--rules", str(rules), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    rows = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert code == 0, err
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert {r["inputs"]["rules_sha256"] for r in rows} == {sha}


def test_an_episode_on_a_changed_scenario_fails_outside_the_policy(small_highd: Path) -> None:
    spec = EpisodeSpec(str(small_highd), "l2r", "replay", "keep", 0, 0, inputs=(("data_sha256", "0" * 64),))
    res = run_spec(spec)
    assert res.status == "failed" and res.extra["cause"] == CAUSE_INPUT
    assert "changed since this run started" in res.error


def _synthetic_source(nets: Path) -> Path:
    return next(p.parent for p in (nets / "_synthetic").glob("*/25_tracks.csv"))


def test_reconversion_is_refused_while_a_run_uses_the_scenario(small_highd: Path, tmp_path: Path) -> None:
    src_nets = Path(os.environ["SIL_SUMO_NETS"])
    nets = tmp_path / "nets"
    shutil.copytree(src_nets / "highd_test-synthetic", nets / "highd_test-synthetic")
    env = {**os.environ, "SIL_SUMO_NETS": str(nets), "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import time
        from sil_sumo.cache import ensure_converted
        from sil_sumo.core.scenario import load_scenario
        ensure_converted(load_scenario({str(small_highd)!r}), None, quiet=True)
        print("pinned", flush=True); time.sleep(120)
        """)], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert holder.stdout.readline().strip() == "pinned"
        before = (nets / "highd_test-synthetic" / "meta.json").stat().st_ino
        r = cli("convert", "highd", "--data-dir", str(_synthetic_source(src_nets)), "--recording", "25",
                "--out", str(nets / "highd_test-synthetic"), "--no-check", env=env)
        assert r.returncode == 2 and "in use by a running command" in r.stderr, r.stderr
        assert (nets / "highd_test-synthetic" / "meta.json").stat().st_ino == before
    finally:
        holder.kill()
        holder.wait()


def test_two_first_conversions_convert_once(tmp_path: Path) -> None:
    text = (ROOT / "scenarios" / "highd_25.toml").read_text()
    text = text.replace('name = "highd_25"', 'name = "highd_twice"')
    text = text.replace("synthetic_duration_s = 1020.0", "synthetic_duration_s = 60.0")
    text = text.replace("start_time_min_s = 20.0", "start_time_min_s = 5.0")
    scen = tmp_path / "highd_twice.toml"
    scen.write_text(text)
    env = {**os.environ, "SIL_SUMO_NETS": str(tmp_path / "nets"), "PYTHONPATH": str(ROOT)}
    code = textwrap.dedent(f"""
        from sil_sumo.cache import ensure_converted
        from sil_sumo.cli import install_log_handler
        from sil_sumo.core.scenario import load_scenario
        install_log_handler(0)   # the conversion steps on stderr, as the CLI shows them
        print(ensure_converted(load_scenario({str(scen)!r}), None).root)
        """)
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    said = "".join(err for _, err in outs)
    assert said.count("converting HighD recording") == 1, said
    assert len({o.strip() for o, _ in outs}) == 1
