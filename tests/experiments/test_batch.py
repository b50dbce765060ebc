"""Batch runner: resumable results, no duplicates, failure isolation (unit level, no SUMO)."""
import json

import pytest

from sil_sumo.experiments import failures
from sil_sumo.experiments.batch import execute, plan
from sil_sumo.experiments.store import EPISODES_FILE, ResultStore
from sil_sumo.metrics import EpisodeResult


def fake_episode(spec):
    if spec.episode == 2:
        raise RuntimeError("libsumo said no")
    return EpisodeResult(spec.scenario, spec.direction, spec.mode, spec.policy, spec.seed, spec.episode,
                         distance_m=100.0 * spec.episode, time_s=10.0)


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(failures, "RUNNER", fake_episode)


def test_plan_is_deterministic_and_complete():
    specs = plan("highd_25", "keep", ["l2r", "r2l"], "replay", [0, 1], 3)
    assert len(specs) == 12 and len({s.key() for s in specs}) == 12
    assert specs == plan("highd_25", "keep", ["l2r", "r2l"], "replay", [0, 1], 3)


def test_failure_is_recorded_and_batch_goes_on(tmp_path, fake):
    store = ResultStore(tmp_path)
    specs = plan("s", "keep", ["l2r"], "replay", [0], 4)
    assert execute(specs, store) == 4
    rows = {r["episode"]: r for r in store.all_rows()}
    assert len(rows) == 4
    assert rows[2]["status"] == "failed" and "libsumo said no" in rows[2]["error"]
    assert rows[3]["status"] == "ok" and rows[3]["distance_m"] == 300.0


def test_resume_skips_finished_and_never_duplicates(tmp_path, fake):
    specs = plan("s", "keep", ["l2r"], "replay", [0], 5)
    execute(specs[:3], ResultStore(tmp_path))
    # A kill mid-write leaves a partial last line: it is dropped, finished rows are kept.
    path = tmp_path / EPISODES_FILE
    with open(path, "a") as f:
        f.write('{"scenario": "s", "direc')
    store = ResultStore(tmp_path)
    assert len(store.all_rows()) == 3
    assert execute(specs, store) == 2          # only the two missing episodes run
    assert execute(specs, store) == 0
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert len(lines) == 5 and len({(r["seed"], r["episode"]) for r in lines}) == 5


def test_workers_give_the_same_rows(tmp_path, monkeypatch):
    # Real worker processes (spawn) cannot see a monkeypatch; they run the failing path of a
    # scenario that does not exist, which must come back as failed rows, one per episode.
    specs = plan("no_such_scenario", "keep", ["l2r"], "replay", [0], 3)
    store = ResultStore(tmp_path)
    execute(specs, store, workers=2)
    rows = store.all_rows()
    assert len(rows) == 3 and all(r["status"] == "failed" for r in rows)
    assert all("no such scenario" in r["error"] for r in rows)
