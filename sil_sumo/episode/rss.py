"""RSS as an independent judge: the ad-rss library (Intel's C++ Responsibility-Sensitive Safety,
the one CARLA uses) evaluates the AV against its neighbours at every step (docs/rss.md).

Nothing of RSS is computed here: each step becomes an ad-rss ``WorldModel`` (one straight road
segment along the AV's direction of travel, every checked neighbour a ``SameDirection``
constellation with its occupied region and velocity) and ``RssCheck.calculateProperResponse``
gives, per neighbour, whether the longitudinal and the lateral (left / right) distances are
safe, whether the situation is dangerous, and the proper response: the AV's allowed
longitudinal and lateral acceleration ranges. The same ``RssCheck`` is used all episode long,
so its responses carry RSS's history (which distance was safe before the danger began).

Counted (``RSSObserver.finish``):

- ``rss_created``: a pair (AV, neighbour) went from safe at step k-1 to dangerous at step k,
  and the AV's own action caused it: with the AV's counterfactual state at k (it kept its
  step k-1 lateral position and its speed, no lateral or longitudinal action of its own) the
  pair would still be safe, while with the NEIGHBOUR's counterfactual state at k (same rule)
  and the AV's real one it is dangerous. The symmetric case counts in ``rss_other_created``;
  a transition that neither counterfactual explains alone (both, or neither) counts in neither.
- ``rss_violations``: steps at which the AV did not follow the proper response it was given:
  the response of step k restricts the acceleration the AV applies over the next step (read
  from step k+1's ``accel_mps2`` and lateral speed change). A component counts only when
  RSS asks for it (longitudinal ``BrakeMin``/``BrakeMinCorrect``, lateral ``BrakeMin``
  towards a side), once the pair has been dangerous for longer than the AV's response time
  rho (RSS's own definition: during rho the rear vehicle may still accelerate), and only while
  the AV still moves that way (longitudinally: faster than ``STOPPED_MPS``; laterally: towards
  the danger faster than ``LATERAL_AT_REST_MPS``). A violated component is held against each
  pair that asked for a response in it (``PairRecord.violated``): braking too little for a
  leader is not held against the follower.

``pair_record(vid)`` tells, for the pair with one neighbour, when its current dangerous period
began, what caused it and whether the AV violated the response in it: the episode stores it for
a collision (``extra['rss_collision']``), and the RSS responsibility of a collision is
``violated`` (RSS: the accident is the fault of whoever did not respond properly).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

from sil_sumo.core.params import RSSParams
from sil_sumo.episode.observers import StepInput, VehicleKinematics, along, per_km

#: Below this speed the AV is at a standstill: a longitudinal brake response is followed, m/s.
STOPPED_MPS = 0.1
#: A lateral speed towards the danger at or below this is no lateral movement, m/s.
LATERAL_AT_REST_MPS = 0.05
#: Margin of the synthetic road around the vehicles of one step: along it, and across it, m.
ROAD_MARGIN_LON_M = 10.0
ROAD_MARGIN_LAT_M = 1.0


def _ad() -> Any:
    """The ad-rss binding (imported on first use, its logger off)."""
    with warnings.catch_warnings():
        # The wheel registers its boost converters twice (ad_physics and ad_rss): harmless.
        warnings.simplefilter("ignore", RuntimeWarning)
        import ad_rss  # lazy: the RSS judge is opt-in (--rss); its binding loads a C++ library
    ad_rss.rss.core.setLogLevel("off")
    return ad_rss


@dataclass(frozen=True)
class PairState:
    """RSS's verdict on the AV against one neighbour at one step."""

    vid: str
    lon_safe: bool
    lat_left_safe: bool
    lat_right_safe: bool
    dangerous: bool
    lon_response: str             #: 'None', 'BrakeMin', 'BrakeMinCorrect'
    lat_left_response: str        #: 'None', 'BrakeMin'
    lat_right_response: str
    lon_distance_m: float         #: current longitudinal distance, m (ad-rss)
    lon_safe_distance_m: float    #: RSS's safe longitudinal distance, m (ad-rss)


@dataclass(frozen=True)
class StepVerdict:
    """RSS at one step: each checked pair, and the AV's proper response (acceleration ranges, m/s^2)."""

    pairs: tuple[PairState, ...]
    safe: bool
    lon_range_mps2: tuple[float, float]
    lat_left_range_mps2: tuple[float, float]     #: acceleration towards the AV's left
    lat_right_range_mps2: tuple[float, float]    #: acceleration towards the AV's right
    lon_response: str
    lat_left_response: str
    lat_right_response: str


@dataclass
class PairRecord:
    """One pair's current (or last) dangerous period."""

    dangerous: bool = False
    since_s: float = math.nan
    cause: str = ""               #: 'av', 'other', 'both', 'unknown' (dangerous when first seen)
    violated: bool = False        #: the AV left the proper response during it
    #: Which components of the response it left: 'lon', 'left', 'right' (lateral towards that side).
    components: set[str] = field(default_factory=set)

    def as_dict(self) -> dict[str, Any]:
        return {"dangerous": self.dangerous, "since_s": self.since_s, "cause": self.cause,
                "violated": self.violated, "components": sorted(self.components)}


def road_frame(av: VehicleKinematics) -> tuple[float, float]:
    """(cos, sin) of the road direction: +x or -x, whichever the AV drives along."""
    return (1.0, 0.0) if math.cos(av.heading_rad) >= 0 else (-1.0, 0.0)


class RSSJudge:
    """ad-rss on kinematic states: ``evaluate(av, neighbours)`` -> ``StepVerdict``."""

    def __init__(self, params: RSSParams | None = None) -> None:
        self.params = params or RSSParams()
        self.ad = _ad()
        self._check = self.ad.rss.core.RssCheck()
        self._time_index = 0
        self._ids: dict[str, int] = {}
        p = self.params
        self._ego_dyn = self._dynamics(p.ego_response_time_s)
        self._other_dyn = self._dynamics(p.other_response_time_s)
        self._state = self._state_template()

    def _dynamics(self, response_time_s: float) -> Any:
        P, p = self.ad.physics, self.params
        d = self.ad.rss.world.RssDynamics()
        d.alpha_lon.accel_max = P.Acceleration(p.accel_max_mps2)
        d.alpha_lon.brake_max = P.Acceleration(-p.brake_max_mps2)
        d.alpha_lon.brake_min = P.Acceleration(-p.brake_min_mps2)
        d.alpha_lon.brake_min_correct = P.Acceleration(-p.brake_min_correct_mps2)
        d.alpha_lat.accel_max = P.Acceleration(p.lat_accel_max_mps2)
        d.alpha_lat.brake_min = P.Acceleration(-p.lat_brake_min_mps2)
        d.lateral_fluctuation_margin = P.Distance(p.lateral_fluctuation_margin_m)
        d.response_time = P.Duration(response_time_s)
        # Settings of the unstructured checker (pedestrians, unstructured roads): never used on a
        # structured highway, but ad-rss refuses a model whose settings are not valid numbers.
        u = d.unstructured_settings
        u.pedestrian_turning_radius = P.Distance(2.0)
        u.drive_away_max_angle = P.Angle(2.4)
        u.vehicle_yaw_rate_change = P.AngularAcceleration(0.3)
        u.vehicle_min_radius = P.Distance(3.5)
        u.vehicle_trajectory_calculation_step = P.Duration(0.2)
        return d

    def _state_template(self) -> Any:
        """A valid ``ObjectState`` (zero yaw, rates and position, a car's size) for every object."""
        P = self.ad.physics
        st = self.ad.rss.world.ObjectState()
        st.dimension.length, st.dimension.width = P.Distance(4.5), P.Distance(1.8)
        st.speed_range.minimum = st.speed_range.maximum = P.Speed(0.0)
        st.yaw, st.yaw_rate, st.steering_angle = P.Angle(0.0), P.AngularVelocity(0.0), P.Angle(0.0)
        st.center_point.x, st.center_point.y = P.Distance(0.0), P.Distance(0.0)
        return st

    def reset(self) -> None:
        """Forget RSS's history (a jump of the AV)."""
        self._check = self.ad.rss.core.RssCheck()

    def selected(self, av: VehicleKinematics, neighbours: tuple[VehicleKinematics, ...]) -> list[VehicleKinematics]:
        """The neighbours RSS checks: within ``lanes_around`` lanes, ``range_m`` and, per lane, the
        nearest ahead, the nearest behind and those alongside (a farther one in the same lane is
        shielded by the nearer one)."""
        p = self.params
        best: dict[tuple[int, int], tuple[float, VehicleKinematics]] = {}
        out: list[VehicleKinematics] = []
        for n in neighbours:
            if n.lane < 0 or abs(n.lane - av.lane) > p.lanes_around:
                continue
            ds = along(av, n)
            gap = abs(ds) - (av.length_m + n.length_m) * 0.5
            if gap > p.range_m:
                continue
            if gap <= 0:
                out.append(n)
                continue
            key = (n.lane, 1 if ds > 0 else -1)
            if key not in best or gap < best[key][0]:
                best[key] = (gap, n)
        return out + [v for _, v in best.values()]

    def evaluate(self, av: VehicleKinematics, neighbours: list[VehicleKinematics],
                 history: bool = True) -> StepVerdict:
        """RSS's verdict on the AV against ``neighbours`` (all of them; see ``selected``). With
        ``history`` the episode's ``RssCheck`` is used (its time index advances); without, a
        fresh one (counterfactual states must not enter the history)."""
        ad = self.ad
        W, S, C = ad.rss.world, ad.rss.state, ad.rss.core
        cx, _ = road_frame(av)
        # Road frame: s along the AV's direction of travel, t to its left; ad-rss measures its
        # lateral coordinate from the left border rightwards and its lateral speed rightwards.
        frames = [self._frame(v, cx) for v in (av, *neighbours)]
        s0 = min(f[0] - f[2] for f in frames) - ROAD_MARGIN_LON_M
        s1 = max(f[0] + f[2] for f in frames) + ROAD_MARGIN_LON_M
        t0 = min(f[1] - f[3] for f in frames) - ROAD_MARGIN_LAT_M
        t1 = max(f[1] + f[3] for f in frames) + ROAD_MARGIN_LAT_M
        length, width = s1 - s0, t1 - t0
        road = W.RoadSegment()
        road.type = W.RoadSegmentType.Normal
        lane = W.LaneSegment()
        lane.id = 0
        P = ad.physics
        lane.length.minimum = lane.length.maximum = P.Distance(length)
        lane.width.minimum = lane.width.maximum = P.Distance(width)
        lane.driving_direction = W.LaneDrivingDirection.Positive
        road.lane_segments.append(lane)
        ego = self._object(0, W.ObjectType.EgoVehicle, av, frames[0], s0, t1, length, width)
        wm = W.WorldModel()
        if history:
            self._time_index += 1
        wm.time_index = self._time_index if history else 1
        wm.default_ego_vehicle_rss_dynamics = self._ego_dyn
        ids = []
        for n, f in zip(neighbours, frames[1:]):
            oid = self._ids.setdefault(n.vid, len(self._ids) + 1)
            ids.append(oid)
            c = W.Constellation()
            c.constellation_type = W.ConstellationType.SameDirection
            c.ego_vehicle = ego
            c.object = self._object(oid, W.ObjectType.OtherVehicle, n, f, s0, t1, length, width)
            c.ego_vehicle_rss_dynamics = self._ego_dyn
            c.object_rss_dynamics = self._other_dyn
            c.ego_vehicle_road.append(road)
            wm.constellations.append(c)
        check = self._check if history else C.RssCheck()
        sit, states, resp = C.RssSituationSnapshot(), S.RssStateSnapshot(), S.ProperResponse()
        if not check.calculateProperResponse(wm, sit, states, resp):
            raise RuntimeError(f"ad-rss refused the world model of AV {av} and {len(neighbours)} neighbour(s)")
        by_id = {oid: n.vid for oid, n in zip(ids, neighbours)}
        names = str   # an ad-rss enum prints as its value's name
        pairs = []
        for st in states.individual_responses:
            lon, left, right = st.longitudinal_state, st.lateral_state_left, st.lateral_state_right
            pairs.append(PairState(
                vid=by_id.get(int(st.object_id), str(st.object_id)), lon_safe=bool(lon.is_safe),
                lat_left_safe=bool(left.is_safe), lat_right_safe=bool(right.is_safe),
                dangerous=bool(S.isDangerous(st)), lon_response=names(lon.response),
                lat_left_response=names(left.response), lat_right_response=names(right.response),
                lon_distance_m=lon.rss_state_information.current_distance.toBaseType,
                lon_safe_distance_m=lon.rss_state_information.safe_distance.toBaseType))
        ar = resp.acceleration_restrictions
        rng = lambda r: (r.minimum.toBaseType, r.maximum.toBaseType)  # noqa: E731
        return StepVerdict(tuple(pairs), bool(resp.is_safe), rng(ar.longitudinal_range),
                           rng(ar.lateral_left_range), rng(ar.lateral_right_range),
                           names(resp.longitudinal_response), names(resp.lateral_response_left),
                           names(resp.lateral_response_right))

    @staticmethod
    def _frame(v: VehicleKinematics, cx: float) -> tuple[float, float, float, float, float, float]:
        """(s, t, half extent along, half extent across, speed along, speed to the left) in the
        road frame of direction ``cx`` (+1: +x, -1: -x)."""
        rel = v.heading_rad - (0.0 if cx > 0 else math.pi)
        c, s = abs(math.cos(rel)), abs(math.sin(rel))
        return (cx * v.x_m, cx * v.y_m, (v.length_m * c + v.width_m * s) * 0.5, (v.length_m * s + v.width_m * c) * 0.5,
                v.speed_mps * math.cos(rel), v.speed_mps * math.sin(rel))

    def _object(self, oid: int, kind: Any, v: VehicleKinematics, f: tuple, s0: float, t1: float,
                length: float, width: float) -> Any:
        P, W = self.ad.physics, self.ad.rss.world
        o = W.Object()
        o.object_id = oid
        o.object_type = kind
        vlon, vright = max(f[4], 0.0), -f[5]
        o.velocity.speed_lon_min = o.velocity.speed_lon_max = P.Speed(vlon)
        o.velocity.speed_lat_min = o.velocity.speed_lat_max = P.Speed(vright)
        r = W.OccupiedRegion()
        r.segment_id = 0
        r.lon_range.minimum = P.ParametricValue((f[0] - f[2] - s0) / length)
        r.lon_range.maximum = P.ParametricValue((f[0] + f[2] - s0) / length)
        r.lat_range.minimum = P.ParametricValue((t1 - (f[1] + f[3])) / width)
        r.lat_range.maximum = P.ParametricValue((t1 - (f[1] - f[3])) / width)
        o.occupied_regions.append(r)
        # The unstructured checker's state: unused on a structured road, but it must be valid
        # numbers; one template (a single copy) instead of nine attribute writes per object.
        o.state = self._state
        return o


def held(prev: VehicleKinematics, step_s: float) -> VehicleKinematics:
    """``prev`` carried over one step without an action of its own: its lateral position and
    speed kept, moved along the road at its speed (the counterfactual of ``RSSObserver``)."""
    cx, _ = road_frame(prev)
    return prev._replace(x_m=prev.x_m + cx * prev.speed_mps * step_s, heading_rad=0.0 if cx > 0 else math.pi,
                         accel_mps2=0.0)


@dataclass
class RSSObserver:
    """The per-step RSS judge (module docstring): a ``StepObserver``."""

    params: RSSParams = field(default_factory=RSSParams)
    checked_steps: int = 0
    dangerous_steps: int = 0
    created: int = 0
    other_created: int = 0
    violations: int = 0
    #: The last step's verdict (None before the first step with neighbours), for callers.
    last: StepVerdict | None = None

    def __post_init__(self) -> None:
        self.judge = RSSJudge(self.params)
        self.records: dict[str, PairRecord] = {}
        self._prev: StepInput | None = None
        self._prev_verdict: StepVerdict | None = None

    def observe(self, step: StepInput) -> None:
        av = step.av
        if not step.continuous:
            self.judge.reset()
            self._prev, self._prev_verdict = None, None
            self.records = {k: r for k, r in self.records.items() if not r.dangerous}
        prev, pv = self._prev, self._prev_verdict
        if prev is not None and pv is not None and not pv.safe:
            self._check_response(prev, step, pv)
        sel = self.judge.selected(av, step.neighbours)
        verdict = self.judge.evaluate(av, sel) if sel else None
        if verdict is not None:
            self.checked_steps += 1
            self.dangerous_steps += any(ps.dangerous for ps in verdict.pairs)
            before = {ps.vid: ps.dangerous for ps in pv.pairs} if pv is not None else {}
            prev_of = {n.vid: n for n in prev.neighbours} if prev is not None else {}
            for ps in verdict.pairs:
                rec = self.records.setdefault(ps.vid, PairRecord())
                if ps.dangerous and not rec.dangerous:
                    was = before.get(ps.vid)
                    if was is None and ps.vid in prev_of:   # not checked at k-1: judge it now
                        was = self._danger(prev.av, prev_of[ps.vid])
                    if was is False and ps.vid in prev_of:
                        cause = self._cause(prev, step, prev_of[ps.vid], next(n for n in sel if n.vid == ps.vid))
                    else:
                        cause = "unknown"
                    self.records[ps.vid] = PairRecord(True, step.time_s, cause, False)
                    self.created += cause == "av"
                    self.other_created += cause == "other"
                elif not ps.dangerous and rec.dangerous:
                    rec.dangerous = False
            seen = {ps.vid for ps in verdict.pairs}
            for vid, rec in self.records.items():
                if vid not in seen:
                    rec.dangerous = False
        self.last = verdict
        self._prev, self._prev_verdict = step, verdict

    def _danger(self, av: VehicleKinematics, other: VehicleKinematics) -> bool:
        """Whether the pair is dangerous, judged without RSS's history (a fresh ``RssCheck``)."""
        return any(ps.dangerous for ps in self.judge.evaluate(av, [other], history=False).pairs)

    def _cause(self, prev: StepInput, step: StepInput, other_prev: VehicleKinematics,
               other_now: VehicleKinematics) -> str:
        """Who made the pair dangerous at ``step``: 'av', 'other', 'both' (module docstring)."""
        dt = step.step_s
        av_held = held(prev.av, dt)
        other_held = held(other_prev, dt)
        danger = self._danger
        safe_without_av = not danger(av_held, other_now)
        danger_without_other = danger(step.av, other_held)
        if safe_without_av and danger_without_other:
            return "av"
        safe_without_other = not danger_without_other
        danger_without_av = not safe_without_av
        if safe_without_other and danger_without_av:
            return "other"
        return "both"

    def _check_response(self, prev: StepInput, step: StepInput, pv: StepVerdict) -> None:
        """Did the AV follow step k-1's proper response ``pv`` over the step to ``step``? The
        step's response is ad-rss's combined one; a violated component (longitudinal, lateral
        left, lateral right) is held against each pair that asked for a response in it."""
        p, av, dt = self.params, step.av, step.step_s
        tol = p.accel_tolerance_mps2
        due = [ps for ps in pv.pairs if ps.dangerous
               and prev.time_s - self.records.get(ps.vid, PairRecord()).since_s >= p.ego_response_time_s - 1e-9]
        if not due:
            return
        bad: set[str] = set()
        if pv.lon_response != "None" and av.speed_mps > STOPPED_MPS and math.isfinite(av.accel_mps2) \
                and av.accel_mps2 > pv.lon_range_mps2[1] + tol:
            bad.add("lon")
        cx, _ = road_frame(prev.av)
        lat_prev = RSSJudge._frame(prev.av, cx)[5]
        lat_now = RSSJudge._frame(av, cx)[5]
        a_left = (lat_now - lat_prev) / dt
        if pv.lat_left_response != "None" and lat_now > LATERAL_AT_REST_MPS and a_left > pv.lat_left_range_mps2[1] + tol:
            bad.add("left")
        if pv.lat_right_response != "None" and -lat_now > LATERAL_AT_REST_MPS \
                and -a_left > pv.lat_right_range_mps2[1] + tol:
            bad.add("right")
        if not bad:
            return
        self.violations += 1
        for ps in due:
            asked = {k for k, r in (("lon", ps.lon_response), ("left", ps.lat_left_response),
                                    ("right", ps.lat_right_response)) if r != "None"}
            if asked & bad:
                rec = self.records[ps.vid]
                rec.violated = True
                rec.components |= asked & bad

    def pair_record(self, vid: str) -> dict[str, Any]:
        """The pair with ``vid``'s current or last dangerous period (empty record: never dangerous)."""
        return self.records.get(vid, PairRecord()).as_dict()

    def finish(self, distance_m: float) -> dict[str, float | int]:
        return {"rss_checked_steps": self.checked_steps, "rss_dangerous_steps": self.dangerous_steps,
                "rss_created": self.created, "rss_created_per_km": per_km(self.created, distance_m),
                "rss_other_created": self.other_created, "rss_violations": self.violations,
                "rss_violations_per_km": per_km(self.violations, distance_m)}
