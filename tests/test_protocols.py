"""The paper protocol (the authors' evaluation loop) on a hand-built scene, through libsumo:
its start (frame 1, x = 15 px, lane speeds), blind re-entry and the collision guard (no check
within 200 px of the upstream end); and the start-regime rule."""
from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.core.params import LongitudinalParams, PaperProtocolParams, RegimeParams
from sil_sumo.core.decision import CATCH_UP, LK, Decision, Policy
from sil_sumo.sim import collision
from sil_sumo.episode.entry import start_regime
from sil_sumo.episode.episode import Episode, World
from sil_sumo.sim.replay import ReplaySchedule
from sil_sumo.sim.traffic import TrafficData

pytestmark = pytest.mark.e2e

P = PaperProtocolParams()
#: The hand-built recording: this many frames (at 25 Hz), long enough for the laps driven here.
FRAMES = 2300
VEHICLE_LENGTH_M, VEHICLE_WIDTH_M = 4.5, 1.9


class Cruise(Policy):
    """Lane keeping at constant speed: it never brakes, so it drives into whatever is ahead."""

    name = "cruise"
    lon = LongitudinalParams()     # swapped per lane by the paper protocol (V_d = lane maximum)

    def decide(self, perception, ego):
        return Decision(LK, CATCH_UP, 0.0)


def _scene(world: World, blockers_x_m: list[float], speed_mps: float = 0.0) -> World:
    """A copy of ``world`` whose recording is hand-built: a vehicle in every lane of the L2R
    carriageway at each centre x of ``blockers_x_m`` (x from where the recorded road begins),
    all frames 1 .. FRAMES, moving at ``speed_mps``; the recorded road is x = 0 .. 420 m."""
    road = world.carriageways["l2r"]
    seg = road.segments[0]
    dt = world.step_length_s
    rows = []
    for k, x0 in enumerate(blockers_x_m):
        for lane, y in enumerate(seg.lane_centre_y_m.tolist()):
            vid = f"b{k}_{lane}"
            for f in range(1, FRAMES + 1):
                x = x0 + speed_mps * f * dt
                rows.append((vid, f, seg.edge_id, lane, x + VEHICLE_LENGTH_M / 2, y, 90.0, speed_mps, x, y))
    tracks = pd.DataFrame(rows, columns=["vehicle_id", "frame", "edge_id", "lane_index", "front_x_m",
                                         "front_y_m", "heading_deg", "speed_mps", "x_m", "y_m"])
    sched = ReplaySchedule.from_tracks(tracks, dt)
    vtype = world.traffic_data.schedule.routes[world.traffic_data.schedule.vehicle_ids[0]][1]
    sched.routes = {v: ("route_l2r", vtype, {}) for v in sched.vehicle_ids}
    n = len(sched.vehicle_ids)
    data = TrafficData(schedule=sched, step_length_s=dt, duration_s=sched.last_step * dt,
                       length_m=np.full(n, VEHICLE_LENGTH_M), width_m=np.full(n, VEHICLE_WIDTH_M),
                       index={v: i for i, v in enumerate(sched.vehicle_ids)},
                       window_x_m={"l2r": (0.0, 420.0)}, desired_speed_mps=np.full(n, 30.0))
    w = copy.copy(world)
    w.traffic_data = data
    w.dropped = frozenset()
    w.scenario = replace(world.scenario, episode=replace(world.scenario.episode, time_limit_s=FRAMES * dt - 1.0))
    return w


def _spec(path, episode: int = 0) -> EpisodeSpec:
    return EpisodeSpec(str(path), "l2r", "replay", "cruise", 0, episode, protocol="paper")


def test_paper_start_is_frame_1_at_15_px_at_the_lane_speed(small_highd):
    world = _scene(World.get(str(small_highd)), [300.0])
    n_lanes = world.carriageways["l2r"].segments[0].n_lanes
    seen = {}
    for e in range(8):
        ep = Episode(world, _spec(small_highd, e), Cruise())
        obs = ep.start()
        res = ep.res
        assert res.protocol == "paper" and res.start_time_s == 0.0
        assert ep.conn.simulation.getTime() == pytest.approx(world.step_length_s)   # frame 1
        assert ep.av.x == pytest.approx(0.0 + 15.0 / 3.25)                          # x = 15 px
        want = P.start_speed_px_s[P.lane_speed_index(res.start_lane, n_lanes)] / 3.25
        assert res.start_speed_mps == pytest.approx(want) and obs.ego.speed_mps == pytest.approx(want)
        # V_d is the lane's maximum: 100 / 110 / 120 px/s from the rightmost lane.
        vd = P.lane_max_speed_px_s[P.lane_speed_index(res.start_lane, n_lanes)] / 3.25
        ep.act(Cruise().decide(obs.perception, obs.ego))
        ep.observe()
        assert ep.policy.lon.desired_speed_mps == pytest.approx(vd)
        assert ep.policy.lon.critical_distance_m == pytest.approx(15.0 / 3.25)
        seen[res.start_lane] = res.start_speed_mps
    assert len(seen) >= 2, "the start lane is not drawn at random"
    speeds = [seen[k] for k in sorted(seen)]
    assert speeds == sorted(speeds)          # slower on the right (lane 0), faster on the left


def test_blind_reentry_through_the_unchecked_stretch(small_highd):
    """Stopped vehicles at 30 m in every lane: the AV re-enters blindly at 15 px, in its lane at
    its speed, drives through them on every lap, and none of those overlaps counts."""
    world = _scene(World.get(str(small_highd)), [30.0])
    ep = Episode(world, _spec(small_highd), Cruise())
    xs: list[tuple[float, float, float, int]] = []
    overlaps = [0]

    def on_step(e, conn, traffic, av):
        xs.append((av.x, av.y, av.speed, av.lane))
        nb = traffic.nearby(conn, av.x, av.y, 20.0)
        if len(nb.x) and collision.overlaps((av.x, av.y, 90.0, e.av_params.length_m, e.av_params.width_m),
                                            nb.x, nb.y, nb.heading, nb.length, nb.width).any():
            overlaps[0] += 1

    ep.on_step = on_step
    res = ep.run()
    assert not res.collided and res.end_reason == "track_length"
    assert res.distance_m == pytest.approx(5 * 1335.0 / 3.25)          # 5 laps, ~2,054 m
    assert res.extra["wraps"] >= 4
    assert overlaps[0] > 0, "the AV never drove through the stopped vehicles"
    x = np.array([p[0] for p in xs])
    jumps = np.flatnonzero(np.diff(x) < -100.0)
    assert len(jumps) >= 4
    for j in jumps:
        before, after = xs[j], xs[j + 1]
        assert before[0] - after[0] == pytest.approx(1335.0 / 3.25, abs=2.0)   # one lap back
        assert after[1] == pytest.approx(before[1]) and after[3] == before[3]   # same lane
        assert after[2] == pytest.approx(before[2], abs=1e-6)                 # same speed
        assert after[0] == pytest.approx(15.0 / 3.25, abs=1.5)                # at ~15 px again


def test_collisions_count_only_beyond_200_px(small_highd):
    world = _scene(World.get(str(small_highd)), [30.0, 100.0])
    res = Episode(world, _spec(small_highd), Cruise()).run()
    assert res.collided and res.end_reason == "collision"
    assert res.collision_with.startswith("b1_")           # the one at 100 m, not the one at 30 m
    t = res.extra["collision"]["trace"][-1]
    assert t["x"] > 200.0 / 3.25


def test_start_regime_rule(small_highd):
    base = World.get(str(small_highd))
    road = base.carriageways["l2r"]
    p = RegimeParams()
    fast = _scene(base, [50.0, 150.0, 250.0], speed_mps=30.0).traffic_data
    regime, v, k = start_regime(fast, road, 1, (0.0, 420.0), p=p)
    assert regime == "free" and v == pytest.approx(30.0)
    assert k == pytest.approx(9 / (0.42 * 3))                 # 9 vehicles on 0.42 km x 3 lanes
    slow = _scene(base, [50.0, 150.0, 250.0], speed_mps=10.0).traffic_data
    assert start_regime(slow, road, 1, (0.0, 420.0), p=p)[0] == "congested"   # 36 km/h < 60
    dense = _scene(base, list(np.arange(10.0, 410.0, 10.0)), speed_mps=30.0).traffic_data
    regime, _, k = start_regime(dense, road, 1, (0.0, 420.0), p=p)
    assert k > p.congested_density_veh_km_lane and regime == "congested"
    empty = start_regime(fast, base.carriageways["r2l"], 1, (0.0, 420.0), p=p)
    assert empty[0] == "free" and math.isnan(empty[1])        # nobody on the other carriageway


def test_a_recording_too_short_for_the_start_window_says_so_in_one_line(small_highd):
    from sil_sumo.core.scenario import load_scenario
    from sil_sumo.episode.protocol import start_window_note

    sc = load_scenario(small_highd)                      # earliest start 20 s, time limit 40 s
    assert start_window_note(sc, 150.0) == ""
    note = start_window_note(sc, 50.0)
    assert "\n" not in note and "50 s" in note and "60 s" in note and "data_end" in note
    assert start_window_note(sc, 50.0, "paper") == ""     # the paper protocol starts at frame 1
