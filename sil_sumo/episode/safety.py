"""The episode's side of the safety observers: each step's SUMO scene as ``StepInput``.

Which observers run (``SafetyFeed.for_spec``): the surrogate measures (TET/TIT, induced
braking; ``observers.SurrogateObserver``) wherever SUMO drives traffic (reactive, hybrid), the
RSS judge (``rss.RSSObserver``) when ``spec.rss``. Accelerations are read from the speeds of
consecutive steps ((v_k - v_{k-1}) / step), the AV's too, so a SUMO-driven AV is measured like
the others.
"""
from __future__ import annotations

import math
from typing import Any

from sil_sumo.core.names import SCRIPTED_MODE
from sil_sumo.core.params import RSSParams, SurrogateParams
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.manoeuvre import AVMotion
from sil_sumo.episode.observers import StepInput, StepObserver, SurrogateObserver, VehicleKinematics
from sil_sumo.episode.rss import RSSObserver
from sil_sumo.metrics import EpisodeResult
from sil_sumo.sim.road import Segment
from sil_sumo.sim.traffic import VehiclesAround

#: Traffic modes in which SUMO drives (some of) the traffic: the surrogate measures are on.
SUMO_DRIVEN_MODES = ("reactive", "hybrid", SCRIPTED_MODE)   # scripted: a suite case (SUMO background)


def nav_to_math_rad(heading_deg: float) -> float:
    """SUMO's navigational heading (degrees, 0 = +y, clockwise) as an angle from +x, counter-clockwise, rad."""
    return math.radians(90.0 - heading_deg)


class SafetyFeed:
    """Builds each step's ``StepInput`` and hands it to the episode's observers."""

    def __init__(self, observers: list[StepObserver], step_s: float, sign: float, av_length_m: float,
                 av_width_m: float, rss: Any = None) -> None:
        self.observers = observers
        self.step_s = step_s
        self.sign = sign
        self.av_size = (av_length_m, av_width_m)
        self._speeds: dict[str, float] = {}
        self._av_speed: float | None = None
        self._continuous = True
        #: The RSS observer among ``observers`` (its record of a collision's pair goes in the row).
        self.rss = rss

    @classmethod
    def for_spec(cls, spec: EpisodeSpec, step_s: float, sign: float, av_length_m: float,
                 av_width_m: float) -> SafetyFeed | None:
        """The observers ``spec`` asks for (module docstring); None when there are none."""
        observers: list[StepObserver] = []
        rss = None
        if spec.mode in SUMO_DRIVEN_MODES:
            observers.append(SurrogateObserver(SurrogateParams()))
        if getattr(spec, "rss", False):
            rss = RSSObserver(RSSParams())
            observers.append(rss)
        return cls(observers, step_s, sign, av_length_m, av_width_m, rss) if observers else None

    def jumped(self) -> None:
        """The AV was re-placed (treadmill): the next step is not continuous with this one."""
        self._continuous = False

    def feed(self, t: float, seg: Segment, av: AVMotion, nearby: VehiclesAround, changing: bool | None) -> None:
        """One step: the AV's state ``av`` and its ``nearby`` vehicles at time ``t``, s."""
        dt, sign = self.step_s, self.sign
        acc = (av.speed - self._av_speed) / dt if self._av_speed is not None else math.nan
        self._av_speed = av.speed
        lane = seg.lane_at(av.y)
        ego = VehicleKinematics(av.x, av.y, math.atan2(sign * av.v_lat, sign * max(av.speed, 1e-3)), av.speed,
                                acc, lane, *self.av_size)
        prev = self._speeds
        now: dict[str, float] = {}
        nbs = []
        if len(nearby.x):
            lanes = seg.lanes_of(nearby.y).tolist()
            xs, ys, hs = nearby.x.tolist(), nearby.y.tolist(), nearby.heading.tolist()
            vs, ls, ws, rep = nearby.speed.tolist(), nearby.length.tolist(), nearby.width.tolist(), nearby.replayed.tolist()
            for i, vid in enumerate(nearby.ids):
                v = vs[i]
                now[vid] = v
                pv = prev.get(vid)
                nbs.append(VehicleKinematics(xs[i], ys[i], nav_to_math_rad(hs[i]), v,
                                             (v - pv) / dt if pv is not None else math.nan, int(lanes[i]),
                                             ls[i], ws[i], vid, not rep[i]))
        self._speeds = now
        step = StepInput(t, dt, ego, tuple(nbs), self._continuous, changing)
        self._continuous = True
        for o in self.observers:
            o.observe(step)

    def finish(self, res: EpisodeResult, distance_m: float) -> None:
        """Write the observers' fields into ``res`` (and RSS's record of the collision's pair)."""
        for o in self.observers:
            for k, v in o.finish(distance_m).items():
                setattr(res, k, v)
        if self.rss is not None and res.collided and res.collision_with:
            res.extra["rss_collision"] = self.rss.pair_record(res.collision_with)
