"""What the controlled vehicle senses, read from SUMO's own queries on any network.

Same lane: ``vehicle.getLeader``/``getFollower`` (they follow the vehicle's route over edges and
junctions); adjacent lanes: ``vehicle.getNeighbors`` with the left/right leader/follower modes.
Gaps from SUMO are bumper gaps minus a minGap (the ego's for leaders, the follower's for
followers) and become the centre offsets ``ds_m`` the perception takes, so curves and lane
shapes never enter: everything is measured along the lanes. A side lane is valid when it
exists on the current edge, the vehicle's class may use it and change into it, and the route
can continue from it far enough (``vehicle.getBestLanes``): lanes that end soon (on-ramp
acceleration lanes, lane drops, turn lanes of another direction) are not valid. The same
``getBestLanes`` lengths give the lane-end distances of the SIL predicates (``Sensor.lane_end_m``).
Gap predicates need the adjacent lanes' vehicles up to ``PerceptionParams.gap_range_m``: the
adjacent-lane queries reach max(radar_range_m, gap_range_m) + query_margin_m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sil_sumo.core.perception import Ego, Neighbours
from sil_sumo.plugin.params import ControllerParams
from sil_sumo.sim.session import sumo_option

__all__ = ["LaneInfo", "MergeFoe", "Surroundings", "Sensor"]

#: Under the sublane model an adjacent leader closer laterally than the half widths plus this
#: counts as a leader in the vehicle's own lane, m.
_SUBLANE_MARGIN_M = 0.1
#: SUMO's link state characters -> the perception's signal states ('r' stop, 'y' yellow).
_SIGNAL_STATE = {"r": "r", "R": "r", "u": "r", "y": "y", "Y": "y"}
#: The vehicle's own values ``Sensor.subscribe`` subscribes (TraCI constant names).
SUBSCRIBED = ("VAR_LANE_ID", "VAR_ROAD_ID", "VAR_SPEED", "VAR_LANEPOSITION", "VAR_LANEPOSITION_LAT",
              "VAR_LANE_INDEX", "VAR_ALLOWED_SPEED")
#: getNeighbors mode bits: bit 0 = right (1) / left (0), bit 1 = leaders (1) / followers (0).
_LEFT_FOLLOWERS, _RIGHT_FOLLOWERS, _LEFT_LEADERS, _RIGHT_LEADERS = 0b00, 0b01, 0b10, 0b11


@dataclass(frozen=True)
class LaneInfo:
    """One lane of the vehicle's current edge as its route sees it (``getBestLanes``)."""

    index: int
    lane_id: str
    #: Distance the route can still be driven from this lane without changing lanes, m.
    remaining_m: float
    #: Lane changes still needed from this lane (+ left, - right), SUMO's best-lanes offset.
    offset: int
    #: The vehicle's class may drive on this lane.
    allowed: bool
    #: The route cannot be driven to its end from this lane without a lane change: SUMO's
    #: offset is not 0, or SUMO's continuation of the lane (the lanes reached without a lane
    #: change) stops before the route's last edge (a change needed on a later, maybe short,
    #: edge); ``remaining_m`` is then the continuation's length.
    ends: bool = False


@dataclass(frozen=True)
class MergeFoe:
    """A vehicle the controlled one must yield to where their junction lanes merge into one
    lane (SUMO's ``vehicle.getJunctionFoes`` with egoResponse): distances from each front
    bumper to the start and the end of the conflict area, m, and the foe's speed, m/s."""

    vehicle_id: str
    ego_dist_m: float
    foe_dist_m: float
    ego_exit_m: float
    foe_exit_m: float
    foe_speed_mps: float
    #: The foe must yield to this vehicle too (a zipper merge): first come, first served.
    foe_yields: bool = False


@dataclass(frozen=True)
class Surroundings:
    """The controlled vehicle and its neighbourhood in one step."""

    time_s: float
    edge_id: str
    lane_id: str
    lane_index: int
    #: True on a junction's internal lane (``:``-prefixed): no lane change there.
    internal: bool
    lanes: tuple[LaneInfo, ...]          #: the current edge's lanes (empty on internal lanes)
    lane_pos_m: float
    lateral_offset_m: float              #: centre minus lane centre (+ left), m
    speed_mps: float
    #: Lane speed limit x speedFactor, capped by maxSpeed and by the limits of the next links
    #: (``Sensor.speed_ahead_mps``), m/s.
    allowed_speed_mps: float
    lookahead_m: float                   #: lane-end look-ahead at this speed, m
    ego: Ego
    neighbours: Neighbours
    #: The leader on the route up to the requested range, which may lie beyond the radar
    #: (``Sensor.read``'s ``lead_range_m``): (id, bumper gap minus nothing, m; speed, m/s).
    leader: tuple[str, float, float] | None = None
    #: Vehicles with right of way over this one at the merge of the next (or current) junction.
    merge_foes: tuple[MergeFoe, ...] = ()

    @property
    def n_lanes(self) -> int:
        return len(self.lanes) if self.lanes else 1

    @property
    def here(self) -> LaneInfo | None:
        """The lane the vehicle is on (None on internal lanes)."""
        return self.lanes[self.lane_index] if self.lanes and self.lane_index < len(self.lanes) else None


def _pair(result: Any) -> tuple[str, float] | None:
    """(id, gap) from getLeader/getFollower, None when there is none (traci: None, libsumo: '')."""
    if not result or not result[0]:
        return None
    return str(result[0]), float(result[1])


class Sensor:
    """Reads ``Surroundings`` of one vehicle through ``conn`` (libsumo or a traci connection)."""

    def __init__(self, conn: Any, vehicle_id: str, params: ControllerParams) -> None:
        self.conn = conn
        self.vid = vehicle_id
        self.params = params
        v = conn.vehicle
        self.vclass = v.getVehicleClass(vehicle_id)
        self.length_m = float(v.getLength(vehicle_id))
        self.width_m = float(v.getWidth(vehicle_id))
        self.min_gap_m = float(v.getMinGap(vehicle_id))
        self.max_speed_mps = float(v.getMaxSpeed(vehicle_id))
        self.speed_factor = float(v.getSpeedFactor(vehicle_id))
        self._lane_ok: dict[tuple[str, int], bool] = {}
        self._lane_len: dict[str, float] = {}
        self._lane_vmax: dict[str, float] = {}
        self._lane_width: dict[str, float] = {}
        self._body: dict[str, tuple[float, float, float]] = {}
        self._n_lanes: dict[str, int] = {}
        #: Route facts of the current edge / lane (getBestLanes, getNextLinks), re-read on a new
        #: edge or lane and every ``route_refresh_s`` (rerouting can change them): key, time, value.
        self._best: tuple[str, float, dict[int, tuple[float, int, float]]] | None = None
        self._lane_rows: list = []
        self._links: tuple[str, float, list] | None = None
        self._ahead: tuple[tuple[float, float], ...] = ()
        #: Internal lane -> the lane it leads into (merge conflicts), cached.
        self._lane_to: dict[str, str] = {}
        self.now_s = 0.0
        #: SUMO runs the sublane model (``--lateral-resolution``): vehicles of the adjacent
        #: lanes may reach into this one (``read`` then counts them in it too).
        self.sublane = float(sumo_option(conn, "lateral-resolution", "0")) > 0.0
        #: TraCI's constants (libsumo and traci both carry them), and whether ``conn`` is
        #: libsumo (its subscription parameters are plain values, traci's typed tuples).
        self._tc = getattr(conn, "constants", None)
        self._libsumo = getattr(conn, "__name__", "").startswith("libsumo")

    # --- static lane facts (cached: networks do not change during a run) ----------------------
    def _class_ok(self, lane_id: str, change_direction: int = 0) -> bool:
        """The vehicle's class may use ``lane_id`` (0) or change from it left (+1) / right (-1)."""
        key = (lane_id, change_direction)
        hit = self._lane_ok.get(key)
        if hit is None:
            lane = self.conn.lane
            if change_direction == 0:
                allowed = lane.getAllowed(lane_id)
                hit = (not allowed or self.vclass in allowed) and self.vclass not in lane.getDisallowed(lane_id)
            else:
                try:
                    perm = lane.getChangePermissions(lane_id, change_direction)
                    hit = not perm or self.vclass in perm
                except Exception:  # noqa: BLE001 - older SUMO without change permissions
                    hit = True
            self._lane_ok[key] = hit
        return hit

    def _width(self, lane_id: str) -> float:
        w = self._lane_width.get(lane_id)
        if w is None:
            w = self._lane_width[lane_id] = float(self.conn.lane.getWidth(lane_id))
        return w

    def _length(self, lane_id: str) -> float:
        x = self._lane_len.get(lane_id)
        if x is None:
            x = self._lane_len[lane_id] = float(self.conn.lane.getLength(lane_id))
        return x

    def _vmax(self, lane_id: str) -> float:
        x = self._lane_vmax.get(lane_id)
        if x is None:
            x = self._lane_vmax[lane_id] = float(self.conn.lane.getMaxSpeed(lane_id))
        return x

    def speed_ahead_mps(self, lane_id: str, lane_pos_m: float) -> float:
        """Highest speed from which the lower limits of the next two links (junction lane, next
        lane; SUMO's ``getNextLinks``) can be met by braking at ``anticipation_decel_mps2``."""
        b = self.params.plugin.anticipation_decel_mps2
        d = max(self._length(lane_id) - lane_pos_m, 0.0)
        cap = math.inf
        self._next_links(lane_id)
        for v_sq, advance in self._ahead:
            cap = min(cap, math.sqrt(v_sq + 2.0 * b * d))
            d += advance
        return cap

    def _ahead_terms(self, links: list) -> tuple[tuple[float, float], ...]:
        """Per limit ahead (junction lane, next lane) of ``links``: its (limit x speedFactor)^2,
        m^2/s^2, and the length to add beyond it, m (``speed_ahead_mps``, computed per read of
        the links)."""
        out = []
        for link in links:
            via, to = str(link[4]), str(link[0])
            if via:
                out.append(((self._vmax(via) * self.speed_factor) ** 2, float(link[7])))
            out.append(((self._vmax(to) * self.speed_factor) ** 2, self._length(to)))
        return tuple(out)

    def _next_links(self, lane_id: str) -> list:
        """The next two links on the route (``getNextLinks``), re-read on a new lane and every
        ``route_refresh_s``."""
        if self._links is None or self._links[0] != lane_id \
                or self.now_s - self._links[1] >= self.params.plugin.route_refresh_s:
            self._links = (lane_id, self.now_s, list(self.conn.vehicle.getNextLinks(self.vid)[:2]))
            self._ahead = self._ahead_terms(self._links[2])
        return self._links[2]

    def _leads_to(self, internal_lane: str) -> str:
        """The lane a junction's internal lane leads into ('' if none), cached."""
        to = self._lane_to.get(internal_lane)
        if to is None:
            links = self.conn.lane.getLinks(internal_lane)
            to = self._lane_to[internal_lane] = str(links[0][0]) if links else ""
        return to

    def merge_foes(self, lane_id: str, lane_pos_m: float, internal: bool,
                   reach_m: float) -> tuple[MergeFoe, ...]:
        """Vehicles this one must yield to (SUMO's egoResponse) where its junction lane and
        theirs merge into one lane, at the next junction within ``reach_m`` (m) or on the
        junction it is on (``vehicle.getJunctionFoes``; asked only before a link without
        priority that has foes, or on a junction)."""
        if not internal:
            links = self._next_links(lane_id)
            if not links or links[0][1] or not links[0][3] \
                    or self._length(lane_id) - lane_pos_m > reach_m:
                return ()
        out = []
        for foe in self.conn.vehicle.getJunctionFoes(self.vid, reach_m):
            fid, ego_d, foe_d, ego_exit, foe_exit, ego_lane, foe_lane, ego_yields, foe_yields = foe[:9]
            if not ego_yields or ego_d <= 0.0 or foe_exit <= 0.0:
                continue
            to = self._leads_to(str(ego_lane))
            if not to or to != self._leads_to(str(foe_lane)):
                continue                 # a crossing, not a merge: SUMO's right of way
            out.append(MergeFoe(str(fid), float(ego_d), float(foe_d), float(ego_exit), float(foe_exit),
                                float(self.conn.vehicle.getSpeed(fid)), bool(foe_yields)))
        return tuple(out)

    def _body_of(self, vid: str) -> tuple[float, float, float]:
        """(length, width, minGap) of another vehicle, m (cached per id)."""
        b = self._body.get(vid)
        if b is None:
            v = self.conn.vehicle
            if len(self._body) > 4096:
                self._body.clear()
            b = self._body[vid] = (float(v.getLength(vid)), float(v.getWidth(vid)), float(v.getMinGap(vid)))
        return b

    # --- one step -------------------------------------------------------------------------
    def lookahead_m(self, speed_mps: float) -> float:
        p = self.params.plugin
        return max(p.lane_end_lookahead_m, p.lane_end_lookahead_s * speed_mps)

    def lanes(self, edge_id: str, lane_pos_m: float) -> tuple[LaneInfo, ...]:
        """The current edge's lanes with their route continuation (``getBestLanes``)."""
        n = self._n_lanes.get(edge_id)
        if n is None:
            n = self._n_lanes[edge_id] = int(self.conn.edge.getLaneNumber(edge_id))
        best = self._best
        if best is None or best[0] != edge_id or self.now_s - best[1] >= self.params.plugin.route_refresh_s:
            by_index: dict[int, tuple[float, int, float]] = {}
            route_end = self._route_end()
            for entry in self.conn.vehicle.getBestLanes(self.vid):
                lane_id, length, _occ, offset = entry[0], float(entry[1]), entry[2], int(entry[3])
                head, _, idx = lane_id.rpartition("_")
                if head == edge_id and idx.isdigit():
                    # The lanes driven from here without a lane change (SUMO's continuation):
                    # when they stop short of the route's last edge, a change is needed there
                    # (possibly on a later, short edge), so this lane ends for the route too.
                    seq = entry[5] if len(entry) > 5 else ()
                    own = math.inf
                    if seq and seq[-1].rpartition("_")[0] != route_end:
                        own = sum(self._length(x) for x in seq)
                    by_index[int(idx)] = (length, offset, own)
            best = self._best = (edge_id, self.now_s, by_index)
            self._lane_rows = self._rows_of(edge_id, n, by_index)
        return tuple(LaneInfo(i, lane_id, (reach if reach is not None else lane_pos_m) - lane_pos_m,
                              offset, allowed, ends)
                     for i, lane_id, reach, offset, allowed, ends in self._lane_rows)

    def _rows_of(self, edge_id: str, n: int, by_index: dict[int, tuple[float, int, float]]) -> list:
        """Per lane of ``edge_id``: (index, id, how far the route can go on from it along the
        edge, m (None: not one of the route's lanes, which then reaches no further than the
        vehicle), offset, allowed, ends) from one read of ``getBestLanes`` (``lanes``)."""
        rows = []
        for i in range(n):
            lane_id = f"{edge_id}_{i}"
            hit = by_index.get(i)
            if hit is None:
                rows.append((i, lane_id, None, 0, False, False))
                continue
            length, offset, own = hit
            rows.append((i, lane_id, min(length, own), offset, self._class_ok(lane_id),
                         offset != 0 or own != math.inf))
        return rows

    def _route_end(self) -> str:
        """The last edge of the vehicle's route ('' when unknown)."""
        route = self.conn.vehicle.getRoute(self.vid)
        return str(route[-1]) if route else ""

    def side_valid(self, lanes: tuple[LaneInfo, ...], index: int, direction: int,
                   lookahead_m: float) -> bool:
        """A lane exists on side ``direction`` (+1 left, -1 right), the class may change into and
        use it, and the route continues from it at least as far as from here or one look-ahead
        per lane change still needed after entering it."""
        j = index + direction
        if not lanes or not 0 <= j < len(lanes) or not lanes[j].allowed:
            return False
        if not self._class_ok(lanes[index].lane_id, direction):
            return False
        here, there = lanes[index], lanes[j]
        need = lookahead_m * (1 + abs(there.offset))
        return there.remaining_m >= min(here.remaining_m, need)

    @staticmethod
    def lane_end_m(lanes: tuple[LaneInfo, ...], index: int) -> float:
        """How far lane ``index`` goes on before it ends for the route (``getBestLanes``: the
        route cannot continue from it, ``LaneInfo.ends``), m from the front bumper; +inf when the
        route continues from it (to the route's end) or there is no such lane. This is the
        lane-end distance of the SIL predicates ``lane_isEnding``/``leftLane_isEnding``/..."""
        if not lanes or not 0 <= index < len(lanes) or not lanes[index].ends:
            return math.inf
        return max(lanes[index].remaining_m, 0.0)

    def next_signal(self) -> tuple[float, str]:
        """The next traffic light on the route (``vehicle.getNextTLS``): distance from the front
        bumper to its stop line, m, and its state for this vehicle's link: 'r' red or
        red-yellow, 'y' yellow, 'g' go (green, off); (+inf, '') without one."""
        for _tls, _index, dist, state in self.conn.vehicle.getNextTLS(self.vid)[:1]:
            return float(dist), _SIGNAL_STATE.get(str(state), "g")
        return math.inf, ""

    # --- subscriptions (``SILFleet``: one result dict per step for all its vehicles) ----------
    def _ranges(self) -> tuple[float, float]:
        """Same-lane and adjacent-lane query ranges, m (module doc)."""
        pp = self.params
        return (pp.perception.radar_range_m + pp.plugin.query_margin_m,
                max(pp.perception.radar_range_m, pp.perception.gap_range_m) + pp.plugin.query_margin_m)

    def subscribe(self, context: bool) -> None:
        """Subscribe the vehicle's own per-step values (``SUBSCRIBED``) and its follower within
        the radar; with ``context`` also a context subscription of the speed and lateral
        position of the vehicles on its lane and the adjacent ones within the gap range
        (``addSubscriptionFilterLanes``). Results arrive after the next simulation step."""
        tc, v = self.conn.constants, self.conn.vehicle
        rng, side_rng = self._ranges()
        param: Any = rng if self._libsumo else ("d", rng)
        v.subscribe(self.vid, [getattr(tc, name) for name in SUBSCRIBED] + [tc.VAR_FOLLOWER],
                    parameters={tc.VAR_FOLLOWER: param})
        if context:
            v.subscribeContext(self.vid, tc.CMD_GET_VEHICLE_VARIABLE, side_rng,
                               [tc.VAR_SPEED, tc.VAR_LANEPOSITION_LAT])
            v.addSubscriptionFilterLanes([-1, 0, 1], noOpposite=True, downstreamDist=side_rng,
                                         upstreamDist=side_rng)

    def unsubscribe(self, context: bool) -> None:
        """End ``subscribe``'s subscriptions (the vehicle drives on under SUMO's models)."""
        tc, v = self.conn.constants, self.conn.vehicle
        v.unsubscribe(self.vid)
        if context:
            v.unsubscribeContext(self.vid, tc.CMD_GET_VEHICLE_VARIABLE, self._ranges()[1])

    def read(self, lead_range_m: float = 0.0, state: dict | None = None,
             context: dict | None = None) -> Surroundings:
        """Everything the controller needs this step (raises TraCIException if the vehicle is
        gone). ``lead_range_m``: look for the leader at least this far (m; the braking distance
        can exceed the radar range), reported in ``Surroundings.leader``. ``state``: this
        vehicle's subscription results of the step (``subscribe``), ``context``: its context
        subscription results (other id -> values); each value missing there is read with the
        getter instead (the same value: both are SUMO's state after the step)."""
        conn, vid = self.conn, self.vid
        v = conn.vehicle
        self.now_s = float(conn.simulation.getTime())
        tc = self._tc
        if state:
            lane_id = str(state[tc.VAR_LANE_ID])
            edge_id = str(state[tc.VAR_ROAD_ID])
            speed = float(state[tc.VAR_SPEED])
            pos = float(state[tc.VAR_LANEPOSITION])
            lat = float(state[tc.VAR_LANEPOSITION_LAT])
        else:
            lane_id = v.getLaneID(vid)
            edge_id = v.getRoadID(vid)
            speed = float(v.getSpeed(vid))
            pos = float(v.getLanePosition(vid))
            lat = float(v.getLateralLanePosition(vid))
        ctx = context or {}
        var_speed, var_lat = (tc.VAR_SPEED, tc.VAR_LANEPOSITION_LAT) if ctx else (0, 0)

        def speed_of(other: str) -> float:
            hit = ctx.get(other)
            return float(hit[var_speed]) if hit else float(v.getSpeed(other))

        def lat_of(other: str) -> float:
            hit = ctx.get(other)
            return float(hit[var_lat]) if hit else float(v.getLateralLanePosition(other))

        internal = edge_id.startswith(":") or not lane_id
        look = self.lookahead_m(speed)
        if internal:
            lanes: tuple[LaneInfo, ...] = ()
            index = int(state[tc.VAR_LANE_INDEX]) if state else int(v.getLaneIndex(vid))
            left_ok = right_ok = False
        else:
            lanes = self.lanes(edge_id, pos)
            index = int(state[tc.VAR_LANE_INDEX]) if state else int(v.getLaneIndex(vid))
            left_ok = self.side_valid(lanes, index, +1, look)
            right_ok = self.side_valid(lanes, index, -1, look)
        allowed = float(state[tc.VAR_ALLOWED_SPEED]) if state else float(v.getAllowedSpeed(vid))
        if not internal and self.params.plugin.respect_speed_limit:
            allowed = min(allowed, self.speed_ahead_mps(lane_id, pos))
        sig_d, sig_state = self.next_signal()
        ego = Ego(speed, self.length_m, self.width_m, left_valid=left_ok, right_valid=right_ok,
                  lane_remaining_m=self.lane_end_m(lanes, index),
                  left_remaining_m=self.lane_end_m(lanes, index + 1),
                  right_remaining_m=self.lane_end_m(lanes, index - 1),
                  signal_distance_m=sig_d, signal_state=sig_state)
        rng, side_rng = self._ranges()
        ids: list[str] = []
        ds: list[float] = []
        dy: list[float] = []
        rel: list[int] = []
        half_ego = 0.5 * self.length_m
        width_here = self._width(lane_id) if lane_id else 3.2

        def add(other: str, gap_from_sumo: float, ahead: bool, side: int, side_lane: str | None) -> None:
            length, width, min_gap = self._body_of(other)
            # SUMO subtracts the ego's minGap from leader gaps and the follower's from follower gaps.
            gap = gap_from_sumo + (self.min_gap_m if ahead else min_gap)
            centre = gap + half_ego + 0.5 * length
            ids.append(other)
            ds.append(centre if ahead else -centre)
            rel.append(side)
            if side == 0:
                dy.append(0.0)
            else:
                w_side = self._width(side_lane) if side_lane else width_here
                dy.append(side * 0.5 * (width_here + w_side))

        intruders: list[tuple[str, float, int, str]] = []
        lead = _pair(v.getLeader(vid, max(rng, lead_range_m)))
        leader = None
        if lead is not None:
            leader = (lead[0], lead[1] + self.min_gap_m, speed_of(lead[0]))
            if lead[1] <= rng:
                add(lead[0], lead[1], True, 0, None)
        follow = _pair(state[tc.VAR_FOLLOWER] if state else v.getFollower(vid, rng))
        if follow is not None:
            add(follow[0], follow[1], False, 0, None)
        if left_ok or right_ok:
            for side, ok, modes in ((+1, left_ok, (_LEFT_LEADERS, _LEFT_FOLLOWERS)),
                                    (-1, right_ok, (_RIGHT_LEADERS, _RIGHT_FOLLOWERS))):
                if not ok:
                    continue
                side_lane = lanes[index + side].lane_id
                for mode in modes:
                    for other, gap in v.getNeighbors(vid, mode):
                        if other and other not in ids and abs(gap) <= side_rng:
                            ahead = mode in (_LEFT_LEADERS, _RIGHT_LEADERS)
                            add(str(other), float(gap), ahead, side, side_lane)
                            if ahead and self.sublane and float(gap) <= rng:
                                intruders.append((str(other), float(gap), side, side_lane))
        # Sublane model: a leader of an adjacent lane whose body reaches into this vehicle's
        # path is also a leader in its own lane (SUMO counts the overlap as a collision).
        for other, gap, side, side_lane in intruders:
            w_side = self._width(side_lane) if side_lane else width_here
            dy_other = side * 0.5 * (width_here + w_side) + lat_of(other) - lat
            if abs(dy_other) < 0.5 * (self.width_m + self._body_of(other)[1]) + _SUBLANE_MARGIN_M:
                add(other, gap, True, 0, None)
                if leader is None or gap + self.min_gap_m < leader[1]:
                    leader = (other, gap + self.min_gap_m, speed_of(other))
        speeds = [speed_of(i) for i in ids]
        lengths = [self._body_of(i)[0] for i in ids]
        widths = [self._body_of(i)[1] for i in ids]
        nb = Neighbours.of_arrays(np.array(ds), np.array(dy), np.array(rel, dtype=np.intp), np.array(speeds),
                                  np.array(lengths), np.array(widths), tuple(ids)) if ids else Neighbours.empty()
        foes = self.merge_foes(lane_id, pos, internal, max(rng, lead_range_m)) if lane_id else ()
        return Surroundings(time_s=self.now_s, edge_id=edge_id, lane_id=lane_id,
                            lane_index=index, internal=internal, lanes=lanes, lane_pos_m=pos,
                            lateral_offset_m=lat, speed_mps=speed,
                            allowed_speed_mps=min(allowed, self.max_speed_mps), lookahead_m=look,
                            ego=ego, neighbours=nb, leader=leader, merge_foes=foes)
