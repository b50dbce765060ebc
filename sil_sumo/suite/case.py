"""The case model of the scenario suites: one concrete test case, and how it runs (stable API).

A ``Case`` is everything one run needs: a road (a netconvert-built network), the ego (AV) start
state and desired speed, scripted actors with their maneuvers and triggers, SUMO-driven
background traffic, a duration and a seed. ``run_case(case, policy)`` drives the AV through it
with the same AV side as a highway episode (perception, ``Policy.decide``, the manoeuvre
executor, the controllers, moveToXY, the collision monitor with at-fault attribution:
``sil_sumo.episode.episode.Episode``) and returns the ``EpisodeResult`` row.

Coordinates: ``s_m`` is the position of a vehicle's CENTRE along its carriageway, m from the
carriageway's upstream start; lanes are SUMO lane indices of the segment at that s (0 = the
rightmost); ``offset_m`` is lateral, + = left of the driving direction, from the lane centre.

API (kept stable; the OpenSCENARIO importer ``sil_sumo.alks`` builds on it):

- ``Road(net_file, direction)``: a SUMO network (``sil_sumo.suite.roads`` builds the suite's
  straight and lane-drop roads with netconvert; an OpenDRIVE import gives its own file).
- ``Start(lane, s_m | ds_m, speed_mps, offset_m)``: a start by lane and s, or by ``ds_m``
  relative to the ego's centre (+ = ahead).
- ``Actor(id, start, length_m, width_m, vclass, driver, maneuvers, ...)``: ``driver='script'``
  moves it exactly (moveToXY) along its speed and lateral profiles, nobody else moves it; with
  ``driver='sumo'`` SUMO's models drive it (``car_follow_model``, ``tau_s``, ``decel_mps2``,
  ``desired_speed_mps``, ``action_step_s``, ``emergency_decel_mps2``) and its maneuvers act through setSpeed/slowDown/changeLane.
- ``Maneuver(name, trigger, action)``; actions:
  ``SpeedAction(target_mps | relative_to + delta_mps, shape, dimension, value)``: shape 'step',
  'linear', 'cubic' or 'sinusoidal'; dimension 'rate' (m/s^2, the mean rate), 'time' (s) or
  'distance' (m) of the transition;
  ``LaneChangeAction(target_lane, relative, target_offset_m, shape, dimension, value)``:
  ``relative`` True: ``target_lane`` is +n lanes to the left of the actor's current lane (-n
  right), else an absolute lane index; dimension 'time' (s), 'distance' (m travelled) or
  'rate' (the MEAN lateral speed, m/s: duration = |lateral move| / rate; the shape gives the
  profile: linear = constant, sinusoidal peaks at pi/2 x rate, cubic at 1.5 x rate);
  ``relative_to`` (an entity): ``target_lane`` counts from that entity's lane instead;
  ``LaneOffsetAction(offset_m, shape, dimension, value)``: the same lateral profile to an
  offset from the current lane's centre.
- ``Trigger(kind, value, rule, of, maneuver, delay_s)``: kind 'start' (at once), 'time'
  (simulation time since the case start >= value), 'distance' (the longitudinal bumper gap
  between the actor and ``of``, default the ego, compared with ``value`` by ``rule`` 'lt' or
  'gt'), 'headway' (that gap / the speed of the rear vehicle of the pair, s), 'ttc' (gap /
  closing speed, s; never when not closing), 'after' (when maneuver ``maneuver`` of the same
  actor has ended); every trigger fires ``delay_s`` after its condition first holds; a
  maneuver fires once.
- ``Background(lane, count, spacing_m, s_from_m, speed_mps, ...)``: SUMO-driven vehicles, placed
  at ``spacing_m`` (front to front) upstream of ``s_from_m`` ... with a seeded jitter.
- ``Case(id, suite, family, index, params, road, ego, actors, background, duration_s, seed)``:
  ``params`` are the grid values that made it (for the tables and the pass maps);
  ``stop_after`` ('actor/maneuver') + ``stop_delay_s``: the case ends that long after that
  maneuver has ended (``duration_s`` is then the cap).
- ``run_case(case, policy, ...) -> EpisodeResult`` (in ``sil_sumo.suite.runtime``).

A case runs on the scenario's AV parameter set (``Case.av_scenario``: perception, controllers,
AV size; default highd_25), with V_d = ``CaseEgo.desired_speed_mps``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from sil_sumo.core.params import KMH

#: Shapes of a transition (OpenSCENARIO DynamicsShape).
SHAPES: tuple[str, ...] = ("step", "linear", "cubic", "sinusoidal")
#: What a transition's ``value`` is (OpenSCENARIO DynamicsDimension).
DIMENSIONS: tuple[str, ...] = ("rate", "time", "distance")
#: Trigger kinds (module docstring).
TRIGGERS: tuple[str, ...] = ("start", "time", "distance", "headway", "ttc", "after")
#: Who drives an actor.
DRIVERS: tuple[str, ...] = ("script", "sumo")
#: The paper's desired speed, and the second standard setting, km/h.
DESIRED_SPEED_KMH = 110.0
DESIRED_SPEED_FAST_KMH = 130.0


@dataclass(frozen=True)
class Road:
    """The network of a case and the carriageway the ego drives on."""

    net_file: str
    direction: str = "l2r"


@dataclass(frozen=True)
class Start:
    """A start state: lane, place along the carriageway (absolute ``s_m`` or ``ds_m`` from the
    ego's centre), speed and lateral offset from the lane centre."""

    lane: int
    speed_mps: float
    s_m: float | None = None
    ds_m: float | None = None
    offset_m: float = 0.0


@dataclass(frozen=True)
class CaseEgo:
    """The AV: its start and its desired speed V_d, m/s."""

    start: Start
    desired_speed_mps: float = DESIRED_SPEED_KMH * KMH


@dataclass(frozen=True)
class Trigger:
    """When a maneuver starts (module docstring)."""

    kind: str = "start"
    value: float = 0.0
    rule: str = "lt"              #: 'lt' (below value) or 'gt' (above)
    of: str = "ego"               #: the other entity of distance/headway/ttc ('ego' or an actor id)
    maneuver: str = ""            #: for 'after': the maneuver that must have ended
    delay_s: float = 0.0


@dataclass(frozen=True)
class SpeedAction:
    """Change speed to ``target_mps``, or to ``relative_to``'s speed + ``delta_mps``."""

    target_mps: float | None = None
    relative_to: str = ""
    delta_mps: float = 0.0
    shape: str = "linear"
    dimension: str = "rate"
    value: float = 1.0


@dataclass(frozen=True)
class LaneChangeAction:
    """Move to another lane's centre (+ ``target_offset_m``)."""

    target_lane: int
    relative: bool = True
    target_offset_m: float = 0.0
    shape: str = "sinusoidal"
    dimension: str = "rate"
    value: float = 1.0
    #: When set ('ego' or an actor id): ``target_lane`` counts from that entity's lane at the
    #: action's start (+n = n lanes to its left), as OpenSCENARIO's RelativeTargetLane.
    relative_to: str = ""


@dataclass(frozen=True)
class LaneOffsetAction:
    """Move to ``offset_m`` from the current lane's centre (+ = left)."""

    offset_m: float
    shape: str = "sinusoidal"
    dimension: str = "rate"
    value: float = 0.5


Action = SpeedAction | LaneChangeAction | LaneOffsetAction


@dataclass(frozen=True)
class Maneuver:
    """One action with the trigger that starts it."""

    name: str
    trigger: Trigger
    action: Action


@dataclass(frozen=True)
class Actor:
    """A scripted (or SUMO-driven) vehicle of a case."""

    id: str
    start: Start
    length_m: float = 4.5
    width_m: float = 1.8
    vclass: str = "passenger"
    driver: str = "script"
    maneuvers: tuple[Maneuver, ...] = ()
    #: For driver 'sumo': SUMO's car-following model, time gap, deceleration and desired speed.
    car_follow_model: str = "IDM"
    tau_s: float = 1.0
    decel_mps2: float = 4.5
    desired_speed_mps: float | None = None
    #: For driver 'sumo': SUMO's action step (its reaction time), s (0 = every step), and its
    #: emergency deceleration, m/s^2 (0 = the template's 9 m/s^2).
    action_step_s: float = 0.0
    emergency_decel_mps2: float = 0.0
    #: For driver 'sumo': SUMO's lane-change mode bitset (0 = it never changes lanes on its
    #: own; -1 = SUMO's default).
    lane_change_mode: int = -1


@dataclass(frozen=True)
class Background:
    """SUMO-driven vehicles in one lane: ``count`` of them, the first centred at ``s_from_m``,
    each next one ``spacing_m`` further upstream (+/- ``jitter_m``, seeded), at ``speed_mps``."""

    lane: int
    count: int
    spacing_m: float
    s_from_m: float
    speed_mps: float
    jitter_m: float = 0.0
    length_m: float = 4.5
    width_m: float = 1.8
    car_follow_model: str = "IDM"
    tau_s: float = 1.0
    desired_speed_mps: float | None = None


@dataclass(frozen=True)
class Case:
    """One concrete test case (module docstring); same case -> same row."""

    id: str
    suite: str
    family: str
    index: int
    params: tuple[tuple[str, float], ...]
    road: Road
    ego: CaseEgo
    actors: tuple[Actor, ...] = ()
    background: tuple[Background, ...] = ()
    duration_s: float = 20.0
    #: 'actor/maneuver': the case ends ``stop_delay_s`` after that maneuver has ended (an
    #: OpenSCENARIO StopTrigger on a StoryboardElementState); ``duration_s`` stays the cap.
    stop_after: str = ""
    stop_delay_s: float = 0.0
    seed: int = 0
    #: The scenario whose AV parameters (perception, controllers, AV box) the AV drives with.
    av_scenario: str = "highd_25"
    #: Simulation step, s (HighD's frame period, as the highway episodes).
    step_s: float = 0.04
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    @property
    def param_dict(self) -> dict[str, float]:
        return dict(self.params)


def transition(shape: str, u: float) -> float:
    """Progress (0..1) of a transition at fraction ``u`` (0..1) of its duration."""
    u = min(max(u, 0.0), 1.0)
    if shape == "step":
        return 1.0
    if shape == "linear":
        return u
    if shape == "cubic":
        return u * u * (3.0 - 2.0 * u)
    if shape == "sinusoidal":
        return 0.5 - 0.5 * math.cos(math.pi * u)
    raise ValueError(f"unknown shape {shape!r} (known: {', '.join(SHAPES)})")


def transition_duration_s(dimension: str, value: float, change: float, speed_mps: float) -> float:
    """Duration of a transition of size ``change`` (m/s or m), s: 'time' is ``value`` itself,
    'rate' is |change| / value (mean rate), 'distance' is value / the speed it is driven at."""
    if dimension == "time":
        return max(value, 0.0)
    if dimension == "rate":
        return abs(change) / value if value > 0 else 0.0
    if dimension == "distance":
        return value / max(speed_mps, 0.1)
    raise ValueError(f"unknown dimension {dimension!r} (known: {', '.join(DIMENSIONS)})")

