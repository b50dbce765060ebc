"""One episode: the AV among recorded traffic in libsumo, from insertion to its end (paper §5).

Each step k (simulation time t_k), in ``Episode.observe`` then ``Episode.act``:
  1. the neighbours of the AV are gathered (``Traffic.nearby``) and the collision of record
     is checked (``monitor``: oriented-box overlap, ``sil_sumo.sim.collision``);
  2. perception turns them into the paper's predicate vector (``sil_sumo.core.perception``);
  3. the policy decides a lane action and a longitudinal acceleration;
  4. the manoeuvre executor (``manoeuvre``) holds a begun lane change until it completes (or the
     policy aborts it), and the controllers (``sil_sumo.sim.controllers``) give acceleration and
     lateral speed;
  5. the AV's kinematic state is integrated over one step and pushed to SUMO (``moveToXY``), the
     traffic is advanced to frame k+1, and SUMO steps.
The episode ends on a collision, leaving the road, reaching the track length L, the time limit,
or the end of the recording. The ~420 m HighD road is driven repeatedly (treadmill, ``entry``):
when the AV nears the end of its carriageway it re-enters at the start, in its lane, at a free
gap, while the recording's time runs on; its distance keeps accumulating. Explanations and
collision traces are kept by ``recorder``.

Two evaluation protocols (``spec.protocol``, docs/protocols.md, ``protocol``): ``strict`` (ours,
above: a random start time, entry at a free gap, every collision counts) and ``paper``, the
authors' own loop (``PaperProtocolParams``): every episode starts at the recording's frame 1,
the AV enters 15 px from the road's upstream end with no gap check, in a random lane at that
lane's speed, drives with V_d = the lane's maximum, C = 15 px, a 15 x 8 px box, sees only the vehicles
whose top-left corner is within 70 px (``protocol.seen``), steers with their unbounded PI
(4, 2), is held in its lane by their lock-out after a change, re-enters blindly (same lane, same
speed, integrators reset) after each ~411 m lap for 5 laps, and a collision (any overlap of the
axis-aligned boxes of seen vehicles) counts only beyond 200 px from the upstream end of the lap.
Episode 0 starts at frame 1, later ones at frame 2. The R2L lateral sign is ours ('fixed') or
theirs ('as-coded': R2L lane changes diverge). docs/protocols.md lists each point.
"""
from __future__ import annotations

import math
import tempfile
import time as _time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sil_sumo.cache import data_dir_from, find_converted
from sil_sumo.core.decision import LK, Decision, EgoState
from sil_sumo.core.names import AV_ID, EndReason
from sil_sumo.core.params import LongitudinalParams, PaperProtocolParams
from sil_sumo.core.perception import Ego, Neighbours, Perception, perceive
from sil_sumo.core.scenario import Scenario, load_scenario
from sil_sumo.core.schema import ScenarioFiles, ScenarioMeta
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode import entry as entry_mod
from sil_sumo.episode.entry import Entry, add_av, reinsert_av, start_regime, start_time
from sil_sumo.episode.manoeuvre import (
    LANE_END_LOOKAHEAD_M,
    AVMotion,
    LaneKeepLockout,
    arrive,
    execute_manoeuvre,
    lane_continues,
    renumber,
)
from sil_sumo.episode.monitor import CollisionMonitor, CollisionRecord, FrontMargins, measure
from sil_sumo.episode.protocol import seen, spec_scenario, subset
from sil_sumo.episode.recorder import Recorder, fcd_args
from sil_sumo.episode.safety import SafetyFeed
from sil_sumo.metrics import EpisodeResult
from sil_sumo.policies import Policy, make_policy
from sil_sumo.sim.controllers import (
    LateralController,
    LongitudinalController,
    heading_deg,
)
from sil_sumo.sim.demand import Demand
from sil_sumo.sim.replay import vehicle_calls
from sil_sumo.sim.road import Carriageway, Segment, read_carriageways
from sil_sumo.sim.session import Session
from sil_sumo.sim.traffic import Traffic, TrafficData, VehiclesAround, make_traffic, thinned

#: How far around the AV neighbours are gathered beyond the radar range, m (vehicle lengths).
NEARBY_MARGIN_M = 30.0
NO_NEIGHBOURS = Neighbours.empty()


@dataclass
class Observation:
    """What a policy is given each step: the AV's perception and its own state."""

    perception: Perception
    ego: EgoState
    segment: Segment
    time_s: float


@dataclass(frozen=True)
class EpisodeStart:
    """Where and how an episode started (the row's start fields): recorded time s, lane, speed
    m/s, and the traffic regime with what it was judged from (``entry.start_regime``)."""

    start_time_s: float
    start_lane: int
    start_speed_mps: float
    regime: str
    start_space_mean_speed_mps: float = math.nan
    start_density_veh_km_lane: float = math.nan


class World:
    """What one worker process keeps across episodes: scenario, files, road, traffic data, SUMO."""

    _cache: dict[tuple[str, str], World] = {}

    def __init__(self, scenario: Scenario, files: ScenarioFiles) -> None:
        self.scenario = scenario
        self.files = files
        self.meta = ScenarioMeta.read(files)
        self.synthetic = self.meta.synthetic
        self.carriageways: dict[str, Carriageway] = read_carriageways(files.net)
        self.traffic_data = TrafficData.load(files)
        self.step_length_s = self.traffic_data.step_length_s
        self.dropped = thinned(self.traffic_data, scenario.traffic.vehicle_fraction, scenario.traffic.thinning_seed)
        self.session: Session | None = None
        # SUMO gets the network and the route file's vTypes and routes, but not its vehicles:
        # the traffic modes put every recorded vehicle in themselves, at its recorded state, from
        # any start time (SUMO's own insertion of the route file cannot start mid-recording).
        self._tmp = tempfile.TemporaryDirectory(prefix="sil_sumo_")
        self.demand = Demand.read(files.routes)
        self.demand_free = self.demand.write(Path(self._tmp.name) / "types_routes.add.xml")
        self.inputs = ["-n", str(files.net), "--additional-files", str(self.demand_free)]

    @classmethod
    def get(cls, scenario_name: str, data_dir: str = "") -> World:
        """The world of a converted scenario (cached per process). Never converts: a scenario not
        converted yet is a ``SilSumoError`` that says which command converts it."""
        key = (scenario_name, data_dir)
        if key not in cls._cache:
            scenario = load_scenario(scenario_name)
            files = find_converted(scenario, data_dir_from(data_dir or None))
            cls._cache[key] = cls(scenario, files)
        return cls._cache[key]

    def traffic(self, mode: str, conn: Any) -> Traffic:
        """The traffic of ``mode`` in the SUMO run of ``conn`` (recorded vTypes made on demand)."""
        traffic = make_traffic(mode, self.traffic_data, conn, self.dropped)
        traffic.replay.type_maker = self.demand.type_maker(conn)
        return traffic

    def start(self, seed: int, begin_s: float, extra: list[str], gui: bool = False) -> Any:
        """SUMO at ``begin_s`` with ``extra`` options (a reload of this process's session); the
        connection (libsumo, or traci for ``gui``)."""
        args = ["--begin", f"{begin_s:.3f}", *extra]
        if self.session is None or gui:
            if self.session is not None:
                self.session.close()
            self.session = Session(None, self.step_length_s, seed=seed, gui=gui, extra=args,
                                   inputs=self.inputs)
        else:
            self.session.reload(seed, extra=args)
        return self.session.conn


def _rng(spec: EpisodeSpec) -> np.random.Generator:
    return np.random.default_rng([int(spec.seed), int(spec.episode), 0 if spec.direction == "l2r" else 1, 7])


class Episode:
    """The per-step loop of one episode (see the module docstring)."""

    #: Extra SUMO options for this episode's run (e.g. the outcome labeller's exact saved states).
    sumo_extra: tuple[str, ...] = ()

    def __init__(self, world: World, spec: EpisodeSpec, policy: Policy, gui: bool = False,
                 on_step: Callable[..., None] | None = None, scenario: Scenario | None = None) -> None:
        """``scenario``: the parameters of ``spec`` (``protocol.spec_scenario``) when the caller
        has them already; else they are made here."""
        paper = PaperProtocolParams() if spec.protocol == "paper" else None
        sc = scenario if scenario is not None else spec_scenario(world.scenario, spec)
        road = world.carriageways[spec.direction]
        self.entry = Entry(road, world.traffic_data, spec.direction, sc, paper)
        self.window = self.entry.window
        self.init_av_side(world, spec, policy, sc, road, world.step_length_s, paper, self.window[0],
                          gui, on_step)

    def init_av_side(self, world: Any, spec: EpisodeSpec, policy: Policy, sc: Scenario, road: Carriageway,
                     dt: float, paper: PaperProtocolParams | None, window_start_x_m: float,
                     gui: bool = False, on_step: Callable[..., None] | None = None) -> None:
        """The AV side of the loop (``observe``/``act``): controllers, monitor, recorder and caches
        for ``policy`` on ``road`` with the parameters of ``sc``, one step ``dt`` s long. Shared
        with the critical-scenario suite (``sil_sumo.suite``), whose traffic is scripted."""
        #: Optional ``on_step(episode, conn, traffic, av)`` called after each simulation step
        #: (for tools and tests that inspect the running simulation).
        self.on_step = on_step
        self.world = world
        self.spec = spec
        self.policy = policy
        self.protocol = spec.protocol
        #: The authors' loop, or None under the strict protocol.
        self.paper: PaperProtocolParams | None = paper
        #: Paper protocol: the lane-keeping lock-out (point 2), and whether R2L lateral commands
        #: take the authors' sign (point 7: they diverge).
        self.lockout = (LaneKeepLockout(paper.lockout_window_steps, paper.lockout_max_non_lk_steps)
                        if paper is not None else None)
        self._flip_lateral = paper is not None and spec.direction == "r2l" and spec.paper_r2l_sign == "as-coded"
        self.dt = dt
        self.sc = sc
        self.lon_params = replace(sc.longitudinal, dt_s=dt)
        self.lon = LongitudinalController(self.lon_params)
        self.lat = LateralController(sc.lateral)
        self.road = road
        self.av_params = sc.av
        self.monitor = CollisionMonitor(sc.av, sc.perception.safe_distance_m, self.lon_params, self.road.sign,
                                        self.paper, window_start_x_m, dt)
        self.recorder = Recorder(spec, self.protocol, dt)
        #: The per-step safety observers (surrogate measures, RSS), or None (``safety``).
        self.safety = SafetyFeed.for_spec(spec, dt, self.road.sign, sc.av.length_m, sc.av.width_m)
        #: Paper protocol: the policy's longitudinal parameters with V_d = the lane's maximum,
        #: per (lane, lanes of the segment).
        self._lane_lon: dict[tuple[int, int], LongitudinalParams] = {}
        self.gui = gui
        self._jumped = False
        self._seg: Segment | None = None
        #: One segment: the lanes around the AV depend on its lane only (``_lanes_around``).
        self._one_segment = len(self.road.segments) == 1
        self._lanes_cache: dict[int, tuple[bool, bool, float, float, float]] = {}
        self._valid_cache: dict[tuple[str, int, str], tuple[bool, bool]] = {}

    # --- the loop ------------------------------------------------------------------------
    def run(self) -> EpisodeResult:
        """Run the whole episode with ``self.policy``."""
        obs = self.start()
        policy = self.policy
        while obs is not None:
            decision = None if policy.sumo_driven else policy.decide(obs.perception, obs.ego)
            self.act(decision)
            obs = self.observe()
        return self.finish()

    def start(self) -> Observation | None:
        """Start SUMO at the episode's recorded time, place the AV; the first observation."""
        spec, sc, entry = self.spec, self.sc, self.entry
        self._wall0 = _time.perf_counter()
        rng = _rng(spec)
        self.synthetic = self.world.synthetic
        n0 = len(entry.entry_seg.lane_ids)
        paper = self.paper
        if paper is None:
            t0 = start_time(rng, self.world.traffic_data.duration_s, sc.episode, self.dt)
            lane0 = int(rng.integers(0, n0))
            v0 = float(rng.uniform(*sc.episode.start_speed_mps))
        else:
            # The authors' start: frame 1 for the first episode, 2 for later ones (SUMO begins one
            # step before it), a random lane, its speed.
            t0 = (paper.start_frame_of(spec.episode) - 1) * self.dt
            lane0 = int(rng.integers(0, n0))
            v0 = paper.start_speed_mps(lane0, n0)
        extra: list[str] = []
        if paper is not None:
            extra += ["--insertion-checks", "none"]   # the AV's blind (re-)entries are never delayed
        extra += fcd_args(spec, self.protocol)
        extra += list(self.sumo_extra)
        self.conn = conn = self.world.start(spec.seed, t0, extra, gui=self.gui)
        self._move_av, self._set_av_speed = vehicle_calls(conn, "moveToXY", "setSpeed")
        self.traffic = traffic = self.world.traffic(spec.mode, conn)
        # Put the traffic of the start frame into SUMO, then the AV at a free gap among it.
        k = traffic.begin(conn, t0)
        traffic.advance(conn, k)
        conn.simulationStep()
        self.k = k + 1
        traffic.after_first_step(conn)
        self.policy.reset(int(rng.integers(0, 2**31 - 1)))
        x, lane, v0 = entry.first_place(conn, traffic, rng, lane0, v0, t0)
        y = float(entry.entry_seg.lane_centre_y_m[lane])
        self.av = av = AVMotion(x=x, y=y, speed=v0, v_lat=0.0, accel=0.0, lane=lane, origin_lane=lane,
                               target_lane=lane, changing=False)
        self.started = EpisodeStart(t0, lane, v0, *start_regime(
            self.world.traffic_data, self.road, self.k, self.window, self.world.dropped))
        self.place_av(conn, av)
        return self.observe()

    def place_av(self, conn: Any, av: AVMotion) -> None:
        """Insert the AV at its state ``av`` and reset the controllers and counters (the start of
        the AV side, shared with the suite); ``act`` moves it (moveToXY) before the next step."""
        sc = self.sc
        add_av(conn, self.road, av, self.av_params, self.policy.sumo_driven)
        self.lon.reset(av.speed)
        self.lat.reset()
        self.distance = 0.0
        self.t_start = conn.simulation.getTime()
        self.prev_accel = 0.0
        #: Why the episode ended (None while it runs).
        self.end_reason: EndReason | None = None
        #: What the episode counts for its row (``finish``): steps, completed lane changes,
        #: aborted ones, treadmill laps, the largest |jerk| m/s^3, the margins to the leader and
        #: the collision of record (None: none).
        self.steps = self.lane_changes = self.aborts = self.wraps = 0
        self.max_abs_jerk_mps3 = 0.0
        self.margins = FrontMargins()
        self.collision: CollisionRecord | None = None
        paper = self.paper
        self._reach = (paper.neighbour_range_m if paper is not None
                       else max(sc.perception.radar_range_m, sc.perception.gap_range_m)) + NEARBY_MARGIN_M

    @property
    def end(self) -> str:
        """Why the episode ended, as a row stores it ('' while it runs)."""
        return "" if self.end_reason is None else self.end_reason.value

    @property
    def done(self) -> bool:
        """The episode has ended."""
        return self.end_reason is not None

    def observe(self) -> Observation | None:
        """Read the scene, check the collision of record and the end conditions; None = ended."""
        conn, traffic, av, sc = self.conn, self.traffic, self.av, self.sc
        t = conn.simulation.getTime()
        if self.policy.sumo_driven:
            self._read_back(conn, av)
        sign = self.road.sign
        seg = self.road.segments[0] if self._one_segment else self.road.segment_at(av.x)
        nearby = around = traffic.nearby(conn, av.x, av.y, self._reach, self.road)
        if self.paper is not None and len(nearby.x):
            nearby = subset(nearby, seen(self.paper, av.x, av.y, nearby, seg))   # point 3: sight
        av_len, av_wid = self.av_params.length_m, self.av_params.width_m
        n_near = len(nearby.x)
        if self.safety is not None:
            # The judges see every vehicle around, also those the paper protocol's sight drops.
            self.safety.feed(t, seg, av, around, None if self.policy.sumo_driven else av.changing)
        if n_near:
            ds = (nearby.x - av.x) * sign
            dy = (nearby.y - av.y) * sign
            # The collision of record: the AV's box against the boxes close enough to touch it.
            i, heading = self.monitor.hit(av, nearby, ds, dy)
            if i >= 0:
                self.collision = self.monitor.record(av, nearby, i, heading, t, self.recorder.formatted_trace())
                self.end_reason = EndReason.COLLISION
                return None
        if seg is not self._seg:
            if self._seg is not None:
                renumber(av, self._seg, seg)
            self._seg = seg
        lane_now = seg.lane_at(av.y)
        if lane_now < 0:
            self.end_reason = EndReason.OFF_ROAD
            return None
        if self.policy.sumo_driven and lane_now != av.lane and not av.changing:
            self.lane_changes += 1      # SUMO's own lane changes of a SUMO-driven AV
        av.lane = lane_now
        if self.paper is not None:
            key = (lane_now, seg.n_lanes)
            lon = self._lane_lon.get(key)
            if lon is None:   # V_d = the lane's maximum
                lon = self._lane_lon[key] = replace(self.lon_params,
                                                    desired_speed_mps=self.paper.desired_speed_mps(*key))
            self.policy.set_longitudinal(lon)
        n_lanes = seg.n_lanes
        # lateral speeds + = towards the AV's left, as dy
        nb = self._neighbours(seg, lane_now, nearby, ds, dy, nearby.lateral_speed * sign) if n_near else NO_NEIGHBOURS
        ego = Ego(av.speed, av_len, av_wid, *self._lanes_around(seg, lane_now, av.x))
        perc = perceive(ego, nb, sc.perception)
        self.monitor.track_front(perc, nb.ids, t)
        measure(self.margins, perc, av.speed)
        traffic.observe(conn, av, self.road, around, av_len)
        self.end_reason = self._run_end(t)
        if self.end_reason is not None:
            return None
        centre_lat = self.road.lateral(float(seg.lane_centre_y_m[lane_now]))
        state = EgoState(speed_mps=av.speed, lane_index=lane_now, n_lanes=n_lanes,
                         changing_lanes=av.changing, origin_lane=av.origin_lane, target_lane=av.target_lane,
                         lateral_offset_m=self.road.lateral(av.y) - centre_lat, time_s=t)
        self._obs = Observation(perc, state, seg, t)
        return self._obs

    def act(self, decision: Decision | None) -> None:
        """Execute ``decision`` (None for a SUMO-driven AV) over one step and advance SUMO."""
        conn, av, dt, sc = self.conn, self.av, self.dt, self.sc
        sign = self.road.sign
        if decision is not None:
            obs = self._obs
            seg, t, lane_now, n_lanes = obs.segment, obs.time_s, obs.ego.lane_index, obs.ego.n_lanes
            lockout = self.lockout
            if lockout is not None and lockout.locked and decision.lane_action != LK:
                decision = replace(decision, lane_action=LK, mandatory=False)   # point 2
            if execute_manoeuvre(decision, av, lane_now, n_lanes, t, sc.lateral.lane_change_cooldown_s):
                self.aborts += 1
            if lockout is not None:
                lockout.record(av.changing)
            self.recorder.keep(t, decision, obs.perception, av)
            a = self.lon.step(decision.accel_mps2, av.speed, dt)
            target_y = float(seg.lane_centre_y_m[min(max(av.target_lane, 0), n_lanes - 1)])
            v_lat = self.lat.step(self.road.lateral(target_y) - self.road.lateral(av.y), dt)
            if self._flip_lateral:
                v_lat = -v_lat   # point 7, as coded: error in image y, output times the direction
            av.speed = max(av.speed + a * dt, 0.0)
            av.accel = a
            av.v_lat = v_lat
            av.x += sign * av.speed * dt
            av.y += sign * v_lat * dt
            off_target_m = abs(self.road.lateral(av.y) - self.road.lateral(target_y))
            if av.changing and off_target_m < sc.lateral.arrive_tolerance_m and arrive(av, t):
                self.lane_changes += 1
            self.max_abs_jerk_mps3 = max(self.max_abs_jerk_mps3, abs(a - self.prev_accel) / dt)
            self.prev_accel = a
            self._treadmill(av)
            self.distance += av.speed * dt
            self._push(conn, av)
        else:
            self.distance += av.speed * dt
            self._treadmill(av)
            if self._jumped:     # SUMO drives the AV: re-insert it at the entry, SUMO goes on
                self._jumped = False
                reinsert_av(conn, self.road, av, self.av_params, True, self.traffic)
        self.traffic.advance(conn, self.k)
        conn.simulationStep()
        self.k += 1
        self.steps += 1
        if self.on_step is not None:
            self.on_step(self, conn, self.traffic, av)
        if self.spec.mode != "replay" and not self.traffic.subscribed:
            self.traffic.subscribe(conn, self._reach)

    def finish(self) -> EpisodeResult:
        """The episode's result row, assembled from what the loop, the monitor and the manoeuvre
        executor counted (and its explanation records, when asked)."""
        spec, L, end = self.spec, self.sc.episode.track_length_m, self.end_reason or EndReason.STOPPED
        distance = min(self.distance, L) if end is EndReason.TRACK_LENGTH else self.distance
        time_s = self.conn.simulation.getTime() - self.t_start
        extra: dict[str, Any] = {}
        if self.aborts:
            extra["aborts"] = self.aborts
        if self.wraps:
            extra["wraps"] = self.wraps
        col = self.collision
        if col is not None:
            extra["collision"] = col.detail
        if self.paper is not None:
            # Point 4: the distance the authors log, laps x frame width + x (beside the driven one).
            x = (self.av.x - self.window[0]) * self.road.sign
            extra["logged_distance_m"] = self.wraps * self.paper.frame_width_m + x
        m = self.margins
        res = EpisodeResult(
            scenario=spec.scenario, direction=spec.direction, mode=spec.mode, policy=spec.policy,
            seed=spec.seed, episode=spec.episode, protocol=self.protocol, synthetic=self.synthetic,
            end_reason=end.value, collided=col is not None, at_fault=col is not None and col.at_fault,
            collision_class=col.kind if col is not None else "", collision_with=col.other_id if col is not None else "",
            distance_m=distance, time_s=time_s, mean_speed_mps=distance / time_s if time_s > 0 else 0.0,
            lane_changes=self.lane_changes, min_ttc_s=m.min_ttc_s, min_thw_s=m.min_thw_s, min_gap_m=m.min_gap_m,
            max_abs_jerk_mps3=self.max_abs_jerk_mps3, handovers=self.traffic.handovers, steps=self.steps,
            track_length_m=L, extra=extra, **asdict(self.started))
        if self.safety is not None:
            self.safety.finish(res, res.distance_m)
        res.wall_s = _time.perf_counter() - self._wall0
        self.recorder.write()
        return res

    # --- helpers -------------------------------------------------------------------------
    def _neighbours(self, seg: Segment, lane_now: int, nearby: VehiclesAround, ds: np.ndarray, dy: np.ndarray,
                    lat: np.ndarray) -> Neighbours:
        """The vehicles of ``nearby`` in the AV's frame (``ds``, ``dy``: their offsets along /
        across its direction, m; ``lat``: their lateral speeds in that frame, m/s) with their lane
        relative to ``lane_now``; a vehicle on a lane line is in each lane its body reaches into
        (one row per lane)."""
        rows, rel = seg.body_lanes(lane_now, nearby.y, nearby.width, self.sc.perception.body_overlap_m)
        if rows is None:
            return Neighbours.of_arrays(ds, dy, rel, nearby.speed, nearby.length, nearby.width, nearby.ids, lat)
        ids = nearby.ids
        return Neighbours.of_arrays(ds.take(rows), dy.take(rows), rel, nearby.speed.take(rows),
                                    nearby.length.take(rows), nearby.width.take(rows),
                                    tuple(ids[r] for r in rows.tolist()), lat.take(rows))

    def _run_end(self, t: float) -> EndReason | None:
        """Whether the run ends at time ``t`` s: the track length driven, the time limit reached,
        or the recording's end (None: it goes on)."""
        ep = self.sc.episode
        if self.distance >= ep.track_length_m:
            return EndReason.TRACK_LENGTH
        if t - self.t_start >= ep.time_limit_s:
            return EndReason.TIME_LIMIT
        if not self.traffic.has_frame(self.k + 1):
            return EndReason.DATA_END
        return None

    def _lanes_around(self, seg: Segment, lane: int, x: float) -> tuple[bool, bool, float, float, float]:
        """Whether the lanes left / right of ``lane`` are valid to change into, and the remaining
        length of it and of them ahead of the AV's front bumper at ``x``, m (``Ego``'s lane
        fields; ``manoeuvre.lane_continues``, ``Carriageway.lane_remaining_m``). What depends
        only on the lane and the segments around is computed once: on a one-segment road all
        of it; otherwise the validity per (segment, lane, segment LANE_END_LOOKAHEAD_M ahead)."""
        road = self.road
        if self._one_segment:
            hit = self._lanes_cache.get(lane)
            if hit is None:
                hit = self._lanes_cache[lane] = (
                    lane_continues(road, seg, lane + 1, x), lane_continues(road, seg, lane - 1, x),
                    road.lane_remaining_m(seg, lane, x), road.lane_remaining_m(seg, lane + 1, x),
                    road.lane_remaining_m(seg, lane - 1, x))   # +inf: no lane ends on one segment
            return hit
        sign = road.sign
        ahead = road.segment_at(x + sign * LANE_END_LOOKAHEAD_M)
        key = (seg.edge_id, lane, ahead.edge_id)
        valid = self._valid_cache.get(key)
        if valid is None:
            valid = self._valid_cache[key] = (lane_continues(road, seg, lane + 1, x),
                                              lane_continues(road, seg, lane - 1, x))
        front_x = x + sign * self.av_params.length_m * 0.5
        return (valid[0], valid[1], road.lane_remaining_m(seg, lane, front_x),
                road.lane_remaining_m(seg, lane + 1, front_x), road.lane_remaining_m(seg, lane - 1, front_x))

    def _treadmill(self, av: AVMotion) -> None:
        """Re-enter at the start when the AV nears the recorded window's end (``Entry.wrap``)."""
        what = self.entry.wrap(av, self.conn, self.traffic)
        if what == entry_mod.NO_WRAP:
            return
        if what == entry_mod.NO_REENTRY:
            self.end_reason = EndReason.NO_REENTRY
            return
        if what == entry_mod.PLACED_WRAP:
            self._seg = self.road.segments[0]
            self.lat.reset()
        elif what == entry_mod.BLIND_WRAP:
            self.lon.reset_integral()   # point 4: both integrators restart at each lap
            self.lat.reset_integral()
        self._jumped = True
        if self.safety is not None:
            self.safety.jumped()
        self.wraps += 1

    def _push(self, conn: Any, av: AVMotion) -> None:
        """Put the AV at its new state in SUMO (front bumper, heading, speed); after a jump it is
        inserted again first (``reinsert_av``)."""
        road = self.road
        heading = heading_deg(road.sign, av.speed, av.v_lat)
        x, y = av.x, av.y
        if road.frame is not None:   # a curved road: along its lanes (sil_sumo.sim.road)
            x, y, heading = road.to_world(x, y, heading)
        h = math.radians(heading)
        half = self.av_params.length_m / 2
        fx, fy = x + half * math.sin(h), y + half * math.cos(h)
        seg = road.segment_at(av.x)
        if self._jumped:
            self._jumped = False
            reinsert_av(conn, self.road, av, self.av_params, False, self.traffic)
        self._move_av(AV_ID, seg.edge_id, max(av.lane, 0), fx, fy, heading, road.keep_route)
        self._set_av_speed(AV_ID, av.speed)

    def _read_back(self, conn: Any, av: AVMotion) -> None:
        """The SUMO-driven AV's state from SUMO (kept as is until SUMO has inserted it)."""
        fx, fy = conn.vehicle.getPosition(AV_ID)
        if fx < -1e6:   # INVALID_DOUBLE_VALUE: added, not yet on the road
            return
        h = math.radians(conn.vehicle.getAngle(AV_ID))
        half = self.av_params.length_m / 2
        av.x, av.y = fx - half * math.sin(h), fy - half * math.cos(h)
        if self.road.frame is not None:
            av.x, av.y, _ = self.road.from_world(av.x, av.y, math.degrees(h))
        av.speed = conn.vehicle.getSpeed(AV_ID)
        av.v_lat = conn.vehicle.getLateralSpeed(AV_ID) if hasattr(conn.vehicle, "getLateralSpeed") else 0.0


def run_episode(spec: EpisodeSpec, gui: bool = False) -> EpisodeResult:
    """Run the episode ``spec`` in this process and return its result row.

    Args:
        spec: the episode (scenario, direction, traffic mode, policy, seed, episode index,
            protocol...); the same spec gives the same row.
        gui: run under sumo-gui instead of libsumo (for watching; rows are not meant to be stored).
    The scenario must be converted already (``cache.ensure_converted``); running never converts.
    """
    world = World.get(spec.scenario, spec.data_dir)
    scenario = spec_scenario(world.scenario, spec)
    options = dict(spec.policy_options)
    if spec.rules_bytes:
        options["rules_bytes"] = spec.rules_bytes
    policy = make_policy(spec.policy, scenario, **options)
    return Episode(world, spec, policy, gui=gui, scenario=scenario).run()
