"""End to end through libsumo: episodes on a converted synthetic HighD scenario."""
from __future__ import annotations

import math

import pytest

from sil_sumo.core.decision import BRAKE, CATCH_UP, LK, Decision, Policy
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import Episode, World, run_episode
from sil_sumo.experiments.batch import execute, plan
from sil_sumo.experiments.store import ResultStore

pytestmark = pytest.mark.e2e


class Scripted(Policy):
    """Lane keeping with a fixed acceleration (to provoke collisions and reactions)."""

    name = "scripted"

    def __init__(self, accel_mps2: float, after_s: float = 0.0) -> None:
        self.accel, self.after = accel_mps2, after_s
        self.t0 = None

    def decide(self, perception, ego):
        self.t0 = ego.time_s if self.t0 is None else self.t0
        a = self.accel if ego.time_s - self.t0 >= self.after else 0.0
        return Decision(LK, BRAKE if a < 0 else CATCH_UP, a)


def spec(path, mode="replay", policy="keep", seed=0, episode=0, direction="l2r"):
    return EpisodeSpec(str(path), direction, mode, policy, seed, episode)


def test_keep_policy_episode_runs_and_is_deterministic(small_highd):
    a = run_episode(spec(small_highd, episode=1))
    b = run_episode(spec(small_highd, episode=1))
    ra, rb = a.row(), b.row()
    ra.pop("wall_s"), rb.pop("wall_s")
    assert ra == rb
    assert a.status == "ok" and a.end_reason in {"track_length", "collision", "time_limit"}
    assert a.distance_m > 100 and a.time_s > 3 and a.synthetic


def test_replay_stays_exact_with_the_av_present(small_highd):
    world = World.get(str(small_highd))
    sched = world.traffic_data.schedule
    errors = []

    def check(ep, conn, traffic, av):
        f = traffic.frame
        r = sched.rows(f)
        ids = set(conn.vehicle.getIDList())
        for i in range(r.start, r.stop):
            vid = sched.row_id[i]
            assert vid in ids, f"{vid} missing at frame {f}"
            x, y = conn.vehicle.getPosition(vid)
            errors.append(math.hypot(x - sched.front_x_m[i], y - sched.front_y_m[i]))
        # The neighbours the AV perceives are where SUMO has them.
        nb = traffic.nearby(conn, av.x, av.y, 60.0)
        for vid, cx in zip(nb.ids, nb.x.tolist()):
            fx, _ = conn.vehicle.getPosition(vid)
            L = conn.vehicle.getLength(vid)
            assert abs(abs(fx - cx) - L / 2) < 0.05

    s = spec(small_highd, episode=2)
    from sil_sumo.policies import make_policy
    Episode(world, s, make_policy("keep", world.scenario), on_step=check).run()
    assert errors and max(errors) < 0.01


def _follower_speed_drop(small_highd, mode):
    """Brake the AV hard; return (handovers, max shortfall of a follower's speed vs its record)."""
    world = World.get(str(small_highd))
    sched = world.traffic_data.schedule
    drops = [0.0]

    def check(ep, conn, traffic, av):
        if ep.policy.t0 is None or traffic.frame * world.step_length_s - ep.policy.t0 < 2.0:
            return
        for vid in conn.vehicle.getIDList():
            if vid == "av":
                continue
            x, y = conn.vehicle.getPosition(vid)
            if abs(y - av.y) > 1.5 or (x - av.x) * ep.road.sign > 0 or abs(x - av.x) > 60:
                continue
            r = sched.rows(traffic.frame)
            idx = [i for i in range(r.start, r.stop) if sched.row_id[i] == vid]
            if idx:
                drops.append(float(sched.speed_mps[idx[0]] - conn.vehicle.getSpeed(vid)))

    best = (0, 0.0)
    for e in range(6):
        ep = Episode(world, spec(small_highd, mode=mode, episode=e), Scripted(-4.0, after_s=1.0), on_step=check)
        res = ep.run()
        best = max(best, (res.handovers, max(drops)))
    return best


@pytest.mark.parametrize("mode, min_handovers, min_drop_mps", [("reactive", 0, 2.0), ("hybrid", 1, 1.0)])
def test_followers_of_a_braking_av_react(small_highd, mode: str, min_handovers: int, min_drop_mps: float):
    """Reactive followers slow down behind a braking AV; hybrid ones are handed over to SUMO first."""
    handovers, drop = _follower_speed_drop(small_highd, mode)
    assert handovers >= min_handovers and drop > min_drop_mps, (mode, handovers, drop)


def test_stopping_in_replay_gets_rear_ended_not_at_fault(small_highd):
    world = World.get(str(small_highd))
    hits = []
    for e in range(6):
        res = Episode(world, spec(small_highd, episode=e), Scripted(-6.0, after_s=0.5)).run()
        if res.collided:
            hits.append(res)
    assert hits, "a stopped AV among non-reactive replay traffic was never hit"
    assert all(not r.at_fault for r in hits)
    assert any(r.collision_class in {"rear_ended"} for r in hits)
    assert all("trace" in r.extra["collision"] for r in hits)


def test_driving_into_the_leader_is_at_fault(small_highd):
    world = World.get(str(small_highd))
    found = None
    for e in range(8):
        res = Episode(world, spec(small_highd, episode=e), Scripted(+3.0)).run()
        if res.collided and res.collision_class == "into_leader":
            found = res
            break
    assert found is not None and found.at_fault


def test_batch_with_a_failing_episode_goes_on_and_resumes(small_highd, tmp_path):
    good = plan(str(small_highd), "keep", ["l2r"], "replay", [0], 2)
    bad = [EpisodeSpec(str(small_highd), "l2r", "replay", "sil", 0, 0,
                       policy_options=(("rules", str(tmp_path / "missing.pl")),))]
    store = ResultStore(tmp_path / "out")
    execute(bad + good, store)
    rows = store.all_rows()
    assert len(rows) == 3
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1 and "missing.pl" in failed[0]["error"]
    assert execute(bad + good, ResultStore(tmp_path / "out")) == 0


def test_two_worker_processes_give_the_same_rows_as_one(small_highd, tmp_path):
    specs = plan(str(small_highd), "keep", ["l2r", "r2l"], "replay", [3], 2)
    one, two = ResultStore(tmp_path / "one"), ResultStore(tmp_path / "two")
    execute(specs, one, workers=1)
    execute(specs, two, workers=2)

    def norm(store):
        return sorted((tuple(sorted((k, str(v)) for k, v in r.items() if k != "wall_s")) for r in store.all_rows()))

    assert len(one.all_rows()) == 4 and all(r["status"] == "ok" for r in two.all_rows())
    assert norm(one) == norm(two)


def test_traci_session_gives_the_same_episode_as_libsumo(small_highd, monkeypatch):
    # --gui runs through traci; with SIL_SUMO_GUI_BINARY=sumo the same path runs headless.
    monkeypatch.setenv("SIL_SUMO_GUI_BINARY", "sumo")
    s = spec(small_highd, episode=4, policy="sil")
    world = World.get(str(small_highd))
    from sil_sumo.policies import make_policy
    via_traci = Episode(world, s, make_policy("sil", world.scenario), gui=True).run()
    world.session.close()
    world.session = None
    via_libsumo = run_episode(s)
    a, b = via_traci.row(), via_libsumo.row()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b and a["steps"] > 10


def test_bench_stage_breakdown_times_every_stage_and_leaves_the_episode_unchanged(small_highd):
    """The breakdown pass times each stage of the real loop and gives the same episode as a plain run."""
    from sil_sumo.core.scenario import load_scenario
    from sil_sumo.experiments.bench import STAGES, stage_breakdown
    from sil_sumo.policies import make_policy

    world = World.get(str(small_highd))
    sc = load_scenario(str(small_highd))
    spec = EpisodeSpec(str(small_highd), "l2r", "replay", "sil", seed=0, episode=0)
    plain = Episode(world, spec, make_policy("sil", sc)).run()
    stages, steps = stage_breakdown(world, spec, make_policy("sil", sc))
    assert steps == plain.steps and set(stages) == set(STAGES)
    for stage in ("sumo_step", "replay_moves", "neighbour_gather", "perception", "decision", "controls", "recording"):
        assert stages[stage] > 0, stage
    again = Episode(world, spec, make_policy("sil", sc)).run()    # the wrappers are gone again
    assert again.row() | {"wall_s": 0} == plain.row() | {"wall_s": 0}
