"""Running one ``Case``: scripted actors and SUMO background traffic around the AV (libsumo).

``ScriptedTraffic`` is the traffic of a case, with the interface the episode loop uses
(``nearby``, ``observe``, ``advance``, ``has_frame``, ``subscribe``): each step it fires the
maneuvers whose triggers hold, moves the scripted actors exactly along their speed and lateral
profiles (moveToXY, speed set), and reads the SUMO-driven vehicles from SUMO. ``CaseEpisode`` is
``Episode`` with the case's start instead of a recording's: the AV side (observe / act /
finish: perception, the policy, the manoeuvre executor, the controllers, the collision monitor)
is the highway episode's own code.
"""
from __future__ import annotations

import importlib
import math
import time as _time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import AV_ID, SCRIPTED_MODE
from sil_sumo.core.params import KMH
from sil_sumo.core.scenario import Scenario, load_scenario
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import Episode, EpisodeStart
from sil_sumo.episode.manoeuvre import AVMotion
from sil_sumo.episode.recorder import fcd_args
from sil_sumo.metrics import EpisodeResult, free_distance_m
from sil_sumo.policies import make_policy
from sil_sumo.sim.controllers import heading_deg
from sil_sumo.sim.demand import ENTRY_TYPE_SPEED_FACTOR
from sil_sumo.sim.replay import vehicle_calls
from sil_sumo.sim.road import Carriageway, read_carriageways
from sil_sumo.sim.session import Session
from sil_sumo.sim.traffic import NEARBY_LATERAL_M, VehiclesAround
from sil_sumo.suite.case import (
    Actor,
    Case,
    LaneChangeAction,
    LaneOffsetAction,
    SpeedAction,
    Trigger,
    transition,
    transition_duration_s,
)
from sil_sumo.suite.roads import TEMPLATE_OF_MODEL, VTYPES_FILE

#: Traffic mode recorded in a case's row (scripted actors, SUMO-driven background).
CASE_MODE = SCRIPTED_MODE
#: The episode ends when the AV's front is this close to the road's end, m.
ROAD_END_MARGIN_M = 50.0


@dataclass
class Kin:
    """A scripted actor's state along its carriageway: centre s, lateral (+ = left), speeds."""

    s: float
    lat: float
    speed: float
    v_lat: float = 0.0
    # The active speed transition: (t0, v0, v1, duration) or None; lateral: (t0, l0, l1, duration, shape).
    lon: tuple[float, float, float, float, str] | None = None
    lateral: tuple[float, float, float, float, str] | None = None
    lon_name: str = ""
    lat_name: str = ""


class ScriptedTraffic:
    """The traffic of one case (module docstring); ``handovers`` stays 0."""

    mode = CASE_MODE

    def __init__(self, case: Case, road: Carriageway, conn: Any, dt: float, av_length_m: float) -> None:
        self.case = case
        self.road = road
        self.conn = conn
        self.dt = dt
        self.case_av_length = av_length_m
        #: The ego's start (s, m; speed, m/s): triggers read it until the AV is observed.
        self.ego_s0 = float(case.ego.start.s_m or 0.0)
        self.ego_v0 = case.ego.start.speed_mps
        #: Simulation time of case time 0: the first step the AV drives (``CaseEpisode.start``), s.
        self.t0 = dt
        self.handovers = 0
        self.frame = 0
        self._subscribed = False
        self._last_frame = int(math.ceil(case.duration_s / dt)) + 1
        self.kin: dict[str, Kin] = {}
        self.actors = {a.id: a for a in case.actors}
        self.scripted = [a for a in case.actors if a.driver == "script"]
        self.fired: dict[str, float] = {}      # "actor/maneuver" -> when its condition first held
        self.started: set[str] = set()
        self.ended: set[str] = set()
        self.ended_at: dict[str, float] = {}   # "actor/maneuver" -> case time it ended, s
        self.sumo_ids: list[str] = []
        self._av: AVMotion | None = None
        self._prev_y: dict[str, float] = {}
        self._route = "__suite_route"

    # --- set-up ---------------------------------------------------------------------------
    def s_of(self, x: float) -> float:
        return (x - self.road.x_start_m) * self.road.sign

    def x_of(self, s: float) -> float:
        return self.road.x_start_m + self.road.sign * s

    def lane_lat(self, s: float, lane: int) -> float:
        """Lateral coordinate of lane ``lane``'s centre at ``s`` (+ = left), m."""
        seg = self.road.segment_at(self.x_of(s))
        if not 0 <= lane < seg.n_lanes:
            raise SilSumoError(f"case {self.case.id}: lane {lane} does not exist at s = {s:.0f} m "
                               f"({seg.n_lanes} lanes there)")
        return self.road.lateral(float(seg.lane_centre_y_m[lane]))

    def lane_of(self, s: float, lat: float) -> int:
        seg = self.road.segment_at(self.x_of(s))
        return seg.lane_at(self.road.sign * lat)

    def begin(self, conn: Any, ego_s: float) -> None:
        """Add every actor and background vehicle (placed before the first step)."""
        conn.route.add(self._route, [s.edge_id for s in self.road.segments])
        rng = np.random.default_rng([int(self.case.seed), int(self.case.index), 21])
        for a in self.case.actors:
            st = a.start
            s = st.s_m if st.s_m is not None else ego_s + float(st.ds_m or 0.0)
            lat = self.lane_lat(s, st.lane) + st.offset_m
            self._add(conn, a.id, a.length_m, a.width_m, a.vclass, a.car_follow_model, a.tau_s, a.decel_mps2,
                      s, st.lane, st.speed_mps, a.desired_speed_mps, a.driver == "script",
                      a.action_step_s, a.emergency_decel_mps2)
            if a.driver == "script":
                self.kin[a.id] = Kin(s=s, lat=lat, speed=st.speed_mps)
                self._push(a, self.kin[a.id])
            else:
                self.sumo_ids.append(a.id)
                if a.lane_change_mode >= 0:
                    conn.vehicle.setLaneChangeMode(a.id, a.lane_change_mode)
        for k, bg in enumerate(self.case.background):
            for i in range(bg.count):
                s = bg.s_from_m - i * bg.spacing_m + (rng.uniform(-bg.jitter_m, bg.jitter_m) if bg.jitter_m else 0.0)
                if s < bg.length_m:
                    break
                vid = f"bg{k}_{i}"
                self._add(conn, vid, bg.length_m, bg.width_m, "passenger", bg.car_follow_model, bg.tau_s, 4.5,
                          s, bg.lane, bg.speed_mps, bg.desired_speed_mps, False)
                self.sumo_ids.append(vid)

    def _add(self, conn: Any, vid: str, length: float, width: float, vclass: str, model: str, tau: float,
             decel: float, s: float, lane: int, speed: float, desired: float | None, scripted: bool,
             action_step_s: float = 0.0, emergency_decel_mps2: float = 0.0) -> None:
        vt = conn.vehicletype
        tid = f"t_{vid}"
        template = TEMPLATE_OF_MODEL.get(model)
        if template is None:
            raise SilSumoError(f"case {self.case.id}: {vid}: unknown car_follow_model {model!r} "
                               f"(known: {', '.join(TEMPLATE_OF_MODEL)})")
        vt.copy(template, tid)
        vt.setLength(tid, length)
        vt.setWidth(tid, width)
        vt.setVehicleClass(tid, vclass)
        vt.setTau(tid, tau)
        vt.setDecel(tid, decel)
        vt.setMaxSpeed(tid, 70.0)
        vt.setSpeedFactor(tid, ENTRY_TYPE_SPEED_FACTOR)   # any entry speed; set per vehicle below
        if action_step_s > 0:
            vt.setActionStepLength(tid, action_step_s, True)
        if emergency_decel_mps2 > 0:
            vt.setEmergencyDecel(tid, emergency_decel_mps2)
        seg = self.road.segment_at(self.x_of(s))
        i = self.road.segments.index(seg)
        route = self._route if i == 0 else f"{self._route}_{i}"
        if i and route not in conn.route.getIDList():
            conn.route.add(route, [g.edge_id for g in self.road.segments[i:]])
        pos = abs(self.x_of(s) + self.road.sign * length / 2 - seg.x_start_m)
        conn.vehicle.add(vid, route, typeID=tid, depart="now", departLane=str(lane),
                         departPos=f"{pos:.3f}", departSpeed=f"{max(speed, 0.0):.3f}")
        if scripted:
            conn.vehicle.setSpeedMode(vid, 0)
            conn.vehicle.setLaneChangeMode(vid, 0)
        else:
            limit = conn.lane.getMaxSpeed(seg.lane_ids[min(lane, seg.n_lanes - 1)])
            conn.vehicle.setSpeedFactor(vid, (desired / max(limit, 1.0)) if desired is not None else 1.0)

    # --- per step -------------------------------------------------------------------------
    def has_frame(self, frame: int) -> bool:
        """Whether the case goes on to ``frame``: within its duration, and before its stop trigger."""
        if self.case.stop_after:
            end = self.ended_at.get(self.case.stop_after)
            if end is not None and frame * self.dt - self.t0 >= end + self.case.stop_delay_s:
                return False
        return frame <= self._last_frame

    def _end(self, key: str, t: float) -> None:
        """Maneuver ``key`` ('actor/maneuver') has ended at case time ``t``."""
        self.ended.add(key)
        self.ended_at.setdefault(key, t)

    def after_first_step(self, conn: Any) -> None:
        """Nothing to do after the first step (the interface of ``Traffic``)."""

    def observe(self, conn: Any, av: AVMotion, road: Any, nearby: VehiclesAround, av_length_m: float) -> None:
        """Remember the AV's state: the triggers of the next ``advance`` read it."""
        self._av = av

    def advance(self, conn: Any, step: int) -> None:
        """Before the simulation step ``step -> step + 1``: fire triggers, move the scripted actors."""
        self.frame = step + 1
        t = step * self.dt - self.t0
        for a in self.case.actors:
            for m in a.maneuvers:
                key = f"{a.id}/{m.name}"
                if key in self.started:
                    continue
                if key not in self.fired and self._holds(a, m.trigger, t):
                    self.fired[key] = t
                if key in self.fired and t >= self.fired[key] + m.trigger.delay_s:
                    self.started.add(key)
                    self._start(conn, a, m.name, m.action, t)
        dt = self.dt
        for a in self.scripted:
            k = self.kin[a.id]
            v_old = k.speed
            if k.lon is not None:
                t0, v0, v1, dur, shape = k.lon
                u = 1.0 if dur <= 0 else (t + dt - t0) / dur
                k.speed = v0 + (v1 - v0) * transition(shape, u)
                if u >= 1.0:
                    k.lon = None
                    self._end(f"{a.id}/{k.lon_name}", t + dt)
            k.speed = max(k.speed, 0.0)
            k.s += 0.5 * (v_old + k.speed) * dt
            if k.lateral is not None:
                t0, l0, l1, dur, shape = k.lateral
                u = 1.0 if dur <= 0 else (t + dt - t0) / dur
                lat = l0 + (l1 - l0) * transition(shape, u)
                k.v_lat = (lat - k.lat) / dt
                k.lat = lat
                if u >= 1.0:
                    k.lateral = None
                    k.v_lat = 0.0
                    self._end(f"{a.id}/{k.lat_name}", t + dt)
            self._push(a, k)

    def _gap(self, a: Actor, of: str) -> tuple[float, float, float]:
        """(bumper gap m, speed of the rear one m/s, closing speed m/s) between ``a`` and ``of``."""
        s_a, v_a = self._state(a.id)
        s_o, v_o = self._state(of)
        l_o = self.case_av_length if of == "ego" else self.actors[of].length_m
        gap = abs(s_a - s_o) - (a.length_m + l_o) / 2
        rear_v, front_v = (v_a, v_o) if s_a < s_o else (v_o, v_a)
        return gap, rear_v, rear_v - front_v

    def _state(self, who: str) -> tuple[float, float]:
        if who == "ego":
            av = self._av
            return (self.s_of(av.x), av.speed) if av is not None else (self.ego_s0, self.ego_v0)
        k = self.kin.get(who)
        if k is not None:
            return k.s, k.speed
        fx, fy = self.conn.vehicle.getPosition(who)
        if self.road.frame is not None:
            fx, _, _ = self.road.from_world(fx, fy, self.conn.vehicle.getAngle(who))
        return self.s_of(fx) - self.actors[who].length_m / 2, self.conn.vehicle.getSpeed(who)

    def _holds(self, a: Actor, tr: Trigger, t: float) -> bool:
        kind = tr.kind
        if kind == "start":
            return True
        if kind == "time":
            return t >= tr.value
        if kind == "after":
            return f"{a.id}/{tr.maneuver}" in self.ended
        gap, rear_v, closing = self._gap(a, tr.of)
        if kind == "distance":
            x = gap
        elif kind == "headway":
            x = gap / rear_v if rear_v > 0.1 else math.inf
        elif kind == "ttc":
            x = gap / closing if closing > 1e-6 else math.inf
        else:
            raise SilSumoError(f"case {self.case.id}: {a.id}: unknown trigger kind {kind!r}")
        return x < tr.value if tr.rule == "lt" else x > tr.value

    def _start(self, conn: Any, a: Actor, name: str, action: Any, t: float) -> None:
        """Begin ``action`` of actor ``a`` at case time ``t``."""
        k = self.kin.get(a.id)
        speed = k.speed if k is not None else conn.vehicle.getSpeed(a.id)
        if isinstance(action, SpeedAction):
            if action.target_mps is not None:
                v1 = action.target_mps
            else:
                v1 = self._state(action.relative_to)[1] + action.delta_mps
            v1 = max(v1, 0.0)
            dur = 0.0 if action.shape == "step" else transition_duration_s(action.dimension, action.value,
                                                                            v1 - speed, speed)
            if k is not None:
                k.lon, k.lon_name = (t, speed, v1, dur, action.shape), name
            else:
                if dur <= 0:
                    conn.vehicle.setSpeed(a.id, v1)
                else:
                    conn.vehicle.slowDown(a.id, v1, dur)
                self._end(f"{a.id}/{name}", t)
            return
        if k is None:
            if isinstance(action, LaneChangeAction):
                lane = conn.vehicle.getLaneIndex(a.id)
                target = self._lane_target(a.id, lane, action)
                conn.vehicle.changeLane(a.id, target, max(action.value, 1.0) if action.dimension == "time" else 3.0)
                self._end(f"{a.id}/{name}", t)
                return
            raise SilSumoError(f"case {self.case.id}: {a.id}: a SUMO-driven actor takes no {type(action).__name__}")
        lane = self.lane_of(k.s, k.lat)
        if isinstance(action, LaneChangeAction):
            target = self._lane_target(a.id, lane, action)
            l1 = self.lane_lat(k.s, target) + action.target_offset_m
        elif isinstance(action, LaneOffsetAction):
            l1 = self.lane_lat(k.s, lane) + action.offset_m
        else:
            raise SilSumoError(f"case {self.case.id}: {a.id}: unknown action {type(action).__name__}")
        dur = 0.0 if action.shape == "step" else transition_duration_s(action.dimension, action.value,
                                                                        l1 - k.lat, k.speed)
        k.lateral, k.lat_name = (t, k.lat, l1, dur, action.shape), name

    def _lane_target(self, who: str, lane: int, action: LaneChangeAction) -> int:
        """The lane index a lane change of ``who`` (now in ``lane``) goes to."""
        if action.relative_to:
            ref = action.relative_to
            if ref == "ego":
                base = self._av.lane if self._av is not None else self.case.ego.start.lane
            elif ref in self.kin:
                base = self.lane_of(self.kin[ref].s, self.kin[ref].lat)
            else:
                base = self.conn.vehicle.getLaneIndex(ref)
            return base + action.target_lane
        return lane + action.target_lane if action.relative else action.target_lane

    def _push(self, a: Actor, k: Kin) -> None:
        """Put a scripted actor at its state in SUMO (front bumper, heading, speed)."""
        sign = self.road.sign
        x, y = self.x_of(k.s), sign * k.lat
        h = heading_deg(sign, k.speed, k.v_lat)
        seg = self.road.segment_at(x)
        lane = seg.lane_at(y)
        if self.road.frame is not None:   # a curved road: along its lanes (sil_sumo.sim.road)
            x, y, h = self.road.to_world(x, y, h)
        hr = math.radians(h)
        fx, fy = x + a.length_m / 2 * math.sin(hr), y + a.length_m / 2 * math.cos(hr)
        self.conn.vehicle.moveToXY(a.id, seg.edge_id, max(lane, 0), fx, fy, h, self.road.keep_route)
        self.conn.vehicle.setSpeed(a.id, k.speed)

    # --- neighbours -------------------------------------------------------------------------
    def nearby(self, conn: Any, x: float, y: float, radius_m: float, road: Any = None,
               around_av: bool = True) -> VehiclesAround:
        """Scripted actors from their exact state, SUMO-driven vehicles from SUMO (lateral speed
        from the centre's move over the last step, as ``Traffic._lateral_speed``)."""
        sign = self.road.sign
        ids, xs, ys, hs, sp, vl, ln, wd, rep = [], [], [], [], [], [], [], [], []
        for a in self.scripted:
            k = self.kin[a.id]
            cx, cy = self.x_of(k.s), sign * k.lat
            if abs(cx - x) > radius_m or abs(cy - y) > NEARBY_LATERAL_M:
                continue
            ids.append(a.id); xs.append(cx); ys.append(cy); hs.append(heading_deg(sign, k.speed, k.v_lat))
            sp.append(k.speed); vl.append(sign * k.v_lat); ln.append(a.length_m); wd.append(a.width_m); rep.append(True)
        v = conn.vehicle
        now: dict[str, float] = {}
        for vid in self.sumo_ids:
            try:
                fx, fy = v.getPosition(vid)
            except Exception:  # noqa: BLE001 - left the simulation
                continue
            if fx < -1e6:
                continue   # added, not yet inserted
            h = math.radians(v.getAngle(vid))
            L = v.getLength(vid)
            cx, cy = fx - 0.5 * L * math.sin(h), fy - 0.5 * L * math.cos(h)
            if self.road.frame is not None:
                cx, cy, hd = self.road.from_world(cx, cy, math.degrees(h))
                h = math.radians(hd)
            now[vid] = cy
            if abs(cx - x) > radius_m or abs(cy - y) > NEARBY_LATERAL_M:
                continue
            speed = v.getSpeed(vid)
            prev = self._prev_y.get(vid)
            lat_v = (cy - prev) / self.dt if prev is not None else speed * math.cos(h)
            ids.append(vid); xs.append(cx); ys.append(cy); hs.append(math.degrees(h)); sp.append(speed)
            vl.append(lat_v); ln.append(L); wd.append(v.getWidth(vid)); rep.append(False)
        self._prev_y = now
        if not ids:
            return VehiclesAround.empty()
        f = lambda a: np.asarray(a, float)  # noqa: E731
        return VehiclesAround(ids=tuple(ids), x=f(xs), y=f(ys), heading=f(hs), speed=f(sp), lateral_speed=f(vl),
                      length=f(ln), width=f(wd), replayed=np.asarray(rep, bool))

    @property
    def subscribed(self) -> bool:
        return True   # no context subscription: a case has few vehicles, read one by one

    def subscribe(self, conn: Any, radius_m: float) -> None:
        """Nothing to subscribe (see ``subscribed``)."""

    def unsubscribed(self) -> None:
        """The AV is never re-inserted in a case."""


class CaseWorld:
    """What one worker process keeps across cases: its SUMO session and the roads read."""

    _session: Session | None = None
    _roads: dict[str, dict[str, Carriageway]] = {}

    @classmethod
    def road(cls, net_file: str) -> dict[str, Carriageway]:
        if net_file not in cls._roads:
            cls._roads[net_file] = read_carriageways(net_file, curved=True)
        return cls._roads[net_file]

    @classmethod
    def start(cls, case: Case, gui: bool, extra: list[str]) -> Any:
        """SUMO on the case's network (a reload of this process's session when it can)."""
        net = Path(case.road.net_file)
        inputs = ["-n", str(net), "--additional-files", str(net.parent / VTYPES_FILE)]
        args = ["--begin", "0", "--insertion-checks", "none", *extra]
        s = cls._session
        if s is None or gui or s.gui:
            if s is not None:
                s.close()
            cls._session = s = Session(None, case.step_s, seed=case.seed, gui=gui, extra=args, inputs=inputs)
        else:
            s.inputs = inputs
            s.reload(case.seed, extra=args)
        return s.conn


def case_scenario(case: Case) -> Scenario:
    """The AV parameter set of ``case``: its scenario's, with V_d = the ego's desired speed, the
    time limit = the case's duration and the track = the road ahead of the ego."""
    base = load_scenario(case.av_scenario)
    road = CaseWorld.road(case.road.net_file)[case.road.direction]
    track = road.length_m - (case.ego.start.s_m or 0.0) - ROAD_END_MARGIN_M
    ep = replace(base.episode, time_limit_s=case.duration_s, track_length_m=max(track, 1.0),
                 directions=(case.road.direction,))
    lon = replace(base.longitudinal, desired_speed_mps=case.ego.desired_speed_mps)
    return replace(base, episode=ep, longitudinal=lon)


class CaseEpisode(Episode):
    """``Episode`` on a case: its own start; observe / act / finish are the highway loop's."""

    def __init__(self, case: Case, spec: EpisodeSpec, policy: Any, scenario: Scenario, gui: bool = False) -> None:
        self.case = case
        road = CaseWorld.road(case.road.net_file)[case.road.direction]
        self.init_av_side(None, spec, policy, scenario, road, case.step_s, None, road.x_start_m, gui)

    def start(self) -> Any:
        case, spec = self.case, self.spec
        self._wall0 = _time.perf_counter()
        self.synthetic = True
        self.conn = conn = CaseWorld.start(case, self.gui, fcd_args(spec, self.protocol))
        self._move_av, self._set_av_speed = vehicle_calls(conn, "moveToXY", "setSpeed")
        self.traffic = traffic = ScriptedTraffic(case, self.road, conn, self.dt, self.av_params.length_m)
        st = case.ego.start
        s0 = traffic.ego_s0
        traffic.begin(conn, s0)
        conn.simulationStep()
        self.k = 1
        self.policy.reset(int(np.random.default_rng([int(case.seed), int(case.index), 5]).integers(0, 2**31 - 1)))
        lane = st.lane
        y = self.road.sign * (traffic.lane_lat(s0, lane) + st.offset_m)
        self.av = av = AVMotion(x=traffic.x_of(s0), y=y, speed=st.speed_mps, v_lat=0.0, accel=0.0, lane=lane,
                               origin_lane=lane, target_lane=lane, changing=False)
        self.started = EpisodeStart(0.0, lane, st.speed_mps, "critical")
        self.place_av(conn, av)
        if self.policy.sumo_driven:
            # SUMO drives the AV ('idm'): its desired speed is the case's V_d, not the lane's limit
            conn.vehicle.setMaxSpeed(AV_ID, case.ego.desired_speed_mps)
        return self.observe()

    def _treadmill(self, av: AVMotion) -> None:
        """No treadmill: a case's road is long enough for its duration."""

    def finish(self) -> EpisodeResult:
        res = super().finish()
        free = free_distance_m(self.case.ego.start.speed_mps, res.time_s, self.case.ego.desired_speed_mps,
                               self.lon_params)
        res.extra["case"] = {"id": self.case.id, "family": self.case.family, "params": dict(self.case.params)}
        res.extra["free_distance_m"] = free
        res.extra["progress"] = res.distance_m / free if free > 0 else 1.0
        res.extra["desired_speed_kmh"] = self.case.ego.desired_speed_mps / KMH
        return res


def case_spec(case: Case, policy: str, **kw: Any) -> EpisodeSpec:
    """The ``EpisodeSpec`` (row key) of ``case`` with ``policy``: scenario 'SUITE/FAMILY',
    mode 'scripted', seed = the case's seed, episode = its index in the family."""
    return EpisodeSpec(f"{case.suite}/{case.family}", case.road.direction, CASE_MODE, policy, int(case.seed),
                       int(case.index), **kw)


def run_case(case: Case, policy: str, spec: EpisodeSpec | None = None, gui: bool = False,
             options: dict[str, Any] | None = None) -> EpisodeResult:
    """Run ``case`` with the policy named ``policy`` in this process; its result row."""
    spec = spec or case_spec(case, policy, policy_options=tuple(sorted((options or {}).items())))
    sc = case_scenario(case)
    pol = make_policy(policy, sc, **dict(spec.policy_options))
    return CaseEpisode(case, spec, pol, sc, gui=gui).run()


#: Suite name -> the module whose ``case_for_spec(family, index, inputs, seed)`` rebuilds a case
#: from its row (a suite adds itself here).
SUITES: dict[str, str] = {"critical": "sil_sumo.suite.critical", "alks": "sil_sumo.suite.alks"}


def case_for(spec: EpisodeSpec) -> Case:
    """The case of a suite row's spec (scenario 'SUITE/FAMILY', episode = the case index)."""
    suite, _, family = spec.scenario.partition("/")
    if suite not in SUITES or not family:
        raise SilSumoError(f"{spec.scenario!r} is no suite case (suites: {', '.join(SUITES)})")
    return importlib.import_module(SUITES[suite]).case_for_spec(family, spec.episode, dict(spec.inputs), spec.seed)


def run_spec(spec: EpisodeSpec) -> EpisodeResult:
    """Run the suite case of ``spec`` (the batch runner of the suites: workers import it)."""
    return run_case(case_for(spec), spec.policy, spec=spec)
