"""Faults of the result store and the batch runner: rows know their
inputs, one writer per store, failed rows can be retried and make the exit code non-zero, a
dead worker costs one episode, workers die with their parent, --workers is capped."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from helpers import ROOT, cli_here, one_line, run_cli, store_rows

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.schema import ScenarioMeta
from sil_sumo.experiments import failures
from sil_sumo.experiments.batch import execute, plan
from sil_sumo.experiments.failures import CAUSE_INPUT, CAUSE_WORKER_LOST
from sil_sumo.experiments.inputs import canonical_scenario, run_inputs
from sil_sumo.experiments.pool import cap_workers
from sil_sumo.experiments.store import ResultStore
from sil_sumo.metrics import EpisodeResult


def cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return run_cli(*args, env=env, timeout=300, cwd=ROOT)




rows = store_rows




def ok_episode(spec):
    return EpisodeResult(spec.scenario, spec.direction, spec.mode, spec.policy, spec.seed, spec.episode,
                         distance_m=10.0, time_s=1.0)


def io_failing_episode(spec):
    raise OSError(5, "Input/output error", "tracks.parquet")


def killing_episode(spec):
    """Episode 1 kills its own worker process (as a SIGKILL or the OOM killer would)."""
    if spec.episode == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return ok_episode(spec)


# ------------------------------------------------------------------ point 2: rows know their inputs

def test_one_key_per_scenario(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    names = {canonical_scenario(a, load_scenario(a)) for a in
             ("highd_25", "scenarios/highd_25.toml", str(ROOT / "scenarios" / "highd_25.toml"))}
    assert names == {"highd_25"}
    assert canonical_scenario("highd_7", load_scenario("highd_7")) == "highd_07"


def test_data_source_rules_and_checkpoint_are_inputs(tmp_path: Path) -> None:
    sc = load_scenario("highd_25")
    synth = ScenarioMeta.from_json({"synthetic": True, "sources": [
        {"file": "25_tracks.csv", "sha256": "a", "path": "/x/25_tracks.csv"}]})
    real = ScenarioMeta.from_json({"synthetic": False, "sources": [
        {"file": "25_tracks.csv", "sha256": "b", "path": "/d/25_tracks.csv"}]})
    a, b = run_inputs(sc, synth, "keep", {}), run_inputs(sc, real, "keep", {})
    assert a["data"].startswith("synthetic") and b["data"] == "real: /d" and a["data_sha256"] != b["data_sha256"]
    r1, r2 = tmp_path / "r1.pl", tmp_path / "r2.pl"
    r1.write_text("% a\n")
    r2.write_text("% b\n")
    assert (run_inputs(sc, real, "sil", {"rules": str(r1)})["rules_sha256"]
            != run_inputs(sc, real, "sil", {"rules": str(r2)})["rules_sha256"])
    assert (run_inputs(sc, real, "dnnil", {}, checkpoint=r1)["checkpoint_sha256"]
            != run_inputs(sc, real, "dnnil", {}, checkpoint=r2)["checkpoint_sha256"])


def test_rerun_with_other_inputs_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(failures, "RUNNER", ok_episode)
    synthetic = plan("s", "keep", ["l2r"], "replay", [0], 2, inputs=(("data", "synthetic"),))
    execute(synthetic, ResultStore(tmp_path))
    real = plan("s", "keep", ["l2r"], "replay", [0], 2, inputs=(("data", "real: /d"),))
    with pytest.raises(SilSumoError, match=r"2 stored episode\(s\) were made from other inputs \(differs: data\)"):
        execute(real, ResultStore(tmp_path))
    assert all(r["inputs"]["data"] == "synthetic" for r in rows(tmp_path))
    assert execute(synthetic, ResultStore(tmp_path)) == 0      # same inputs: resumes


def test_cli_rules_change_refused_and_table_label_follows_rows(small_highd: Path, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture) -> None:
    rules = tmp_path / "rules.pl"
    shutil.copy(ROOT / "rules" / "sil_rules.pl", rules)
    out = tmp_path / "run"
    args = ("run", "--scenario", str(small_highd), "--policy", "sil", "--episodes", "1", "--direction", "l2r",
            "--rules", str(rules), "--out", str(out), "--quiet")
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    assert "SYNTHETIC" in r.stdout and rows(out)[0]["inputs"]["data"].startswith("synthetic")
    rules.write_text(rules.read_text() + "\n% retrained\n")
    code, err = cli_here(capsys, *args)        # refused before any episode: in this process
    assert code == 2 and "rules_sha256" in one_line(err)
    assert len(rows(out)) == 1


# ------------------------------------------------------------------ point 3: one writer per store

def test_second_writer_is_refused_and_a_dead_holder_does_not_block(small_highd: Path, tmp_path: Path) -> None:
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from sil_sumo.experiments.store import ResultStore
        s = ResultStore({str(tmp_path)!r}); s.lock(command="the first run")
        print("locked", flush=True); time.sleep(120)
        """)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(SilSumoError, match=rf"in use by pid {holder.pid} on .*the first run"):
            ResultStore(tmp_path).lock()
        r = cli("run", "--scenario", str(small_highd), "--policy", "keep", "--episodes", "1",
                "--direction", "l2r", "--out", str(tmp_path), "--quiet")
        assert r.returncode == 2 and f"in use by pid {holder.pid}" in one_line(r.stderr)
        assert not rows(tmp_path)
    finally:
        holder.kill()
        holder.wait()
    ResultStore(tmp_path).lock()      # the kernel released the dead holder's lock


# ------------------------------------------------------- point 4: failed rows, --retry-failed, exit code

def test_io_failures_are_marked_and_retried(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    specs = plan("s", "keep", ["l2r"], "replay", [0], 3)
    monkeypatch.setattr(failures, "RUNNER", io_failing_episode)
    execute(specs, ResultStore(tmp_path))
    assert [r["extra"]["cause"] for r in rows(tmp_path)] == [CAUSE_INPUT] * 3
    monkeypatch.setattr(failures, "RUNNER", ok_episode)
    store = ResultStore(tmp_path)
    assert execute(specs, store) == 0                 # failed rows are kept ...
    assert store.drop_failed(specs) == 3              # ... until asked to retry them
    assert execute(specs, store) == 3
    assert [r["status"] for r in rows(tmp_path)] == ["ok"] * 3


@pytest.fixture()
def nets_copy(small_highd: Path, tmp_path: Path) -> dict:
    """A private copy of the session's converted scenario (to corrupt), as an environment."""
    src = Path(os.environ["SIL_SUMO_NETS"])
    dst = tmp_path / "nets"
    shutil.copytree(src / "highd_test-synthetic", dst / "highd_test-synthetic")
    return {**os.environ, "SIL_SUMO_NETS": str(dst)}


def test_cli_corrupt_cache_exits_1_then_retry_failed(small_highd: Path, nets_copy: dict, tmp_path: Path) -> None:
    tracks = Path(nets_copy["SIL_SUMO_NETS"]) / "highd_test-synthetic" / "tracks.parquet"
    good = tracks.read_bytes()
    tracks.write_bytes(good[: len(good) // 2])
    out = tmp_path / "run"
    args = ("run", "--scenario", str(small_highd), "--policy", "keep", "--episodes", "2", "--direction", "l2r",
            "--out", str(out), "--quiet")
    r = cli(*args, env=nets_copy)
    assert r.returncode == 1 and "2 of 2 episode(s) failed (2 for reasons outside the policy" in r.stdout, r.stdout
    tracks.write_bytes(good)
    r = cli(*args, env=nets_copy)
    assert r.returncode == 1 and "--retry-failed" in r.stdout         # still failed: kept, not silent
    r = cli(*args, "--retry-failed", env=nets_copy)
    assert r.returncode == 0, r.stdout + r.stderr
    assert [x["status"] for x in rows(out)] == ["ok", "ok"]


def test_cli_failed_replay_check_and_corrupt_meta(small_highd: Path, nets_copy: dict, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    meta_path = Path(nets_copy["SIL_SUMO_NETS"]) / "highd_test-synthetic" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["replay_fidelity"]["passed"] = False
    meta_path.write_text(json.dumps(meta))
    args = ("run", "--scenario", str(small_highd), "--policy", "keep", "--episodes", "1", "--direction", "l2r",
            "--out", str(tmp_path / "run"), "--quiet")
    monkeypatch.setenv("SIL_SUMO_NETS", nets_copy["SIL_SUMO_NETS"])   # refusals: in this process
    code, err = cli_here(capsys, *args)
    assert code == 2 and "replay check FAILED" in one_line(err)
    r = cli(*args, "--accept-failed-replay", env=nets_copy)
    assert r.returncode == 0 and rows(tmp_path / "run")[0]["inputs"]["replay_check"] == "FAILED"
    meta_path.write_text("{not json")
    code, err = cli_here(capsys, *args)
    assert code == 2 and "meta.json: corrupt" in one_line(err)


# ------------------------------------------------------------------ point 5: dead workers, orphans, cap

def test_a_killed_worker_costs_one_episode(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(failures, "RUNNER", killing_episode)   # pickled by reference into the workers
    specs = plan("s", "keep", ["l2r"], "replay", [0], 4)
    store = ResultStore(tmp_path)
    assert execute(specs, store, workers=2) == 4
    got = {r["episode"]: r for r in rows(tmp_path)}
    assert sorted(got) == [0, 1, 2, 3]
    assert got[1]["status"] == "failed" and got[1]["extra"]["cause"] == CAUSE_WORKER_LOST
    assert all(got[e]["status"] == "ok" for e in (0, 2, 3))


def _children(pid: int) -> set[int]:
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(x) for x in (task / "children").read_text().split()}
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killing_the_parent_ends_its_workers(tmp_path: Path, sig: int) -> None:
    (tmp_path / "slow_runner.py").write_text("import time\ndef slow(spec):\n    time.sleep(120)\n")
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys
        sys.path[:0] = [{str(tmp_path)!r}, {str(ROOT)!r}]
        import slow_runner
        from sil_sumo.experiments import batch, failures, store
        failures.RUNNER = slow_runner.slow
        specs = batch.plan("s", "keep", ["l2r"], "replay", [0], 4)
        batch.execute(specs, store.ResultStore({str(tmp_path / 'out')!r}), workers=2)
        """)])
    try:
        deadline = time.time() + 60
        kids: set[int] = set()
        while time.time() < deadline and len(kids) < 3:     # 2 workers + the resource tracker
            time.sleep(0.2)
            kids = _children(parent.pid)
        assert len(kids) >= 2, kids
        time.sleep(1.0)                                     # workers armed their parent-death signal
        parent.send_signal(sig)
        parent.wait(timeout=30)
        deadline = time.time() + 15
        while time.time() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.2)
        assert not [k for k in kids if _alive(k)]
    finally:
        if parent.poll() is None:
            parent.kill()


def test_workers_capped_at_cores_and_memory() -> None:
    n, msg = cap_workers(10_000)
    assert 1 <= n <= (os.cpu_count() or 1) and msg.startswith("--workers 10000 capped at")
    assert cap_workers(1) == (1, "")


# ------------------------------------------------------------------ point 6: bad run arguments

@pytest.mark.parametrize("seed", ["-1", str(2**31), str(2**64)])
def test_cli_bad_seeds_refused(seed: str, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code, err = cli_here(capsys, "run", "--scenario", "highd_25", "--policy", "keep", "--seeds", seed,
                         "--out", str(tmp_path / "o"))
    assert code == 2 and "--seeds" in one_line(err)
    assert not (tmp_path / "o").exists()


def test_cli_start_time_beyond_recording(small_highd: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    text = small_highd.read_text().replace("start_time_min_s = 20.0", "start_time_min_s = 5000.0")
    assert "5000.0" in text
    path = tmp_path / "late.toml"
    path.write_text(text)
    code, err = cli_here(capsys, "run", "--scenario", str(path), "--policy", "keep", "--episodes", "1",
                         "--out", str(tmp_path / "o"))
    assert code == 2 and "start_time_min_s" in one_line(err)


def test_cli_out_on_a_file(small_highd: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    code, err = cli_here(capsys, "run", "--scenario", str(small_highd), "--policy", "keep", "--episodes", "1",
                         "--out", str(f))
    assert code == 2 and "is a file" in one_line(err) and f.read_text() == "x"


def test_a_store_committed_as_gzip_only_opens_with_its_rows(tmp_path: Path) -> None:
    import gzip

    store = ResultStore(tmp_path)
    store.append(EpisodeResult("s", "l2r", "replay", "keep", 0, 0), {"protocol": "strict"})
    data = (tmp_path / "episodes.jsonl").read_bytes()
    (tmp_path / "episodes.jsonl.gz").write_bytes(gzip.compress(data))
    (tmp_path / "episodes.jsonl").unlink()
    store.unlock()
    again = ResultStore(tmp_path)          # opening reads the archive and writes nothing
    assert len(again.rows) == 1 and not (tmp_path / "episodes.jsonl").exists()
    again.lock()                           # the writer unpacks it, under the lock
    assert len(again.rows) == 1 and (tmp_path / "episodes.jsonl").read_bytes() == data


# ------------------------------------------------------------------ the lock comes before any write

def _holder(out: Path, partial: bytes) -> subprocess.Popen:
    """A process holding the store's lock, in the middle of writing ``partial`` (no newline yet)."""
    p = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from sil_sumo.experiments.store import ResultStore
        s = ResultStore({str(out)!r}); s.lock(command="the holder")
        with open(s.path, "ab") as f:
            f.write({partial!r}); f.flush()
        print("locked", flush=True); time.sleep(120)
        """)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_refused_writer_never_cuts_the_holders_row(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    store.append(EpisodeResult("s", "l2r", "replay", "keep", 0, 0), {"protocol": "strict"})
    store.unlock()
    holder = _holder(tmp_path, b'{"scenario": "s", "dire')
    try:
        before = (tmp_path / "episodes.jsonl").read_bytes()
        second = ResultStore(tmp_path)                 # opening changes nothing
        with pytest.raises(SilSumoError, match="in use by pid"):
            second.lock()
        assert (tmp_path / "episodes.jsonl").read_bytes() == before
        assert len(second.rows) == 1
    finally:
        holder.kill()
        holder.wait()
    third = ResultStore(tmp_path)
    third.lock()                                       # now the partial line is dropped, under the lock
    assert (tmp_path / "episodes.jsonl").read_bytes().endswith(b"}\n") and len(third.rows) == 1


def test_report_reads_a_last_row_without_newline_and_never_modifies_the_store(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rows_ = [EpisodeResult("highd_25", "l2r", "replay", "keep", 0, e, distance_m=10.0, time_s=1.0).row()
             for e in range(2)]
    p = tmp_path / "episodes.jsonl"
    p.write_text(json.dumps(rows_[0]) + "\n" + json.dumps(rows_[1]))     # no final newline
    before = p.read_bytes()
    code, err = cli_here(capsys, "report", str(tmp_path), "--no-figures")
    assert code == 0, err
    assert p.read_bytes() == before and "2 rows" in err
    holder = _holder(tmp_path, b"")
    try:
        code, err = cli_here(capsys, "report", str(tmp_path), "--no-figures")
        assert code == 2 and "in use by pid" in one_line(err)
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("line, field", [
    (b'["a list"]', "not a row"),
    (b'{"direction": "l2r", "mode": "replay", "policy": "keep", "seed": 0, "episode": 0, "status": "ok"}',
     "field 'scenario': missing"),
    (b'{"scenario": "s", "direction": "l2r", "mode": "replay", "policy": "keep", "seed": "0", "episode": 0,'
     b' "status": "ok"}', "field 'seed': expected int"),
    (b'{"scenario": "s", "direction": "l2r", "mode": "replay", "policy": "keep", "seed": 0, "episode": 0,'
     b' "status": "done"}', "field 'status': unknown value"),
    (b'{"scenario": "\xff"}', "not UTF-8"),
])
def test_a_hand_edited_store_is_one_line_naming_row_and_field(tmp_path: Path, line: bytes, field: str,
                                                              capsys: pytest.CaptureFixture) -> None:
    good = json.dumps(EpisodeResult("highd_25", "l2r", "replay", "keep", 0, 0).row()).encode()
    (tmp_path / "episodes.jsonl").write_bytes(good + b"\n" + line + b"\n")
    code, err = cli_here(capsys, "report", str(tmp_path), "--no-figures")
    msg = one_line(err)
    assert code == 2 and "episodes.jsonl: line 2" in msg and field in msg, msg
