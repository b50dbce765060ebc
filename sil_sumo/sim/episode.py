"""One episode: the AV among recorded traffic in libsumo, from insertion to its end (paper §5).

Each step k (simulation time t_k):
  1. the neighbours of the AV are gathered (``Traffic.nearby``) and the collision of record is
     checked (oriented-box overlap, ``sil_sumo.sim.collision``);
  2. perception turns them into the paper's predicate vector (``sil_sumo.core.perception``);
  3. the policy decides a lane action and a longitudinal acceleration;
  4. the manoeuvre executor holds a begun lane change until it completes (or the policy aborts
     it), and the controllers (``sil_sumo.sim.controllers``) give acceleration and lateral speed;
  5. the AV's kinematic state is integrated over one step and pushed to SUMO (``moveToXY``), the
     traffic is advanced to frame k+1, and SUMO steps.
The episode ends on a collision, leaving the road, reaching the track length L, the time limit,
or the end of the recording. The ~420 m HighD road is driven repeatedly (treadmill): when the AV
nears the end of its carriageway it re-enters at the start, in its lane, at a free gap, while
the recording's time runs on; its distance keeps accumulating.

Two evaluation protocols (``spec.protocol``, docs/protocols.md): ``strict`` (ours, above: a
random start time, entry at a free gap, every collision counts) and ``paper``, the authors' own
loop (``PaperProtocolParams``): every episode starts at the recording's frame 1, the AV enters
15 px from the road's upstream end with no gap check, in a random lane at that lane's speed,
drives with V_d = the lane's maximum, C = 15 px, a 15 x 8 px box and neighbours within 70 px,
re-enters blindly (same lane, same speed) after each ~411 m lap for 5 laps, and a collision
counts only beyond 200 px from the upstream end of the lap.
"""
from __future__ import annotations

import json
import math
import tempfile
from collections import deque
import time as _time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.core.errors import SilSumoError
from sil_sumo.metrics import EpisodeResult, section_key
from sil_sumo.core.params import AVParams, PaperProtocolParams, RegimeParams
from sil_sumo.core.perception import Ego, Neighbours, Perception, perceive
from sil_sumo.policies import Decision, EgoState, Policy, make_policy
from sil_sumo.core.decision import LK, LLC, RLC
from sil_sumo.core.predicates import SECTORS
from sil_sumo.core.scenario import Scenario, load_scenario
from sil_sumo.sim import collision
from sil_sumo.sim.controllers import LateralController, LongitudinalController, heading_deg
from sil_sumo.sim.road import Carriageway, read_carriageways
from sil_sumo.sim.session import Session
from sil_sumo.sim.traffic import Nearby, Traffic, make_traffic, thinned
from sil_sumo.cache import data_dir_from, ensure_converted

AV_ID = "av"
AV_TYPE = "av"
#: How far around the AV neighbours are gathered beyond the radar range, m (vehicle lengths).
NEARBY_MARGIN_M = 30.0
#: Longitudinal gap the AV needs to the vehicles before and behind it at (re-)entry, m.
ENTRY_GAP_M = 15.0
#: An adjacent lane that ends within this distance ahead is not a valid lane to change into, m.
LANE_END_LOOKAHEAD_M = 150.0
#: Within this distance of the road's end a re-entry takes any gap of ENTRY_GAP_M, m.
REENTRY_LAST_RESORT_M = 12.0
#: Comfortable deceleration assumed when judging an entry gap at the AV's speed, m/s^2.
ENTRY_DECEL_MPS2 = 3.0
#: A leader that cut in (from an adjacent sector) closer than C within this time, and is hit,
#: is the other's fault: 'other_cut_in' (the classifier sees only the moment of contact), s.
CUT_IN_WINDOW_S = 3.0
#: Where the entry search looks for a free gap, m beyond the entry point.
ENTRY_SEARCH_M = 120.0
#: How long before a collision the explanation trace is kept, s.
TRACE_S = 3.0
#: Lateral distance below which a vehicle's box is tested against the AV's, m.
COLLISION_DY_M = 4.0
NO_NEIGHBOURS = Neighbours.empty()
#: Below this AV speed no time headway is taken (gap / speed diverges at standstill), m/s.
MIN_HEADWAY_SPEED_MPS = 1.0
#: Sectors a vehicle cuts in from: frontRight, right, left, frontLeft (SECTORS order 1, 2, 6, 7).
_SIDE_SECTORS = np.array([1, 2, 6, 7])


@dataclass
class Observation:
    """What a policy is given each step: the AV's perception and its own state."""

    perception: Perception
    ego: EgoState
    segment: Any
    time_s: float


@dataclass
class AVState:
    """The AV's kinematic state in the SUMO frame (centre), plus its manoeuvre."""

    x: float
    y: float
    speed: float
    v_lat: float
    accel: float
    lane: int
    origin_lane: int
    target_lane: int
    changing: bool
    lc_end_time: float = -math.inf          #: when the last completed lane change ended, s
    aborted: bool = False                   #: the change in progress is an abort back
    manoeuvre_end_time: float = -math.inf   #: when the last change (or abort) ended, s


class World:
    """What one worker process keeps across episodes: scenario, files, road, traffic data, SUMO."""

    _cache: dict[tuple[str, str], "World"] = {}

    def __init__(self, scenario: Scenario, files: ScenarioFiles) -> None:
        self.scenario = scenario
        self.files = files
        self.meta: dict[str, Any] = json.loads(files.meta.read_text())
        self.synthetic = bool(self.meta.get("synthetic", False))
        self.carriageways: dict[str, Carriageway] = read_carriageways(files.net)
        self.traffic_data = Traffic.load_data(files)
        self.step_length_s = self.traffic_data.step_length_s
        self.dropped = thinned(self.traffic_data, scenario.traffic.vehicle_fraction, scenario.traffic.thinning_seed)
        self.session: Session | None = None
        # SUMO gets the network and the route file's vTypes and routes, but not its vehicles:
        # the traffic modes put every recorded vehicle in themselves, at its recorded state, from
        # any start time (SUMO's own insertion of the route file cannot start mid-recording).
        self._tmp = tempfile.TemporaryDirectory(prefix="sil_sumo_")
        self.demand_free = write_demand_free(files.routes, Path(self._tmp.name) / "types_routes.add.xml")
        self.inputs = ["-n", str(files.net), "--additional-files", str(self.demand_free)]

    @classmethod
    def get(cls, scenario_name: str, data_dir: str = "") -> "World":
        key = (scenario_name, data_dir)
        if key not in cls._cache:
            scenario = load_scenario(scenario_name)
            files = ensure_converted(scenario, data_dir_from(data_dir or None), quiet=True)
            cls._cache[key] = cls(scenario, files)
        return cls._cache[key]

    def start(self, seed: int, begin_s: float, extra: list[str], gui: bool = False) -> Any:
        args = ["--begin", f"{begin_s:.3f}", *extra]
        if self.session is None or gui:
            if self.session is not None:
                self.session.close()
            self.session = Session(None, self.step_length_s, seed=seed, gui=gui, extra=args,
                                   inputs=self.inputs)
        else:
            self.session.reload(seed, extra=args)
        return self.session.conn


def execute_manoeuvre(decision: Any, av: AVState, lane_now: int, n_lanes: int, t: float,
                      res: EpisodeResult, cooldown_s: float) -> None:
    """The manoeuvre executor: hold a begun lane change until it completes; an abort steers back
    to the origin lane; LLC/RLC start a change, but not within ``cooldown_s`` of the end of the
    last one (completed or aborted), so the AV does not flip-flop between lanes."""
    if av.changing:
        if decision.abort and not av.aborted:
            av.target_lane = av.origin_lane
            av.aborted = True
            res.extra["aborts"] = res.extra.get("aborts", 0) + 1
        return
    delta = {LK: 0, LLC: 1, RLC: -1}[decision.lane_action]
    target = lane_now + delta
    if delta and 0 <= target < n_lanes and t - av.manoeuvre_end_time >= cooldown_s:
        av.origin_lane, av.target_lane, av.changing, av.aborted = lane_now, target, True, False
    else:
        av.target_lane = lane_now


#: speedFactor written into the recorded vTypes: SUMO refuses a vehicle.add whose departSpeed
#: exceeds the lane limit x the vehicle's speedFactor ("too high for the departure edge"), and a
#: vehicle enters at its recorded speed, which may be above the limit. Each vehicle's own factor
#: is set right after it is added (the route file's) and again when SUMO's models take it over.
ENTRY_TYPE_SPEED_FACTOR = 3.0


def write_demand_free(routes: Path, out: Path) -> Path:
    """An additional file with the vTypes and routes of ``routes`` (a .rou.xml), no vehicles;
    the vTypes get ``speedFactor`` ENTRY_TYPE_SPEED_FACTOR (see there)."""
    from lxml import etree  # noqa: PLC0415

    root = etree.Element("additional")
    for _, el in etree.iterparse(str(routes), tag=("vType", "route", "vTypeDistribution")):
        if el.getparent() is not None and el.getparent().tag == "vehicle":
            continue  # an embedded route belongs to its vehicle
        copy = etree.fromstring(etree.tostring(el))
        for vtype in ([copy] if copy.tag == "vType" else copy.iter("vType")):
            vtype.set("speedFactor", repr(ENTRY_TYPE_SPEED_FACTOR))
        root.append(copy)
    etree.ElementTree(root).write(str(out), xml_declaration=True, encoding="UTF-8")
    return out


#: The evaluation protocols (``EpisodeSpec.protocol``).
PROTOCOLS: tuple[str, ...] = ("strict", "paper")


def protocol_scenario(scenario: Scenario, protocol: str,
                      params: PaperProtocolParams = PaperProtocolParams()) -> Scenario:
    """The scenario's parameters under ``protocol``: unchanged for 'strict'; for 'paper' the
    authors' C, AV box, neighbour range, track length (laps x lap) and acceleration bounds."""
    if protocol not in PROTOCOLS:
        raise SilSumoError(f"unknown protocol {protocol!r} (known: {', '.join(PROTOCOLS)})")
    if protocol == "strict":
        return scenario
    c = params.safe_distance_m
    reach = params.neighbour_range_m
    perception = replace(scenario.perception, safe_distance_m=c, radar_range_m=reach,
                         side_buffer_m=min(scenario.perception.side_buffer_m, reach))
    lon = replace(scenario.longitudinal, critical_distance_m=c, max_accel_mps2=params.max_accel_mps2,
                  max_decel_mps2=params.max_decel_mps2, max_jerk_mps3=params.max_jerk_mps3)
    av = replace(scenario.av, length_m=params.av_length_m, width_m=params.av_width_m)
    ep = replace(scenario.episode, track_length_m=params.track_length_m)
    return replace(scenario, perception=perception, longitudinal=lon, av=av, episode=ep)


def start_regime(data: Any, road: Carriageway, frame: int, window: tuple[float, float],
                 dropped: frozenset[str] = frozenset(), p: RegimeParams = RegimeParams()) -> tuple[str, float, float]:
    """Traffic regime at ``frame`` on ``road`` within the recorded ``window`` (x from, x to):
    ('free' | 'congested', space-mean speed m/s, density veh/km/lane) of the recorded vehicles
    (centres) on the carriageway's lanes there. Space-mean speed = the mean of the speeds of a
    snapshot; congested below ``RegimeParams.congested_speed_mps`` or above its density."""
    s = data.schedule
    r = s.rows(frame)
    x, y, v = s.x_m[r], s.y_m[r], s.speed_mps[r]
    lo, hi = min(window), max(window)
    on = np.zeros(len(x), bool)
    lane_km = 0.0
    for seg in road.segments:
        a, b = max(min(seg.x_start_m, seg.x_end_m), lo), min(max(seg.x_start_m, seg.x_end_m), hi)
        if b <= a:
            continue
        lane_km += (b - a) / 1000.0 * seg.n_lanes
        on |= (x >= a) & (x <= b) & (seg.lanes_of(y) >= 0)
    if dropped:
        on &= np.array([vid not in dropped for vid in s.row_id[r]], bool)
    n = int(on.sum())
    speed = float(v[on].mean()) if n else math.nan
    density = n / lane_km if lane_km > 0 else math.nan
    congested = (n > 0 and speed < p.congested_speed_mps) or (math.isfinite(density) and density > p.congested_density_veh_km_lane)
    return ("congested" if congested else "free"), speed, density


def start_window_note(scenario: Scenario, duration_s: float, protocol: str = "strict") -> str:
    """One line when the recording is too short for the episode's time limit and start window
    (then starts are drawn from a narrower window and episodes may end with the recording);
    '' when it is long enough."""
    ep = scenario.episode
    first = 0.0 if protocol == "paper" else ep.start_time_min_s
    need = first + ep.time_limit_s
    if duration_s >= need:
        return ""
    return (f"{scenario.name}: the recording ({duration_s:.0f} s) is shorter than the {protocol} protocol's "
            f"earliest start {first:.0f} s + time limit {ep.time_limit_s:.0f} s = {need:.0f} s: starts are "
            f"drawn from a narrower window and episodes may end with the recording ('data_end', not counted)")


def _rng(spec: Any) -> np.random.Generator:
    return np.random.default_rng([int(spec.seed), int(spec.episode), 0 if spec.direction == "l2r" else 1, 7])


class Episode:
    """The per-step loop of one episode (see the module docstring)."""

    def __init__(self, world: World, spec: Any, policy: Policy, gui: bool = False,
                 on_step: Any = None) -> None:
        #: Optional ``on_step(episode, conn, traffic, av)`` called after each simulation step
        #: (for tools and tests that inspect the running simulation).
        self.on_step = on_step
        self.world = world
        self.spec = spec
        self.policy = policy
        self.protocol = getattr(spec, "protocol", "strict")
        #: The authors' loop, or None under the strict protocol.
        self.paper: PaperProtocolParams | None = PaperProtocolParams() if self.protocol == "paper" else None
        sc = protocol_scenario(world.scenario, self.protocol)
        dt = world.step_length_s
        self.dt = dt
        self.sc = sc
        self.lon_params = replace(sc.longitudinal, dt_s=dt)
        self.lon = LongitudinalController(self.lon_params)
        self.lat = LateralController(sc.lateral)
        self.road = world.carriageways[spec.direction]
        # Enter inside the recorded window (vehicles appear at its upstream end) and wrap before
        # its downstream end (where they vanish), each with the scenario's margin.
        sign = self.road.sign
        appear, vanish = world.traffic_data.window_x_m.get(
            spec.direction, (self.road.x_start_m, self.road.x_end_m))
        appear = max(appear * sign, self.road.x_start_m * sign) * sign
        vanish = min(vanish * sign, self.road.x_end_m * sign) * sign
        self.entry_front_x = appear + sign * (sc.episode.entry_margin_m + sc.av.length_m)
        self.wrap_front_x = vanish - sign * sc.episode.exit_margin_m
        #: The recorded window (x where vehicles appear, where they vanish): the regime's road,
        #: and the paper protocol's road (its x = 0 px is where vehicles appear).
        self.window = (appear, vanish)
        #: Paper protocol: the policy's longitudinal parameters with V_d = the lane's maximum,
        #: per (lane, lanes of the segment).
        self._lane_lon: dict[tuple[int, int], Any] = {}
        #: Paper protocol: where the AV's centre enters each lap, and that segment.
        self._paper_entry_x = appear + sign * (self.paper.entry_m if self.paper is not None else 0.0)
        self._entry_seg = self.road.segment_at(self._paper_entry_x) if self.paper is not None else self.road.segments[0]
        self.av_params: AVParams = sc.av
        self.gui = gui
        self.records: list[dict[str, Any]] = []
        self._jumped = False
        self._seg: Any = None
        self._front_id: str | None = None
        self._front_cut_in = False
        self._front_since = -math.inf
        self._side_ids: set[str] = set()
        self.trace: deque = deque(maxlen=int(TRACE_S / self.dt) + 1)

    # --- set-up -------------------------------------------------------------------------
    def _start_time(self, rng: np.random.Generator) -> float:
        data = self.world.traffic_data
        lo = self.sc.episode.start_time_min_s
        hi = data.duration_s - self.sc.episode.time_limit_s
        if hi <= lo:
            hi = max(lo, data.duration_s * 0.5)
            lo = min(lo, hi)
        t = rng.uniform(lo, hi)
        return round(t / self.dt) * self.dt

    def _free_entry(self, nearby: Nearby, lane: int, x0: float, speed: float,
                    kinematic: bool = True) -> float | None:
        """First x at or after x0 (driving direction) where the AV fits in ``lane`` at ``speed``.

        The gap to the vehicle ahead must let the AV reach its speed before closing to C at a
        comfortable ENTRY_DECEL_MPS2 (and be at least ENTRY_GAP_M); the gap to the vehicle behind
        must let that vehicle do the same for the AV (replayed traffic does not brake for it).
        ``kinematic=False``: only ENTRY_GAP_M each way (the last resort of a re-entry).
        """
        sign = self.road.sign
        L = self.av_params.length_m
        C = self.sc.perception.safe_distance_m
        seg = self.road.segment_at(x0)
        if len(nearby.x):
            m = seg.lanes_of(nearby.y) == lane
            s_other = nearby.x[m] * sign
            half = nearby.length[m] / 2.0
            v_other = nearby.speed[m]
        else:
            s_other = half = v_other = np.empty(0)
        if kinematic:
            need_ahead = np.maximum(ENTRY_GAP_M, C + (speed ** 2 - v_other ** 2) / (2 * ENTRY_DECEL_MPS2))
            need_behind = np.maximum(ENTRY_GAP_M, C + (v_other ** 2 - speed ** 2) / (2 * ENTRY_DECEL_MPS2))
        else:
            need_ahead = need_behind = np.full(len(v_other), ENTRY_GAP_M)
        for off in np.arange(0.0, ENTRY_SEARCH_M, 2.0):
            s = x0 * sign + off
            ahead = s_other > s
            gap_a = s_other - half - (s + L / 2)
            gap_b = (s - L / 2) - (s_other + half)
            if np.all(np.where(ahead, gap_a >= need_ahead, gap_b >= need_behind)):
                return s * sign
        return None

    def _place(self, conn: Any, traffic: Traffic, rng: np.random.Generator | None, lane: int | None,
               speed: float, kinematic: bool = True) -> tuple[float, int] | None:
        """Entry x (centre) and lane at the start of the carriageway with a free gap."""
        seg = self.road.segments[0]
        x0 = self.entry_front_x - self.road.sign * self.av_params.length_m / 2
        nearby = traffic.nearby(conn, x0 + self.road.sign * ENTRY_SEARCH_M / 2,
                                float(np.mean(seg.lane_centre_y_m)), ENTRY_SEARCH_M, self.road,
                                around_av=False)
        lanes = list(range(len(seg.lane_ids)))
        order = ([lane] if lane is not None else []) + ([int(l) for l in rng.permutation(lanes)] if rng is not None else lanes)
        for ln in dict.fromkeys(order):
            x = self._free_entry(nearby, ln, x0, speed, kinematic)
            if x is not None:
                return x, ln
        return None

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

    def start(self) -> "Observation | None":
        """Start SUMO at the episode's recorded time, place the AV; the first observation."""
        spec, sc = self.spec, self.sc
        self._wall0 = _time.perf_counter()
        rng = _rng(spec)
        self.res = res = EpisodeResult(scenario=spec.scenario, direction=spec.direction, mode=spec.mode,
                                       policy=spec.policy, seed=spec.seed, episode=spec.episode,
                                       protocol=self.protocol, synthetic=self.world.synthetic,
                                       track_length_m=sc.episode.track_length_m)
        n0 = len(self._entry_seg.lane_ids)
        paper = self.paper
        if paper is None:
            t0 = self._start_time(rng)
            lane0 = int(rng.integers(0, n0))
            v0 = float(rng.uniform(*sc.episode.start_speed_mps))
        else:
            # The authors' start: frame 1 (SUMO begins one step before it), a random lane, its speed.
            t0 = (paper.start_frame - 1) * self.dt
            lane0 = int(rng.integers(0, n0))
            v0 = paper.start_speed_mps(lane0, n0)
        extra: list[str] = []
        if paper is not None:
            extra += ["--insertion-checks", "none"]   # the AV's blind (re-)entries are never delayed
        if spec.fcd and spec.record_dir:
            fcd = Path(spec.record_dir) / f"fcd_{spec.direction}_{section_key(spec.mode, self.protocol)}_{spec.policy}_s{spec.seed}_e{spec.episode}.xml"
            fcd.parent.mkdir(parents=True, exist_ok=True)
            extra += ["--fcd-output", str(fcd)]
        self.conn = conn = self.world.start(spec.seed, t0, extra, gui=self.gui)
        self.traffic = traffic = make_traffic(spec.mode, self.world.traffic_data, conn, self.world.dropped)
        # Put the traffic of the start frame into SUMO, then the AV at a free gap among it.
        k = traffic.begin(conn, t0)
        traffic.advance(conn, k)
        conn.simulationStep()
        self.k = k + 1
        traffic.after_first_step(conn)
        self.policy.reset(int(rng.integers(0, 2**31 - 1)))
        if paper is not None:
            # No gap check: the centre 15 px downstream of where the recorded vehicles appear.
            x, lane = self._paper_entry_x, lane0
        else:
            placed = None
            for factor in (1.0, 0.8, 0.6, 0.4, 0.2, 0.0):
                # The drawn start speed, lowered if no lane has room to enter at it (congestion).
                placed = self._place(conn, traffic, rng, lane0, v0 * factor)
                if placed is not None:
                    v0 *= factor
                    break
            if placed is None:
                raise RuntimeError(f"no free entry gap at t={t0:.2f} s in any lane")
            x, lane = placed
        y = float(self._entry_seg.lane_centre_y_m[lane])
        self.av = av = AVState(x=x, y=y, speed=v0, v_lat=0.0, accel=0.0, lane=lane, origin_lane=lane,
                               target_lane=lane, changing=False)
        res.start_time_s, res.start_lane, res.start_speed_mps = t0, lane, v0
        res.regime, res.start_space_mean_speed_mps, res.start_density_veh_km_lane = start_regime(
            self.world.traffic_data, self.road, self.k, self.window, self.world.dropped)
        self._add_av(conn, av)
        self.lon.reset(v0)
        self.lat.reset()
        self.distance = 0.0
        self.t_start = conn.simulation.getTime()
        self.prev_accel = 0.0
        self.end = ""
        self._reach = max(sc.perception.radar_range_m, sc.perception.gap_range_m) + NEARBY_MARGIN_M
        return self.observe()

    @property
    def done(self) -> bool:
        return bool(self.end)

    def observe(self) -> "Observation | None":
        """Read the scene, check the collision of record and the end conditions; None = ended."""
        conn, traffic, av, res, sc = self.conn, self.traffic, self.av, self.res, self.sc
        t = conn.simulation.getTime()
        if self.policy.sumo_driven:
            self._read_back(conn, av)
        sign = self.road.sign
        seg = self.road.segment_at(av.x) if len(self.road.segments) > 1 else self.road.segments[0]
        nearby = traffic.nearby(conn, av.x, av.y, self._reach, self.road)
        av_len, av_wid = self.av_params.length_m, self.av_params.width_m
        n_near = len(nearby.x)
        if n_near:
            ds = (nearby.x - av.x) * sign
            dy = (nearby.y - av.y) * sign
            # Collision of record: the AV's box against the boxes of the vehicles close enough
            # to touch it (exact oriented-box overlap).
            close = (np.abs(ds) < (av_len + nearby.length) * 0.5 + 0.5) & (np.abs(dy) < COLLISION_DY_M)
            if close.any() and self._collisions_checked(av):
                heading = heading_deg(sign, av.speed, av.v_lat)
                idx = np.flatnonzero(close)
                hit = collision.overlaps((av.x, av.y, heading, av_len, av_wid), nearby.x[idx], nearby.y[idx],
                                         nearby.heading[idx], nearby.length[idx], nearby.width[idx])
                if hit.any():
                    i = int(idx[np.flatnonzero(hit)[0]])
                    self._record_collision(res, av, nearby, i, heading, t, traffic)
                    self.end = "collision"
                    return None
            lanes = seg.lanes_of(nearby.y)
        if seg is not self._seg:
            if self._seg is not None:
                self._renumber(av, self._seg, seg)
            self._seg = seg
        lane_now = seg.lane_at(av.y)
        if lane_now < 0:
            self.end = "off_road"
            return None
        if self.policy.sumo_driven and lane_now != av.lane and not av.changing:
            res.lane_changes += 1      # SUMO's own lane changes of a SUMO-driven AV
        av.lane = lane_now
        if self.paper is not None and hasattr(self.policy, "lon"):
            key = (lane_now, seg.n_lanes)
            lon = self._lane_lon.get(key)
            if lon is None:   # V_d = the lane's maximum
                lon = self._lane_lon[key] = replace(self.lon_params, desired_speed_mps=self.paper.desired_speed_mps(*key))
            self.policy.lon = lon
        n_lanes = seg.n_lanes
        if n_near:
            nb = Neighbours(ds_m=ds, dy_m=dy, rel_lane=np.where(lanes >= 0, lanes - lane_now, 99),
                            speed_mps=nearby.speed, length_m=nearby.length, width_m=nearby.width,
                            ids=nearby.ids)
        else:
            nb = NO_NEIGHBOURS
        front_x = av.x + sign * av_len * 0.5
        ego = Ego(speed_mps=av.speed, length_m=av_len, width_m=av_wid,
                  left_valid=self._lane_continues(seg, lane_now + 1, av.x),
                  right_valid=self._lane_continues(seg, lane_now - 1, av.x),
                  lane_remaining_m=self.road.lane_remaining_m(seg, lane_now, front_x),
                  left_remaining_m=self.road.lane_remaining_m(seg, lane_now + 1, front_x),
                  right_remaining_m=self.road.lane_remaining_m(seg, lane_now - 1, front_x))
        perc = perceive(ego, nb, sc.perception)
        self._track_front(perc, nearby, t)
        self._metrics_step(res, perc, av)
        traffic.observe(conn, av, self.road, nearby, av_len)
        if self.distance >= sc.episode.track_length_m:
            self.end = "track_length"
        elif t - self.t_start >= sc.episode.time_limit_s:
            self.end = "time_limit"
        elif not traffic.has_frame(self.k + 1):
            self.end = "data_end"
        if self.end:
            return None
        centre_lat = self.road.lateral(float(seg.lane_centre_y_m[lane_now]))
        state = EgoState(speed_mps=av.speed, lane_index=lane_now, n_lanes=n_lanes,
                         changing_lanes=av.changing, origin_lane=av.origin_lane, target_lane=av.target_lane,
                         lateral_offset_m=self.road.lateral(av.y) - centre_lat, time_s=t)
        self._obs = Observation(perc, state, seg, t)
        return self._obs

    def act(self, decision: Decision | None) -> None:
        """Execute ``decision`` (None for a SUMO-driven AV) over one step and advance SUMO."""
        conn, av, res, dt, sc = self.conn, self.av, self.res, self.dt, self.sc
        sign = self.road.sign
        if decision is not None:
            obs = self._obs
            seg, t, lane_now, n_lanes = obs.segment, obs.time_s, obs.ego.lane_index, obs.ego.n_lanes
            self._execute(decision, av, lane_now, n_lanes, t, res)
            self._keep_trace(t, decision, obs.perception, av)
            a = self.lon.step(decision.accel_mps2, av.speed, dt)
            target_y = float(seg.lane_centre_y_m[min(max(av.target_lane, 0), n_lanes - 1)])
            v_lat = self.lat.step(self.road.lateral(target_y) - self.road.lateral(av.y), dt)
            av.speed = max(av.speed + a * dt, 0.0)
            av.accel = a
            av.v_lat = v_lat
            av.x += sign * av.speed * dt
            av.y += sign * v_lat * dt
            if av.changing and abs(self.road.lateral(av.y) - self.road.lateral(target_y)) < sc.lateral.arrive_tolerance_m:
                av.changing = False
                av.origin_lane = av.target_lane
                av.manoeuvre_end_time = t
                if av.aborted:
                    av.aborted = False     # back where it started: no lane change
                else:
                    av.lc_end_time = t
                    res.lane_changes += 1
            res.max_abs_jerk_mps3 = max(res.max_abs_jerk_mps3, abs(a - self.prev_accel) / dt)
            self.prev_accel = a
            self._treadmill(av)
            self.distance += av.speed * dt
            self._push(conn, av)
        else:
            self.distance += av.speed * dt
            self._treadmill(av)
            if self._jumped:     # SUMO drives the AV: re-insert it at the entry, SUMO goes on
                self._jumped = False
                conn.vehicle.remove(AV_ID)
                self._insert_av(conn, av)
                self.traffic.unsubscribed()
        self.traffic.advance(conn, self.k)
        conn.simulationStep()
        self.k += 1
        res.steps += 1
        if self.on_step is not None:
            self.on_step(self, conn, self.traffic, av)
        if self.spec.mode != "replay" and not self.traffic.subscribed:
            self.traffic.subscribe(conn, self._reach)

    def _treadmill(self, av: AVState) -> None:
        """Re-enter at the start when the front nears the recorded window's end (see module doc).

        When no lane has a gap fit for its speed at the entry, the AV drives on and retries every
        step; within REENTRY_LAST_RESORT_M of the road's end any gap of ENTRY_GAP_M will do; if it
        reaches the end of the road first, the episode ends ('no_reentry')."""
        sign = self.road.sign
        if self.paper is not None:
            # The authors' blind re-entry: one lap back, same lane, lateral place and speed.
            if (av.x - self.window[0]) * sign >= self.paper.entry_m + self.paper.lap_m:
                av.x -= sign * self.paper.lap_m
                self._jumped = True
                self.res.extra["wraps"] = self.res.extra.get("wraps", 0) + 1
            return
        front = (av.x + sign * self.av_params.length_m / 2) * sign
        if front < self.wrap_front_x * sign:
            return
        last_resort = front >= self.road.x_end_m * sign - REENTRY_LAST_RESORT_M
        placed = self._place(self.conn, self.traffic, None, av.target_lane, av.speed, kinematic=not last_resort)
        if placed is not None:
            av.x, lane = placed
            av.y = float(self.road.segments[0].lane_centre_y_m[lane])
            av.lane = av.origin_lane = av.target_lane = lane
            self._seg = self.road.segments[0]
            av.changing = False
            av.v_lat = 0.0
            self.lat.reset()
            self._jumped = True
            self.res.extra["wraps"] = self.res.extra.get("wraps", 0) + 1
        elif front >= self.road.x_end_m * sign - 2.0:
            self.end = "no_reentry"

    def finish(self) -> EpisodeResult:
        """The episode's result row (and its explanation records, when asked)."""
        res, L = self.res, self.sc.episode.track_length_m
        res.end_reason = self.end or "stopped"
        res.distance_m = min(self.distance, L) if self.end == "track_length" else self.distance
        res.time_s = self.conn.simulation.getTime() - self.t_start
        res.mean_speed_mps = res.distance_m / res.time_s if res.time_s > 0 else 0.0
        res.handovers = self.traffic.handovers
        res.wall_s = _time.perf_counter() - self._wall0
        if self.spec.explain and self.spec.record_dir:
            self._write_records(res)
        return res

    # --- helpers -------------------------------------------------------------------------
    def _add_av(self, conn: Any, av: AVState) -> None:
        if AV_TYPE not in conn.vehicletype.getIDList():
            conn.vehicletype.copy("DEFAULT_VEHTYPE", AV_TYPE)
            conn.vehicletype.setLength(AV_TYPE, self.av_params.length_m)
            conn.vehicletype.setWidth(AV_TYPE, self.av_params.width_m)
            conn.vehicletype.setMaxSpeed(AV_TYPE, self.av_params.max_speed_mps)
            conn.vehicletype.setColor(AV_TYPE, (0, 200, 0, 255))
            conn.vehicletype.setMinGap(AV_TYPE, 0.0)
        self._insert_av(conn, av)
        if not self.policy.sumo_driven:
            self._push(conn, av)

    def _insert_av(self, conn: Any, av: AVState) -> None:
        """Add the AV to SUMO on the segment under it, with a route along the rest of the road."""
        seg = self.road.segment_at(av.x)
        route = f"__av_route_{seg.edge_id}"
        if route not in conn.route.getIDList():
            i = self.road.segments.index(seg)
            conn.route.add(route, [s.edge_id for s in self.road.segments[i:]])
        pos = abs(av.x + self.road.sign * self.av_params.length_m / 2 - seg.x_start_m)
        # av.lane is the lane in the segment it was last seen on; after a jump to another segment
        # (the paper protocol's blind re-entry) it is the lane under the AV there.
        lane = av.lane if 0 <= av.lane < seg.n_lanes else seg.lane_at(av.y)
        lane = min(max(lane, 0), seg.n_lanes - 1)
        conn.vehicle.add(AV_ID, route, typeID=AV_TYPE, depart="now",
                         departLane=str(lane), departPos=f"{pos:.3f}", departSpeed=f"{av.speed:.3f}")
        if not self.policy.sumo_driven:
            conn.vehicle.setSpeedMode(AV_ID, 0)
            conn.vehicle.setLaneChangeMode(AV_ID, 0)

    def _push(self, conn: Any, av: AVState) -> None:
        sign = self.road.sign
        heading = heading_deg(sign, av.speed, av.v_lat)
        h = math.radians(heading)
        half = self.av_params.length_m / 2
        fx, fy = av.x + half * math.sin(h), av.y + half * math.cos(h)
        seg = self.road.segment_at(av.x)
        if self._jumped:
            # A jump back along the lane (treadmill): after moveToXY or moveTo the AV is no
            # longer any follower's leader (measured, SUMO 1.28: getLeader skips it), so it is
            # removed and inserted again, then placed as usual.
            self._jumped = False
            conn.vehicle.remove(AV_ID)
            self._insert_av(conn, av)
            self.traffic.unsubscribed()
        conn.vehicle.moveToXY(AV_ID, seg.edge_id, max(av.lane, 0), fx, fy, heading, 2)
        conn.vehicle.setSpeed(AV_ID, av.speed)

    def _read_back(self, conn: Any, av: AVState) -> None:
        """The SUMO-driven AV's state from SUMO (kept as is until SUMO has inserted it)."""
        fx, fy = conn.vehicle.getPosition(AV_ID)
        if fx < -1e6:   # INVALID_DOUBLE_VALUE: added, not yet on the road
            return
        h = math.radians(conn.vehicle.getAngle(AV_ID))
        half = self.av_params.length_m / 2
        av.x, av.y = fx - half * math.sin(h), fy - half * math.cos(h)
        av.speed = conn.vehicle.getSpeed(AV_ID)
        av.v_lat = conn.vehicle.getLateralSpeed(AV_ID) if hasattr(conn.vehicle, "getLateralSpeed") else 0.0

    def _execute(self, decision: Any, av: AVState, lane_now: int, n_lanes: int, t: float,
                 res: EpisodeResult) -> None:
        execute_manoeuvre(decision, av, lane_now, n_lanes, t, res, self.sc.lateral.lane_change_cooldown_s)

    def _collisions_checked(self, av: AVState) -> bool:
        """Whether a box overlap counts here: always (strict); under the paper protocol only
        beyond ``collision_check_from_px`` from the road's upstream end."""
        if self.paper is None:
            return True
        return (av.x - self.window[0]) * self.road.sign > self.paper.collision_check_from_m

    def _metrics_step(self, res: EpisodeResult, perc: Perception, av: AVState) -> None:
        if perc.present[0]:
            gap = float(perc.gap_m[0])
            res.min_gap_m = min(res.min_gap_m, gap)
            if av.speed > MIN_HEADWAY_SPEED_MPS and gap > 0:
                res.min_thw_s = min(res.min_thw_s, gap / av.speed)
            closing = -float(perc.rel_speed_mps[0])
            if closing > 1e-6 and gap > 0:
                res.min_ttc_s = min(res.min_ttc_s, gap / closing)

    def _keep_trace(self, t: float, decision: Any, perc: Perception, av: AVState) -> None:
        """Keep this step's decision (raw; formatted only when a trace is written)."""
        item = (t, decision, perc, av.lane, av.target_lane, av.speed, av.x, av.y)
        self.trace.append(item)
        if self.spec.explain:
            self.records.append(item)

    @staticmethod
    def _format(item: tuple) -> dict[str, Any]:
        t, decision, perc, lane, target, speed, x, y = item
        entry: dict[str, Any] = {
            "t": round(t, 3), "lane_action": decision.lane_action, "phase": decision.phase,
            "accel_mps2": round(float(decision.accel_mps2), 3), "lane": lane, "target_lane": target,
            "speed_mps": round(speed, 3), "x": round(float(x), 2), "y": round(float(y), 2),
            "predicates": list(perc.true_predicates()),
            "scene": {sector: {"id": perc.vehicle_id(sector), "gap_m": round(float(perc.gap_m[i]), 2),
                               "rel_speed_mps": round(float(perc.rel_speed_mps[i]), 2)}
                      for i, sector in enumerate(SECTORS) if perc.present[i]},
        }
        if decision.explanation is not None:
            entry["explanation"] = str(decision.explanation)
            if hasattr(decision.explanation, "as_dict"):
                entry["decision"] = decision.explanation.as_dict()
        return entry

    def _lane_continues(self, seg: Any, lane: int, x: float) -> bool:
        """Lane ``lane`` of ``seg`` exists and still exists LANE_END_LOOKAHEAD_M downstream
        (a lane that ends soon, such as an auxiliary lane before a diverge, is not valid)."""
        if not 0 <= lane < seg.n_lanes:
            return False
        if len(self.road.segments) == 1:
            return True
        ahead = self.road.segment_at(x + self.road.sign * LANE_END_LOOKAHEAD_M)
        return ahead is seg or ahead.lane_at(float(seg.lane_centre_y_m[lane])) >= 0

    @staticmethod
    def _renumber(av: AVState, old: Any, new: Any) -> None:
        """Lane indices of the manoeuvre in the numbering of the next segment (same lateral place)."""
        def move(i: int) -> int:
            y = float(old.lane_centre_y_m[min(max(i, 0), old.n_lanes - 1)])
            return int(np.argmin(np.abs(new.lane_centre_y_m - y)))
        av.origin_lane, av.target_lane = move(av.origin_lane), move(av.target_lane)

    def _track_front(self, perc: Perception, nearby: Nearby, t: float) -> None:
        """Remember when the current leader became the leader, and whether it came from the side."""
        i = int(perc.index[0])
        fid = nearby.ids[i] if i >= 0 else None
        if fid != self._front_id:
            self._front_id = fid
            self._front_cut_in = fid is not None and fid in self._side_ids and perc.gap_m[0] <= self.sc.perception.safe_distance_m
            self._front_since = t
        idx = perc.index[_SIDE_SECTORS]
        self._side_ids = {nearby.ids[j] for j in idx.tolist() if j >= 0}

    def _record_collision(self, res: EpisodeResult, av: AVState, nearby: Nearby, i: int,
                          heading: float, t: float, traffic: Traffic) -> None:
        rec = collision.classify(
            ego=(av.x, av.y, heading, self.av_params.length_m, self.av_params.width_m),
            ego_speed_mps=av.speed, ego_lateral_speed_mps=av.v_lat, ego_changing_lanes=av.changing,
            time_since_lane_change_s=t - av.lc_end_time,
            other=(float(nearby.x[i]), float(nearby.y[i]), float(nearby.heading[i]),
                   float(nearby.length[i]), float(nearby.width[i])),
            other_speed_mps=float(nearby.speed[i]), other_lateral_speed_mps=float(self.road.sign * nearby.lateral_speed[i]),
            other_replayed=bool(nearby.replayed[i]))
        res.collided = True
        res.at_fault = bool(rec.at_fault)
        res.collision_class = rec.kind
        res.collision_with = nearby.ids[i] if nearby.ids else ""
        if (rec.kind == "into_leader" and res.collision_with == self._front_id and self._front_cut_in
                and t - self._front_since <= CUT_IN_WINDOW_S):
            # It changed lanes in front of the AV closer than C moments ago: its fault.
            res.collision_class, res.at_fault = "other_cut_in", False
        res.extra["collision"] = {"time_s": t, "with": res.collision_with, "class": res.collision_class,
                                  "at_fault": res.at_fault, "geometry": rec.as_dict() if hasattr(rec, "as_dict") else {},
                                  "trace": [self._format(x) for x in self.trace]}

    def _write_records(self, res: EpisodeResult) -> None:
        out = Path(self.spec.record_dir) / "explanations"
        out.mkdir(parents=True, exist_ok=True)
        name = (f"{self.spec.direction}_{section_key(self.spec.mode, self.protocol)}_{self.spec.policy}"
                f"_s{self.spec.seed}_e{self.spec.episode}.jsonl")
        tmp = out / (name + ".tmp")
        with open(tmp, "w", encoding="utf-8") as f:
            for item in self.records:
                f.write(json.dumps(self._format(item)) + "\n")
        tmp.replace(out / name)


def run_episode(spec: Any, gui: bool = False) -> EpisodeResult:
    """Run the episode ``spec`` (an ``EpisodeSpec``) in this process."""
    world = World.get(spec.scenario, spec.data_dir)
    scenario = protocol_scenario(world.scenario, getattr(spec, "protocol", "strict"))
    policy = make_policy(spec.policy, scenario, **dict(spec.policy_options))
    return Episode(world, spec, policy, gui=gui).run()
