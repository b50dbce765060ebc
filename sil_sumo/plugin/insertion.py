"""Vehicles SUMO may insert behind the controlled one: a lane of a source edge (nothing flows
into it, so every vehicle on it is inserted there) is watched from its start.

Under continuous lane changing (the sublane model, ``--lanechange.duration``) a lane change
takes seconds and the changing vehicle straddles two lanes meanwhile; SUMO's insertion at the
start of the target lane does not see it there and can put a car at departSpeed="max" right
behind it (ramp study, 0.5 s, sublane: a car at 28 m/s inserted 12 m behind a SIL car that had
begun to change at 9 m/s one step after its own insertion: a rear-end collision and a teleport).
No sensor sees a vehicle before it exists, so SIL's gap rules (h11/h12) are given the one SUMO
may insert: a virtual vehicle (``insertion:<lane id>``) whose back is at the start of each
adjacent lane of a source edge, at the lane's speed limit x ``insertion_speed_factor``. The
rules judge it like any car behind (h4, h12), and their trace names it. Highway episodes never
call this (plug-in only).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from sil_sumo.core.perception import Neighbours
from sil_sumo.plugin.sensing import Surroundings

__all__ = ["InsertionWatch", "PHANTOM_PREFIX"]

#: Id prefix of the virtual vehicle SUMO may insert at a source lane's start.
PHANTOM_PREFIX = "insertion:"


class InsertionWatch:
    """Adds the vehicle SUMO may insert at the start of each adjacent lane of a source edge to
    the neighbours the rules see (continuous lane changing only). ``speed_factor``: the
    inserted vehicle's speed over the lane's limit; ``range_m``: watched up to this bumper gap
    (the gap rules' ``gap_range_m``), m."""

    def __init__(self, conn: Any, speed_factor: float, range_m: float) -> None:
        self.conn = conn
        self.speed_factor = speed_factor
        self.range_m = range_m
        self._source: dict[str, bool] = {}
        self._vmax: dict[str, float] = {}

    def is_source(self, edge_id: str) -> bool:
        """No edge leads into ``edge_id``'s start (its vehicles are all inserted on it)."""
        hit = self._source.get(edge_id)
        if hit is None:
            junction = self.conn.edge.getFromJunction(edge_id)
            incoming = [e for e in self.conn.junction.getIncomingEdges(junction) if not e.startswith(":")]
            hit = self._source[edge_id] = not incoming
        return hit

    def neighbours(self, s: Surroundings, length_m: float, width_m: float) -> Neighbours:
        """``s.neighbours`` plus, on a source edge within ``range_m`` of its start, a virtual
        vehicle of the ego's size with its back at the start of each valid adjacent lane."""
        nb = s.neighbours
        back_gap = s.lane_pos_m - 2.0 * length_m       # ego front at lane_pos; phantom back at 0
        if s.internal or not s.lanes or back_gap > self.range_m or not self.is_source(s.edge_id):
            return nb
        rows = []
        for side, ok in ((+1, s.ego.left_valid), (-1, s.ego.right_valid)):
            if not ok:
                continue
            lane = s.lanes[s.lane_index + side].lane_id
            vmax = self._vmax.get(lane)
            if vmax is None:
                vmax = self._vmax[lane] = float(self.conn.lane.getMaxSpeed(lane))
            ds = 0.5 * length_m - (s.lane_pos_m - 0.5 * length_m)   # centre to centre, m
            rows.append((PHANTOM_PREFIX + lane, ds, side * 0.5 * (
                self._width(s.lane_id) + self._width(lane)), side, vmax * self.speed_factor))
        if not rows:
            return nb
        ids = (nb.ids or tuple("" for _ in range(len(nb)))) + tuple(r[0] for r in rows)
        lat = None if nb.lat_speed_mps is None else np.concatenate([nb.lat_speed_mps, np.zeros(len(rows))])
        return Neighbours(np.concatenate([nb.ds_m, [r[1] for r in rows]]),
                          np.concatenate([nb.dy_m, [r[2] for r in rows]]),
                          np.concatenate([nb.rel_lane, np.array([r[3] for r in rows], dtype=np.intp)]),
                          np.concatenate([nb.speed_mps, [r[4] for r in rows]]),
                          np.concatenate([nb.length_m, np.full(len(rows), length_m)]),
                          np.concatenate([nb.width_m, np.full(len(rows), width_m)]), ids, lat)

    def _width(self, lane_id: str) -> float:
        return float(self.conn.lane.getWidth(lane_id))
