"""Per-step safety observers: what the AV's driving does to the others, step by step.

The API is pure: an observer sees only kinematic states, never SUMO, the policy or the episode,
so the episode loop (``Episode``), the critical-scenario suite and a unit test on a synthetic
trace call the same code.

    obs = SurrogateObserver(SurrogateParams())        # or RSSObserver(RSSParams()), sil_sumo.episode.rss
    for each simulation step:
        obs.observe(StepInput(time_s, step_s, av, neighbours, continuous, av_changing_lanes))
    fields = obs.finish(distance_m)                    # {row field: value}, e.g. {'tet_s': 1.2, ...}

Conventions of ``VehicleKinematics`` (one vehicle at one step):

- position ``x_m``, ``y_m``: the vehicle's CENTRE in the SUMO network frame, m;
- ``heading_rad``: its direction of travel, counter-clockwise from +x (a vehicle driving
  towards +x has 0, towards -x has pi), rad;
- ``speed_mps`` along the heading (>= 0), m/s; ``accel_mps2``: its longitudinal acceleration
  over the LAST step, (v_k - v_{k-1}) / step_s (nan when unknown, e.g. the first step a
  vehicle is seen), m/s^2;
- ``lane``: its lane index on the AV's carriageway, SUMO's numbering (0 = rightmost), in the
  AV's road segment; the AV and its neighbours of one step must use the same numbering;
- ``length_m``, ``width_m``: the body's size, m;
- ``vid``: its id (neighbours; the AV's is ignored) and ``sumo_driven``: SUMO's car-following
  and lane-change models drive it (reactive traffic, a handed-over vehicle), so it can react
  to the AV; a replayed vehicle follows its recording and cannot.

``StepInput.continuous`` is False when the AV was put somewhere else since the previous step
(the treadmill's re-entry): the observers forget what they remember about pairs (a jump is not
a lane change nor a closing-in). ``av_changing_lanes`` is True while the AV carries out a lane
change of its own (from the decision that begins it to its arrival or abort); None when the
caller cannot tell, and then a lane change is read from the AV's lane index changing.

An observer returns the row fields it measured (``EpisodeResult`` names) from ``finish``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from sil_sumo.core.params import SurrogateParams


class VehicleKinematics(NamedTuple):
    """One vehicle at one step (conventions: module docstring). A NamedTuple: immutable, and
    made ~4x faster than a frozen dataclass (30 of them per step)."""

    x_m: float
    y_m: float
    heading_rad: float
    speed_mps: float
    accel_mps2: float
    lane: int
    length_m: float
    width_m: float
    vid: str = ""
    sumo_driven: bool = False


@dataclass(frozen=True)
class StepInput:
    """What an observer is given at one simulation step (time after the step, s)."""

    time_s: float
    step_s: float
    av: VehicleKinematics
    neighbours: tuple[VehicleKinematics, ...]
    #: False when the AV was re-placed since the previous step (treadmill re-entry).
    continuous: bool = True
    #: The AV is carrying out a lane change of its own; None: read it from its lane index.
    av_changing_lanes: bool | None = None


class StepObserver(Protocol):
    """A per-step observer: ``observe`` each step, then ``finish`` gives its row fields."""

    def observe(self, step: StepInput) -> None: ...

    def finish(self, distance_m: float) -> dict[str, float | int]: ...


def along(av: VehicleKinematics, other: VehicleKinematics) -> float:
    """Offset of ``other``'s centre from the AV's along the AV's heading (+ = ahead), m."""
    return (other.x_m - av.x_m) * math.cos(av.heading_rad) + (other.y_m - av.y_m) * math.sin(av.heading_rad)


def lane_neighbours(step: StepInput, max_gap_m: float) -> tuple[tuple[VehicleKinematics, float] | None,
                                                              tuple[VehicleKinematics, float] | None]:
    """The AV's leader and follower in its own lane with their bumper gaps, m (None: no vehicle
    within ``max_gap_m``)."""
    av = step.av
    lead: tuple[VehicleKinematics, float] | None = None
    foll: tuple[VehicleKinematics, float] | None = None
    for n in step.neighbours:
        if n.lane != av.lane:
            continue
        ds = along(av, n)
        gap = abs(ds) - (av.length_m + n.length_m) * 0.5
        if gap > max_gap_m:
            continue
        if ds > 0:
            if lead is None or gap < lead[1]:
                lead = (n, gap)
        elif foll is None or gap < foll[1]:
            foll = (n, gap)
    return lead, foll


def per_km(count: float, distance_m: float) -> float:
    """``count`` per km of ``distance_m`` (nan on no distance)."""
    return count / (distance_m / 1000.0) if distance_m > 0 else math.nan


@dataclass
class SurrogateObserver:
    """TET / TIT (Minderhoud & Bovy 2001; FHWA SSAM) over the AV's pairs, and the decelerations
    the AV induces in the SUMO-driven vehicle following it (docs/rss.md).

    - Pairs: the AV with its leader, and its follower with the AV, in the AV's lane (the two
      conflicts it is part of), TTC = bumper gap / closing speed while closing in.
      TET += step_s and TIT += (TTC* - TTC) * step_s at each step and pair with 0 < TTC <= TTC*.
    - Induced braking: a window opens at an AV lane change (its start, and again when the AV
      enters the new lane) and at each step the AV brakes (a <= -av_brake), and closes
      ``induced_window_s`` later. Within it, each run of consecutive steps in which the
      SUMO-driven follower decelerates harder than a threshold counts once (per threshold).
    """

    params: SurrogateParams = field(default_factory=SurrogateParams)
    tet_s: float = 0.0
    tit_s2: float = 0.0
    hard: int = 0
    severe: int = 0
    max_induced_decel_mps2: float = 0.0
    _window_end_s: float = -math.inf
    _prev_lane: int | None = None
    _prev_changing: bool = False
    _over: tuple[str, str] = ("", "")   #: follower id in a run above (hard, severe), '' none

    def observe(self, step: StepInput) -> None:
        p, av, t = self.params, step.av, step.time_s
        if not step.continuous:
            self._window_end_s, self._prev_lane, self._prev_changing, self._over = -math.inf, None, False, ("", "")
        lead, foll = lane_neighbours(step, p.follower_range_m)
        ttc_star = p.ttc_threshold_s
        for pair, closing in ((lead, av.speed_mps - lead[0].speed_mps if lead else 0.0),
                              (foll, foll[0].speed_mps - av.speed_mps if foll else 0.0)):
            if pair is None or closing <= 0.0 or pair[1] <= 0.0:
                continue
            ttc = pair[1] / closing
            if ttc <= ttc_star:
                self.tet_s += step.step_s
                self.tit_s2 += (ttc_star - ttc) * step.step_s
        # AV actions that open the window: a lane change begins or lands, a brake.
        if step.av_changing_lanes is None:
            lane_change = self._prev_lane is not None and av.lane != self._prev_lane
        else:
            lane_change = bool(step.av_changing_lanes) and not self._prev_changing
            lane_change |= bool(step.av_changing_lanes) and self._prev_lane is not None and av.lane != self._prev_lane
        braking = math.isfinite(av.accel_mps2) and av.accel_mps2 <= -p.av_brake_mps2
        if lane_change or braking:
            self._window_end_s = max(self._window_end_s, t + p.induced_window_s)
        self._prev_lane, self._prev_changing = av.lane, bool(step.av_changing_lanes)
        over_hard = over_severe = ""
        if foll is not None and foll[0].sumo_driven and t <= self._window_end_s and math.isfinite(foll[0].accel_mps2):
            f = foll[0]
            decel = -f.accel_mps2
            if decel > p.induced_decel_mps2:
                over_hard = f.vid
                self.max_induced_decel_mps2 = max(self.max_induced_decel_mps2, decel)
                if self._over[0] != f.vid:
                    self.hard += 1
            if decel > p.induced_severe_decel_mps2:
                over_severe = f.vid
                if self._over[1] != f.vid:
                    self.severe += 1
        self._over = (over_hard, over_severe)

    def finish(self, distance_m: float) -> dict[str, float | int]:
        return {"tet_s": self.tet_s, "tit_s2": self.tit_s2,
                "tet_s_per_km": per_km(self.tet_s, distance_m), "tit_s2_per_km": per_km(self.tit_s2, distance_m),
                "induced_hard_brakes": self.hard, "induced_severe_brakes": self.severe,
                "induced_hard_brakes_per_km": per_km(self.hard, distance_m),
                "induced_severe_brakes_per_km": per_km(self.severe, distance_m),
                "max_induced_decel_mps2": self.max_induced_decel_mps2}
