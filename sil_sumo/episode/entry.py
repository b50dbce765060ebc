"""Where the AV enters the road: the start, the treadmill's re-entries, and its SUMO vehicle.

Strict protocol: the AV enters at a random recorded time, in a random lane, at the first free
gap downstream of the recorded window's upstream end (a gap it can enter at its speed, see
``Entry.free_x``), and re-enters the same way when its front nears the window's downstream end
(the treadmill), while the recording's time runs on. Paper protocol: frame 1, 15 px from the
upstream end, no gap check, and blind re-entry one lap back after each lap.

A jump back along the lane needs the AV removed from SUMO and inserted again
(``reinsert_av``): after moveToXY or moveTo the AV is no longer any follower's leader
(measured, SUMO 1.28: getLeader skips it).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from sil_sumo.core.errors import NoEntryGapError
from sil_sumo.core.names import AV_ID
from sil_sumo.core.params import AVParams, PaperProtocolParams, RegimeParams
from sil_sumo.core.scenario import EpisodeParams, Scenario
from sil_sumo.episode.manoeuvre import AVMotion
from sil_sumo.sim.road import Carriageway
from sil_sumo.sim.session import NO_CHECKS_MODE
from sil_sumo.sim.traffic import Traffic, TrafficData, VehiclesAround

#: SUMO vehicle type of the AV (a copy of DEFAULT_VEHTYPE with the AV's size).
AV_TYPE = "av"
#: Longitudinal gap the AV needs to the vehicles before and behind it at (re-)entry, m.
ENTRY_GAP_M = 15.0
#: Within this distance of the road's end a re-entry takes any gap of ENTRY_GAP_M, m.
REENTRY_LAST_RESORT_M = 12.0
#: Comfortable deceleration assumed when judging an entry gap at the AV's speed, m/s^2.
ENTRY_DECEL_MPS2 = 3.0
#: Where the entry search looks for a free gap, m beyond the entry point.
ENTRY_SEARCH_M = 120.0
#: Start speeds tried, as fractions of the drawn one, when no lane has room at it (congestion).
START_SPEED_FACTORS: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)

#: What ``Entry.wrap`` did: nothing, a blind lap back (paper), a placed re-entry, or the end.
NO_WRAP, BLIND_WRAP, PLACED_WRAP, NO_REENTRY = "", "blind", "placed", "no_reentry"


def start_time(rng: np.random.Generator, duration_s: float, ep: EpisodeParams, dt_s: float) -> float:
    """A random start time in the recording (strict protocol), on the step grid, s."""
    lo = ep.start_time_min_s
    hi = duration_s - ep.time_limit_s
    if hi <= lo:
        hi = max(lo, duration_s * 0.5)
        lo = min(lo, hi)
    t = rng.uniform(lo, hi)
    return round(t / dt_s) * dt_s


class Entry:
    """Entry and re-entry places on one carriageway for one episode's scenario and protocol."""

    def __init__(self, road: Carriageway, data: TrafficData, direction: str, sc: Scenario,
                 paper: PaperProtocolParams | None) -> None:
        self.road = road
        self.sc = sc
        self.av_params: AVParams = sc.av
        self.paper = paper
        # Enter inside the recorded window (vehicles appear at its upstream end) and wrap before
        # its downstream end (where they vanish), each with the scenario's margin.
        sign = road.sign
        appear, vanish = data.window_x_m.get(direction, (road.x_start_m, road.x_end_m))
        appear = max(appear * sign, road.x_start_m * sign) * sign
        vanish = min(vanish * sign, road.x_end_m * sign) * sign
        self.entry_front_x = appear + sign * (sc.episode.entry_margin_m + sc.av.length_m)
        self.wrap_front_x = vanish - sign * sc.episode.exit_margin_m
        #: The recorded window (x where vehicles appear, where they vanish): the regime's road,
        #: and the paper protocol's road (its x = 0 px is where vehicles appear).
        self.window = (appear, vanish)
        #: Paper protocol: where the AV's centre enters each lap, and that segment.
        self.paper_entry_x = appear + sign * (paper.entry_m if paper is not None else 0.0)
        self.entry_seg = road.segment_at(self.paper_entry_x) if paper is not None else road.segments[0]

    def free_x(self, nearby: VehiclesAround, lane: int, x0: float, speed: float,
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
            # Every vehicle whose body reaches into the lane, not only those centred in it.
            rows, rel = seg.body_lanes(lane, nearby.y, nearby.width, self.sc.perception.body_overlap_m)
            m = rel == 0 if rows is None else rows[rel == 0]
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

    def place(self, conn: Any, traffic: Traffic, rng: np.random.Generator | None, lane: int | None,
              speed: float, kinematic: bool = True) -> tuple[float, int] | None:
        """Entry x (centre) and lane at the start of the carriageway with a free gap: ``lane``
        first, then the others (in random order with ``rng``); None when no lane has room."""
        seg = self.road.segments[0]
        x0 = self.entry_front_x - self.road.sign * self.av_params.length_m / 2
        nearby = traffic.nearby(conn, x0 + self.road.sign * ENTRY_SEARCH_M / 2,
                                float(np.mean(seg.lane_centre_y_m)), ENTRY_SEARCH_M, self.road,
                                around_av=False)
        lanes = list(range(len(seg.lane_ids)))
        order = ([lane] if lane is not None else []) + ([int(l) for l in rng.permutation(lanes)] if rng is not None else lanes)
        for ln in dict.fromkeys(order):
            x = self.free_x(nearby, ln, x0, speed, kinematic)
            if x is not None:
                return x, ln
        return None

    def first_place(self, conn: Any, traffic: Traffic, rng: np.random.Generator, lane0: int,
                    v0: float, t0_s: float) -> tuple[float, int, float]:
        """The AV's first place and speed: (centre x, lane, speed). Paper protocol: 15 px
        downstream of where the recorded vehicles appear, no gap check; strict: a free gap at
        the drawn speed, lowered (START_SPEED_FACTORS) if no lane has room at it."""
        if self.paper is not None:
            return self.paper_entry_x, lane0, v0
        for factor in START_SPEED_FACTORS:
            placed = self.place(conn, traffic, rng, lane0, v0 * factor)
            if placed is not None:
                return placed[0], placed[1], v0 * factor
        raise NoEntryGapError(f"no free entry gap at t={t0_s:.2f} s in any lane")

    def wrap(self, av: AVMotion, conn: Any, traffic: Traffic) -> str:
        """Re-enter at the start when the front nears the recorded window's end (see module doc).

        When no lane has a gap fit for its speed at the entry, the AV drives on and retries every
        step; within REENTRY_LAST_RESORT_M of the road's end any gap of ENTRY_GAP_M will do; if it
        reaches the end of the road first, the episode ends (NO_REENTRY). Returns what it did."""
        sign = self.road.sign
        if self.paper is not None:
            # The authors' blind re-entry: one lap back, same lane, lateral place and speed.
            if (av.x - self.window[0]) * sign >= self.paper.entry_m + self.paper.lap_m:
                av.x -= sign * self.paper.lap_m
                return BLIND_WRAP
            return NO_WRAP
        front = (av.x + sign * self.av_params.length_m / 2) * sign
        if front < self.wrap_front_x * sign:
            return NO_WRAP
        last_resort = front >= self.road.x_end_m * sign - REENTRY_LAST_RESORT_M
        placed = self.place(conn, traffic, None, av.target_lane, av.speed, kinematic=not last_resort)
        if placed is not None:
            av.x, lane = placed
            av.y = float(self.road.segments[0].lane_centre_y_m[lane])
            av.lane = av.origin_lane = av.target_lane = lane
            av.changing = False
            av.v_lat = 0.0
            return PLACED_WRAP
        if front >= self.road.x_end_m * sign - 2.0:
            return NO_REENTRY
        return NO_WRAP


def add_av(conn: Any, road: Carriageway, av: AVMotion, p: AVParams, sumo_driven: bool) -> None:
    """Create the AV's vehicle type (once per SUMO run) and insert the AV."""
    if AV_TYPE not in conn.vehicletype.getIDList():
        conn.vehicletype.copy("DEFAULT_VEHTYPE", AV_TYPE)
        conn.vehicletype.setLength(AV_TYPE, p.length_m)
        conn.vehicletype.setWidth(AV_TYPE, p.width_m)
        conn.vehicletype.setMaxSpeed(AV_TYPE, p.max_speed_mps)
        conn.vehicletype.setColor(AV_TYPE, (0, 200, 0, 255))
        conn.vehicletype.setMinGap(AV_TYPE, 0.0)
    insert_av(conn, road, av, p, sumo_driven)


def insert_av(conn: Any, road: Carriageway, av: AVMotion, p: AVParams, sumo_driven: bool) -> None:
    """Add the AV to SUMO on the segment under it, with a route along the rest of the road
    (its own models off unless SUMO drives it)."""
    seg = road.segment_at(av.x)
    route = f"__av_route_{seg.edge_id}"
    if route not in conn.route.getIDList():
        i = road.segments.index(seg)
        conn.route.add(route, [s.edge_id for s in road.segments[i:]])
    pos = abs(av.x + road.sign * p.length_m / 2 - seg.x_start_m)
    # av.lane is the lane in the segment it was last seen on; after a jump to another segment
    # (the paper protocol's blind re-entry) it is the lane under the AV there.
    lane = av.lane if 0 <= av.lane < seg.n_lanes else seg.lane_at(av.y)
    lane = min(max(lane, 0), seg.n_lanes - 1)
    conn.vehicle.add(AV_ID, route, typeID=AV_TYPE, depart="now",
                     departLane=str(lane), departPos=f"{pos:.3f}", departSpeed=f"{av.speed:.3f}")
    if not sumo_driven:
        conn.vehicle.setSpeedMode(AV_ID, NO_CHECKS_MODE)
        conn.vehicle.setLaneChangeMode(AV_ID, NO_CHECKS_MODE)


def reinsert_av(conn: Any, road: Carriageway, av: AVMotion, p: AVParams, sumo_driven: bool,
                traffic: Traffic) -> None:
    """After a jump back along the lane: remove the AV from SUMO and insert it at its new place
    (see the module docstring); its context subscription went with it."""
    conn.vehicle.remove(AV_ID)
    insert_av(conn, road, av, p, sumo_driven)
    traffic.unsubscribed()


def start_regime(data: TrafficData, road: Carriageway, frame: int, window: tuple[float, float],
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
