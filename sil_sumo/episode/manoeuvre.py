"""The AV's kinematic state and its lane-change state machine (the manoeuvre executor).

A lane change, once begun, is held until the AV's centre arrives in the target lane (within
``LateralParams.arrive_tolerance_m``); the policy may abort it, which steers back to the origin
lane. A new change may not start within ``lane_change_cooldown_s`` of the end of the last one.
Lane indices are per road segment: crossing into the next segment renumbers them.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sil_sumo.core.decision import LANE_OFFSET, Decision
from sil_sumo.sim.road import Carriageway, Segment

#: An adjacent lane that ends within this distance ahead is not a valid lane to change into, m.
LANE_END_LOOKAHEAD_M = 150.0


@dataclass
class AVMotion:
    """The AV as the simulation moves it: its kinematic state in the SUMO frame (centre), plus its
    manoeuvre. (A policy sees ``core.decision.EgoState``; perception takes ``core.perception.Ego``.)"""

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


def execute_manoeuvre(decision: Decision, av: AVMotion, lane_now: int, n_lanes: int, t: float,
                      cooldown_s: float) -> bool:
    """The manoeuvre executor: hold a begun lane change until it completes; an abort steers back
    to the origin lane; LLC/RLC start a change, but not within ``cooldown_s`` of the end of the
    last one (completed or aborted), so the AV does not flip-flop between lanes; a mandatory
    change (``Decision.mandatory``: the lane ends) is not delayed. True when the change in
    progress was aborted now (the episode counts the aborts)."""
    if av.changing:
        if decision.abort and not av.aborted:
            av.target_lane = av.origin_lane
            av.aborted = True
            return True
        return False
    delta = LANE_OFFSET[decision.lane_action]
    target = lane_now + delta
    if delta and 0 <= target < n_lanes and (decision.mandatory or t - av.manoeuvre_end_time >= cooldown_s):
        av.origin_lane, av.target_lane, av.changing, av.aborted = lane_now, target, True, False
    else:
        av.target_lane = lane_now
    return False


class LaneKeepLockout:
    """The paper protocol's lane-keeping lock-out (point 2): more than ``max_non_lk`` steps with
    a lane change in progress among the last ``window_steps`` force lane keeping."""

    def __init__(self, window_steps: int, max_non_lk: int) -> None:
        self.max_non_lk = max_non_lk
        self._steps: deque[bool] = deque(maxlen=window_steps)
        self._count = 0

    @property
    def locked(self) -> bool:
        """Lane keeping is forced this step."""
        return self._count > self.max_non_lk

    def record(self, changing: bool) -> None:
        """One step done: whether a lane change was in progress in it."""
        if len(self._steps) == self._steps.maxlen:
            self._count -= self._steps[0]
        self._steps.append(changing)
        self._count += changing


def arrive(av: AVMotion, t: float) -> bool:
    """The change in progress has arrived in its target lane at ``t`` s: it ends. True for a
    completed change (the episode counts it); False for an abort, back where it started."""
    av.changing = False
    av.origin_lane = av.target_lane
    av.manoeuvre_end_time = t
    if av.aborted:
        av.aborted = False
        return False
    av.lc_end_time = t
    return True


def renumber(av: AVMotion, old: Segment, new: Segment) -> None:
    """Lane indices of the manoeuvre in the numbering of the next segment (same lateral place)."""
    def move(i: int) -> int:
        y = float(old.lane_centre_y_m[min(max(i, 0), old.n_lanes - 1)])
        return int(np.argmin(np.abs(new.lane_centre_y_m - y)))
    av.origin_lane, av.target_lane = move(av.origin_lane), move(av.target_lane)


def lane_continues(road: Carriageway, seg: Segment, lane: int, x: float) -> bool:
    """Lane ``lane`` of ``seg`` exists and still exists LANE_END_LOOKAHEAD_M downstream
    (a lane that ends soon, such as an auxiliary lane before a diverge, is not valid)."""
    if not 0 <= lane < seg.n_lanes:
        return False
    if len(road.segments) == 1:
        return True
    ahead = road.segment_at(x + road.sign * LANE_END_LOOKAHEAD_M)
    return ahead is seg or ahead.lane_at(float(seg.lane_centre_y_m[lane])) >= 0
