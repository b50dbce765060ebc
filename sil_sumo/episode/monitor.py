"""The collision monitor: the collision of record, who caused it, and the safety margins.

Each step the AV's box is tested against the boxes of the vehicles close enough to touch it
(exact oriented-box overlap, ``sil_sumo.sim.collision``). The first overlap ends the episode and
is classified (at fault or not, which kind); a leader that cut in from the side within
``CUT_IN_WINDOW_S``, closer than C or closer than the AV could brake to its speed at the AV's
limits (``unavoidable_gap_m``), is the other's fault. Under the paper protocol a collision
counts only beyond ``collision_check_from_px`` of the lap, and it is the authors' test (point
6): any overlap of the axis-aligned rectangles (positive width and height), among the vehicles
the AV sees (the episode passes only those). The minimum gap, time headway and time to
collision to the front vehicle are kept (``FrontMargins``). The monitor returns what it found;
``Episode.finish`` writes the row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sil_sumo.core.params import AVParams, LongitudinalParams, PaperProtocolParams
from sil_sumo.core.perception import Perception
from sil_sumo.core.predicates import FRONT, SECTOR_INDEX
from sil_sumo.episode.manoeuvre import AVMotion
from sil_sumo.sim import collision
from sil_sumo.sim.controllers import heading_deg
from sil_sumo.sim.traffic import VehiclesAround

#: A leader that cut in (from an adjacent sector) too close (module docstring) within this
#: time, and is hit, is the other's fault: 'other_cut_in' (the classifier sees only the moment
#: of contact), s.
CUT_IN_WINDOW_S = 3.0
#: Lateral distance below which a vehicle's box is tested against the AV's, m.
COLLISION_DY_M = 4.0
#: Below this AV speed no time headway is taken (gap / speed diverges at standstill), m/s.
MIN_HEADWAY_SPEED_MPS = 1.0
#: Sectors a vehicle cuts in from.
_SIDE_SECTORS = tuple(SECTOR_INDEX[s] for s in ("frontRight", "right", "left", "frontLeft"))


@dataclass(frozen=True)
class CollisionRecord:
    """The collision of record: its class (``collision.classify``, or 'other_cut_in'), whether the
    AV is at fault, the other vehicle's id, and the record the row keeps in ``extra['collision']``."""

    kind: str
    at_fault: bool
    other_id: str
    detail: dict[str, Any]


@dataclass
class FrontMargins:
    """The smallest gap (m), time headway (s) and time to collision (s) to the front vehicle so
    far in an episode (inf: never measured)."""

    min_gap_m: float = math.inf
    min_thw_s: float = math.inf
    min_ttc_s: float = math.inf


class CollisionMonitor:
    """Per episode: who leads the AV since when, the collision check and its record."""

    def __init__(self, av_params: AVParams, safe_distance_m: float, lon: LongitudinalParams, sign: float,
                 paper: PaperProtocolParams | None, window_start_x_m: float, step_s: float) -> None:
        self.av_params = av_params
        self.step_s = step_s   #: simulation step, s: a collision is found one step after its cause
        self.safe_distance_m = safe_distance_m
        self.lon = lon         #: the AV's braking limits, for what a cut-in left it
        self.sign = sign
        self.paper = paper
        self.window_start_x_m = window_start_x_m
        self._front_id: str | None = None
        self._front_cut_in = False
        self._front_since = -math.inf
        self._side_ids: set[str] = set()

    def checked(self, av: AVMotion) -> bool:
        """Whether a box overlap counts here: always (strict); under the paper protocol only
        beyond ``collision_check_from_px`` from the road's upstream end."""
        if self.paper is None:
            return True
        return (av.x - self.window_start_x_m) * self.sign > self.paper.collision_check_from_m

    def hit(self, av: AVMotion, nearby: VehiclesAround, ds: np.ndarray, dy: np.ndarray) -> tuple[int, float]:
        """Index in ``nearby`` of the first vehicle whose box overlaps the AV's (-1: none), and
        the AV's heading, degrees. ``ds``, ``dy``: the vehicles' offsets from the AV along /
        across its direction, m."""
        av_len, av_wid = self.av_params.length_m, self.av_params.width_m
        close = np.abs(ds) < (av_len + nearby.length) * 0.5 + 0.5
        close &= np.abs(dy) < COLLISION_DY_M
        idx = close.nonzero()[0]
        if not idx.shape[0] or not self.checked(av):
            return -1, math.nan
        heading = heading_deg(self.sign, av.speed, av.v_lat)
        if self.paper is not None:
            # The authors' Rect.clip: the axis-aligned rectangles overlap with width and height > 0.
            hit = ((np.abs(ds[idx]) < (av_len + nearby.length[idx]) * 0.5)
                   & (np.abs(dy[idx]) < (av_wid + nearby.width[idx]) * 0.5))
            return (int(idx[np.flatnonzero(hit)[0]]) if hit.any() else -1), heading
        hit = collision.overlaps((av.x, av.y, heading, av_len, av_wid), nearby.x[idx], nearby.y[idx],
                                 nearby.heading[idx], nearby.length[idx], nearby.width[idx])
        return (int(idx[np.flatnonzero(hit)[0]]) if hit.any() else -1), heading

    def record(self, av: AVMotion, nearby: VehiclesAround, i: int, heading: float, t: float,
               trace: list) -> CollisionRecord:
        """The collision with ``nearby`` vehicle ``i`` at time ``t`` s, classified (with ``trace``)."""
        rec = collision.classify(
            ego=(av.x, av.y, heading, self.av_params.length_m, self.av_params.width_m),
            ego_speed_mps=av.speed, ego_lateral_speed_mps=av.v_lat, ego_changing_lanes=av.changing,
            time_since_lane_change_s=t - av.lc_end_time,
            other=(float(nearby.x[i]), float(nearby.y[i]), float(nearby.heading[i]),
                   float(nearby.length[i]), float(nearby.width[i])),
            other_speed_mps=float(nearby.speed[i]), other_lateral_speed_mps=float(self.sign * nearby.lateral_speed[i]),
            other_replayed=bool(nearby.replayed[i]), step_s=self.step_s)
        at_fault, kind = bool(rec.at_fault), rec.kind
        other = nearby.ids[i] if nearby.ids else ""
        if (kind == "into_leader" and other == self._front_id and self._front_cut_in
                and t - self._front_since <= CUT_IN_WINDOW_S):
            # It changed lanes in front of the AV closer than C moments ago: its fault.
            kind, at_fault = "other_cut_in", False
        return CollisionRecord(kind, at_fault, other, {
            "time_s": t, "with": other, "class": kind, "at_fault": at_fault,
            "geometry": rec.as_dict() if hasattr(rec, "as_dict") else {}, "trace": trace})

    def track_front(self, perc: Perception, ids: tuple[str, ...] | list[str], t: float) -> None:
        """Remember when the current leader became the leader, and whether it came from the side."""
        i = int(perc.index[FRONT])
        fid = ids[i] if i >= 0 else None
        if fid != self._front_id:
            self._front_id = fid
            if fid is not None and fid in self._side_ids:
                closing = -float(perc.rel_speed_mps[0])
                need = unavoidable_gap_m(closing, self.lon, self.step_s)
                self._front_cut_in = bool(perc.gap_m[0] <= max(self.safe_distance_m, need))
            else:
                self._front_cut_in = False
            self._front_since = t
        index = perc.index.tolist()
        self._side_ids = {ids[index[k]] for k in _SIDE_SECTORS if index[k] >= 0}


def unavoidable_gap_m(closing_mps: float, lon: LongitudinalParams, step_s: float) -> float:
    """Gap to a leader closing in at ``closing_mps`` below which the AV cannot avoid it, m: one
    step before its command acts, then braking from a = 0 at ``max_jerk`` up to ``max_decel``
    until the speeds are equal (0 when it is not closing in)."""
    c = max(closing_mps, 0.0)
    b, j = lon.max_decel_mps2, lon.max_jerk_mps3
    ramp_loss = b * b / (2.0 * j)                 # speed shed while the braking builds up
    if c <= ramp_loss:
        t = math.sqrt(2.0 * c / j)
        return c * step_s + c * t - j * t ** 3 / 6.0
    t = b / j
    rest = c - ramp_loss
    return c * step_s + c * t - j * t ** 3 / 6.0 + rest * rest / (2.0 * b)


def measure(margins: FrontMargins, perc: Perception, speed_mps: float) -> None:
    """Keep the minimum gap, time headway and time to collision to the front vehicle in ``margins``
    (``speed_mps``: the AV's speed, m/s)."""
    if perc.present[FRONT]:
        gap = float(perc.gap_m[FRONT])
        margins.min_gap_m = min(margins.min_gap_m, gap)
        if speed_mps > MIN_HEADWAY_SPEED_MPS and gap > 0:
            margins.min_thw_s = min(margins.min_thw_s, gap / speed_mps)
        closing = -float(perc.rel_speed_mps[FRONT])
        if closing > 1e-6 and gap > 0:
            margins.min_ttc_s = min(margins.min_ttc_s, gap / closing)
