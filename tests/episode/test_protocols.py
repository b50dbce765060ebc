"""The paper protocol (the authors' evaluation loop) on a hand-built scene, through libsumo:
its start (frame 1 for the first episode, 2 later, x = 15 px, lane speeds), blind re-entry and
the collision guard (no check within 200 px of the upstream end); each point of docs/protocols.md (their
lateral PI, the lock-out, sight, laps, the collision test, the R2L sign); the start-regime rule."""
from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from sil_sumo.core.decision import CATCH_UP, LK, Decision, Policy
from sil_sumo.core.params import LongitudinalParams, PaperProtocolParams, RegimeParams
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.entry import start_regime
from sil_sumo.episode.episode import Episode, World
from sil_sumo.sim import collision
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


#: The hand-built recorded road: x = 0 .. 420 m (L2R), 420 .. 0 m (R2L).
ROAD_M = 420.0


def _scene(world: World, blockers_x_m: list[float], speed_mps: float = 0.0, direction: str = "l2r",
           length_m: float = VEHICLE_LENGTH_M, lanes: tuple[int, ...] | None = None,
           others: tuple[tuple[float, int, float], ...] = ()) -> World:
    """A copy of ``world`` whose recording is hand-built: a vehicle in every lane (or ``lanes``)
    of the ``direction`` carriageway at each centre x of ``blockers_x_m`` (distance from where
    the recorded road begins, in the driving direction), all frames 1 .. FRAMES, moving at
    ``speed_mps``, ``length_m`` long; ``others``: more vehicles (x, lane, speed) of standard
    length. The recorded road is ROAD_M long."""
    road = world.carriageways[direction]
    seg = road.segments[0]
    sign = road.sign
    start = 0.0 if sign > 0 else ROAD_M
    heading = 90.0 if sign > 0 else 270.0
    dt = world.step_length_s
    rows = []
    cars = [(f"b{k}_{lane}", x0, lane, speed_mps, length_m) for k, x0 in enumerate(blockers_x_m)
            for lane in (range(seg.n_lanes) if lanes is None else lanes)]
    cars += [(f"o{k}", x0, lane, v, VEHICLE_LENGTH_M) for k, (x0, lane, v) in enumerate(others)]
    lengths = []
    for vid, x0, lane, v, length in cars:
        y = float(seg.lane_centre_y_m[lane])
        lengths.append(length)
        for f in range(1, FRAMES + 1):
            x = start + sign * (x0 + v * f * dt)
            rows.append((vid, f, seg.edge_id, lane, x + sign * length / 2, y, heading, v, x, y))
    tracks = pd.DataFrame(rows, columns=["vehicle_id", "frame", "edge_id", "lane_index", "front_x_m",
                                         "front_y_m", "heading_deg", "speed_mps", "x_m", "y_m"])
    sched = ReplaySchedule.from_tracks(tracks, dt)
    vtype = world.traffic_data.schedule.routes[world.traffic_data.schedule.vehicle_ids[0]][1]
    sched.routes = {v: (f"route_{direction}", vtype, {}) for v in sched.vehicle_ids}
    n = len(sched.vehicle_ids)
    by_id = {c[0]: c[4] for c in cars}
    data = TrafficData(schedule=sched, step_length_s=dt, duration_s=sched.last_step * dt,
                       length_m=np.array([by_id[v] for v in sched.vehicle_ids]), width_m=np.full(n, VEHICLE_WIDTH_M),
                       index={v: i for i, v in enumerate(sched.vehicle_ids)},
                       window_x_m={direction: (start, ROAD_M - start)}, desired_speed_mps=np.full(n, 30.0))
    w = copy.copy(world)
    w.traffic_data = data
    w.dropped = frozenset()
    w.scenario = replace(world.scenario, episode=replace(world.scenario.episode, time_limit_s=FRAMES * dt - 1.0))
    return w


def _spec(path, episode: int = 0, direction: str = "l2r", protocol: str = "paper", **kw) -> EpisodeSpec:
    return EpisodeSpec(str(path), direction, "replay", "cruise", 0, episode, protocol=protocol, **kw)


def test_paper_start_is_frame_1_at_15_px_at_the_lane_speed(small_highd):
    world = _scene(World.get(str(small_highd)), [300.0])
    n_lanes = world.carriageways["l2r"].segments[0].n_lanes
    seen = {}
    for e in range(8):
        ep = Episode(world, _spec(small_highd, e), Cruise())
        obs = ep.start()
        res = ep.started
        # Point 5: the first episode starts at frame 1, every later one at frame 2.
        frame = 1 if e == 0 else 2
        assert frame == P.start_frame_of(e)
        assert ep.protocol == "paper" and res.start_time_s == pytest.approx((frame - 1) * world.step_length_s)
        assert ep.conn.simulation.getTime() == pytest.approx(frame * world.step_length_s)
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


# --- the authors' loop point by point ----------------------------------------------

class Changer(Policy):
    """Lane keeping at constant speed, asking a lane change (LLC from the rightmost lane, RLC
    from any other) at the given steps (``ask``: step -> bool) of the episode."""

    name = "changer"
    lon = LongitudinalParams()

    def __init__(self, ask) -> None:
        self.ask = ask
        self.k = 0

    def decide(self, perception, ego):
        self.k += 1
        if not self.ask(self.k):
            return Decision(LK, CATCH_UP, 0.0)
        return Decision("LLC" if ego.lane_index == 0 else "RLC", CATCH_UP, 0.0)


def _drive(ep: Episode, steps: int) -> list[dict]:
    """Run ``steps`` steps of ``ep`` by hand; per step the AV's state after it."""
    out = []
    obs = ep.start()
    for _ in range(steps):
        if obs is None:
            break
        ep.act(ep.policy.decide(obs.perception, obs.ego))
        av = ep.av
        out.append({"y": av.y, "v_lat": av.v_lat, "lane": av.lane, "changing": av.changing,
                    "lat_i": ep.lat.integral, "lon_i": ep.lon.integral, "x": av.x})
        obs = ep.observe()
    return out


def _first_lane_line_crossing_s(trace: list[dict], lane0: int, dt: float) -> float:
    return next(i for i, s in enumerate(trace) if s["lane"] != lane0) * dt + dt


def test_point1_paper_lateral_pi_is_unbounded(small_highd):
    """Their PI (4, 2) with no bounds: about kp x lane width at the first step, across the line
    in about 0.2 s; ours (strict) keeps 1.5 m/s and takes more than 1 s."""
    world = _scene(World.get(str(small_highd)), [400.0], speed_mps=30.0)
    dt = world.step_length_s
    lane_w = float(np.diff(world.carriageways["l2r"].segments[0].lane_centre_y_m).mean())
    got = {}
    for protocol in ("paper", "strict"):
        ep = Episode(world, _spec(small_highd, 0, protocol=protocol), Changer(lambda k: k == 1))
        trace = _drive(ep, 120)
        lane0 = ep.started.start_lane
        got[protocol] = (max(abs(s["v_lat"]) for s in trace), _first_lane_line_crossing_s(trace, lane0, dt))
    peak, cross = got["paper"]
    assert peak == pytest.approx(abs(lane_w) * (P.lateral_kp + P.lateral_ki * dt), rel=0.02)
    assert peak > 10.0 and cross < 0.3
    assert got["strict"][0] <= 1.5 + 1e-9 and got["strict"][1] > 1.0


def test_point2_lane_keeping_lock_out_after_a_change(small_highd):
    """A policy asking a change every step: under paper the next change begins only when at most
    5 of the last 199 steps had a change in progress (~7.8 s); under strict after the 2 s cooldown."""
    world = _scene(World.get(str(small_highd)), [400.0], speed_mps=30.0)
    dt = world.step_length_s
    gaps = {}
    for protocol in ("paper", "strict"):
        ep = Episode(world, _spec(small_highd, 0, protocol=protocol), Changer(lambda k: True))
        trace = _drive(ep, 400)
        ch = [False] + [s["changing"] for s in trace]          # step i + 1 of the trace is ch[i + 1]
        starts = [i for i in range(1, len(ch)) if ch[i] and not ch[i - 1]]
        end1 = next(i for i in range(starts[0], len(ch)) if not ch[i])
        gaps[protocol] = (starts[1] - end1, end1 - starts[0])
    wait, n_change = gaps["paper"]
    assert n_change > P.lockout_max_non_lk_steps
    # The lock ends when the change's first (n - 5) steps have left the 199-step window.
    assert wait == P.lockout_window_steps - P.lockout_max_non_lk_steps + 1
    assert wait * dt == pytest.approx(7.8, abs=0.1)
    assert gaps["strict"][0] * dt == pytest.approx(2.0, abs=0.1)


def test_point3_sight_is_the_top_left_corner_within_70_px(small_highd):
    """A stopped leader 21 m ahead (centres) of the AV at its entry is seen in L2R (its top-left
    corner is its rear: 61 px) but not in R2L (the corner is its front: 76 px)."""
    base = World.get(str(small_highd))
    lane = 1
    seen = {}
    for direction in ("l2r", "r2l"):
        w = _scene(base, [P.entry_m + 21.0], direction=direction, lanes=(lane,))
        for e in range(40):          # an episode whose drawn start lane is the leader's
            ep = Episode(w, _spec(small_highd, e, direction=direction), Cruise())
            obs = ep.start()
            if ep.av.lane == lane:
                break
        assert ep.av.lane == lane
        seen[direction] = obs.perception["front_isBusy"]
    assert seen == {"l2r": True, "r2l": False}


def test_point3_gap_rules_see_only_what_is_in_sight(small_highd):
    from sil_sumo.core.perception import Ego, Neighbours, perceive
    from sil_sumo.core.scenario import load_scenario
    from sil_sumo.episode.protocol import protocol_scenario, seen
    from sil_sumo.sim.traffic import VehiclesAround

    sc = load_scenario(small_highd)
    road = World.get(str(small_highd)).carriageways["l2r"]
    seg = road.segments[0]
    av_x, av_y = 100.0, float(seg.lane_centre_y_m[1])
    # A car 30 m behind in the left lane, 10 m/s faster; one within sight on the other carriageway.
    ys = np.array([float(seg.lane_centre_y_m[2]), float(seg.lane_centre_y_m[1]) + 12.0])
    nb = VehiclesAround(("fast", "other_side"), np.array([av_x - 30.0, av_x + 5.0]), ys, np.full(2, 90.0),
                np.array([40.0, 30.0]), np.zeros(2), np.full(2, 4.5), np.full(2, 1.9), np.ones(2, bool))
    mask = seen(P, av_x, av_y, nb, seg)
    assert not mask.any()       # 30 m behind: 98 px; the other carriageway: not own lanes
    ego = Ego(30.0, P.av_length_m, P.av_width_m, True, True)
    strict = perceive(ego, Neighbours(nb.x[:1] - av_x, nb.y[:1] - av_y, np.array([1]), nb.speed[:1],
                                      nb.length[:1], nb.width[:1]), sc.perception)
    assert not strict["backLeftGap_isSafe"]
    paper = protocol_scenario(sc, "paper").perception
    seen_only = perceive(ego, Neighbours.empty(), paper)
    assert seen_only["backLeftGap_isSafe"]
    # The same car 15 m behind is in sight (corner 17.25 m = 56 px lateral 4.9 px... < 70 px).
    near = VehiclesAround(("fast",), np.array([av_x - 15.0]), ys[:1], np.full(1, 90.0), np.array([40.0]),
                  np.zeros(1), np.full(1, 4.5), np.full(1, 1.9), np.ones(1, bool))
    assert seen(P, av_x, av_y, near, seg).all()


def test_point4_laps_reset_both_integrators_and_log_the_authors_distance(small_highd):
    """At each lap both integrators restart (ours kept them); the row logs the authors' distance,
    laps x 1366 px + x, beside the driven one (about 2 % more)."""
    world = _scene(World.get(str(small_highd)), [30.0])
    ep = Episode(world, _spec(small_highd), Changer(lambda k: k == 1))   # a change: a lateral integral
    at_wrap = []
    orig = ep.entry.wrap

    def wrap(av, conn, traffic):
        before = (ep.lon.integral, ep.lat.integral)
        what = orig(av, conn, traffic)
        if what:
            at_wrap.append((before, what))
        return what

    ep.entry.wrap = wrap
    resets = []

    def counting(name, reset):
        def call():
            resets.append(name)
            reset()
        return call

    ep.lon.reset_integral = counting("lon", ep.lon.reset_integral)
    ep.lat.reset_integral = counting("lat", ep.lat.reset_integral)
    res = ep.run()
    assert res.end_reason == "track_length" and res.extra["wraps"] == len(at_wrap) == 5
    assert any(abs(b[0]) > 0 or abs(b[1]) > 0 for b, _ in at_wrap)       # something to reset
    assert resets == ["lon", "lat"] * 5
    x_px = (ep.av.x - ep.window[0]) * P.px_per_m_x
    assert res.extra["logged_distance_m"] == pytest.approx((5 * P.frame_width_px + x_px) / P.px_per_m_x)
    assert res.extra["logged_distance_m"] / res.distance_m == pytest.approx(P.frame_width_px / P.lap_px, rel=0.01)


def test_point6_collision_is_rectangle_overlap_with_seen_vehicles_only(small_highd):
    """R2L, a stopped 30 m truck ahead: its top-left corner is its front, so the AV drives into
    its rear unseen, and the overlap counts only once the corner comes within 70 px of the AV's
    centre; under strict the first contact counts."""
    base = World.get(str(small_highd))
    centre, length = 120.0, 30.0
    truck = _scene(base, [centre], direction="r2l", length_m=length)
    hit_at = {}
    for protocol in ("paper", "strict"):
        res = Episode(truck, _spec(small_highd, 0, direction="r2l", protocol=protocol), Cruise()).run()
        assert res.collided and res.collision_with.startswith("b0_")
        hit_at[protocol] = ROAD_M - res.extra["collision"]["trace"][-1]["x"]    # from the upstream end
    sight_m = math.sqrt(P.neighbour_range_px ** 2 - (VEHICLE_WIDTH_M / 2 * P.px_per_m_y) ** 2) / P.px_per_m_x
    step_m = 31.0 * base.step_length_s         # at most one step's travel (<= 120 px/s lane speeds)
    assert hit_at["paper"] == pytest.approx(centre + length / 2 - sight_m, abs=step_m)
    assert hit_at["strict"] < centre - length / 2 - 4.5 / 2 + step_m + 1.0   # first contact (strict AV box)


def test_point7_r2l_sign_as_coded_leaves_the_road(small_highd):
    world = _scene(World.get(str(small_highd)), [300.0], speed_mps=30.0, direction="r2l")
    ends = {}
    for sign in ("fixed", "as-coded"):
        ep = Episode(world, _spec(small_highd, 0, direction="r2l", paper_r2l_sign=sign), Changer(lambda k: k == 1))
        trace = _drive(ep, 60)
        ends[sign] = (ep.end, len(trace), ep.lane_changes)
    assert ends["fixed"][0] == "" and ends["fixed"][2] == 1
    assert ends["as-coded"][0] == "off_road" and ends["as-coded"][1] <= 10
