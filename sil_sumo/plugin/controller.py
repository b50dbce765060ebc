"""``SILController``: the SIL policy driving one vehicle of any SUMO simulation, step by step.

Each ``step()`` (call it once after every ``simulationStep``) reads the vehicle's surroundings
from SUMO (``sil_sumo.plugin.sensing``), perceives them with ``sil_sumo.core.perception.perceive``,
decides with ``SILPolicy`` and applies the decision:

* longitudinal: the paper's phase acceleration through ``LongitudinalController`` becomes
  ``vehicle.setSpeed`` with speedMode 24 (``params.SPEED_MODE``): SUMO takes the speed as
  commanded except for right of way at junctions and red lights. V_d is capped at the lane's
  limit x speedFactor (``getAllowedSpeed``) and by lower limits of the next links (junction
  turns), and the commanded speed of every phase stays within it (follow-up included: a leader
  may be faster than our limit). Before the end of a lane the route cannot follow the speed is
  capped so the vehicle can stop there if the lane change has not been possible. Standstill
  guard: a step never ends within SUMO's collision distance (minGap x collision.mingap-factor)
  of the leader, which the paper's phases (no standstill distance) would otherwise creep into.
  When SUMO held the vehicle back (red light), the PID restarts from the actual speed.
  Junction merges: a vehicle with right of way on the other lane of a merge
  (``Surroundings.merge_foes``) that would arrive before this one has cleared the conflict area
  (plus ``merge_yield_headway_s``) makes it stop before the area ("yield: ..." in the trace).
* lateral: SUMO's own lane-change execution, ``vehicle.changeLane(id, target, duration)`` with
  laneChangeMode 768 (``params.LANE_CHANGE_MODE``: no lane change of SUMO's own; a request is
  carried out once SUMO finds the gaps safe), so lane changes follow the lane shapes on curves
  and junctions, with or without ``--lanechange.duration`` / the sublane model.
* a begun lane change (a request) is held until the vehicle is in the target lane (and, with
  continuous lane changing, centred in it), until ``lane_change_request_s`` has passed without
  SUMO starting it (expired), or until the vehicle leaves the edge the change began on
  (indices of another edge mean other lanes). While the vehicle is still in its origin lane,
  SIL's abort (the change became fatal: the target side busy or no longer valid) withdraws
  the request (a zero-duration ``changeLane`` to the origin lane), so SUMO does not carry it
  out; with continuous lane changing a manoeuvre SUMO has begun (the vehicle has moved
  sideways) cannot be withdrawn and is held to its end; requests are also withdrawn when they expire or the vehicle reaches another edge
  (SUMO would apply the lane index there, to another lane). A route lane change is
  not aborted: its request stays pending and SUMO carries it out only once the gaps are safe
  (aborting it each time a car passes alongside left vehicles waiting at lane ends).
* route: a lane whose route continuation (``getBestLanes``) ends within ``route_change_urgency``
  look-aheads per needed change is left towards the route as soon as no fatal rule of SIL
  (h1/h2, the gap rules h11/h12) removes that side, unless SIL's own mandatory merge already
  does it; queued (below ``route_change_queue_speed_mps``) the gap rules no longer veto it
  and SUMO's own gap check decides; SIL's own choices never enter a lane the route cannot continue from.
* lanes that end: the sensor gives SIL the lane-end distances of the route
  (``Sensor.lane_end_m``), so SIL's own mandatory-merge rules (h15/h16) leave such a lane,
  its gap rules (h11/h12) choose the gap, and its lane-end fallback slows down to merge behind
  the next gap; the route change above remains the plug-in's last resort.
* junction internal lanes: both sides are invalid (SIL keeps its lane), longitudinal as usual.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sil_sumo.core.decision import BRAKE, LANE_OFFSET, LK, Decision, EgoState
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.params import LaneEndParams, problems
from sil_sumo.core.perception import Neighbours, Perception, perceive
from sil_sumo.core.predicates import FRONT, SECTORS
from sil_sumo.plugin.insertion import InsertionWatch
from sil_sumo.plugin.params import FORCED_LANE_CHANGE_MODE, LANE_CHANGE_MODE, SPEED_MODE, ControllerParams
from sil_sumo.plugin.sensing import Sensor, Surroundings
from sil_sumo.policies.sil import DEFAULT_RULES, RuleBase, SILPolicy
from sil_sumo.sim.controllers import LongitudinalController
from sil_sumo.sim.session import DEFAULT_LANE_CHANGE_MODE, DEFAULT_SPEED_MODE, sumo_option, traci_errors

__all__ = ["SILController", "ControlStep", "PendingStep", "Sensed", "SubSteps", "StepEvents", "VehicleLimits", "VehicleNotFoundError",
           "stop_speed_mps", "DRIVING", "ARRIVED", "COLLIDED", "TELEPORTED", "LEFT"]

#: Step statuses: the vehicle is driven; or it is gone (terminal) because it reached the end of
#: its route, was removed after a collision, was teleported, or left otherwise (e.g. removed).
DRIVING, ARRIVED, COLLIDED, TELEPORTED, LEFT = "driving", "arrived", "collided", "teleported", "left"
_ACTION = {offset: action for action, offset in LANE_OFFSET.items()}   #: lane offset -> action


#: SIL's gap rules (h11 rlcGap_isFatal, h12 llcGap_isFatal): in a queue they do not veto a
#: route lane change (``PluginParams.route_change_queue_speed_mps``).
_GAP_RULES = frozenset({"rlcGap_isFatal", "llcGap_isFatal"})
#: Kept beyond SUMO's collision distance by the standstill guard (rounding), m.
_STANDSTILL_MARGIN_M = 0.1
#: A measured speed this far below the last command means SUMO held the vehicle back, m/s.
_RESYNC_MPS = 0.5
#: Under the sublane model a vehicle with no change held is re-centred beyond this offset, m.
_STRADDLE_M = 0.3
#: Below this a_x and PI output (m/s^2) a sub-stepped step is at equilibrium (constant speed):
#: it is not integrated further (saves the sub-steps while cruising or standing).
_STEADY_MPS2 = 1e-2
#: The standstill guard assumes the leader may brake this hard in one step (SUMO's default
#: emergencyDecel of a passenger car), m/s^2.
_LEADER_EMERGENCY_DECEL_MPS2 = 9.0


#: Parameter copies of this step's V_d and C (``_replaced``), shared by every controller of
#: the process: (id of the base, changes) -> (base, copy); at most _REPLACED_MAX entries.
_REPLACED: dict[tuple[int, tuple[tuple[str, float], ...]], tuple[Any, Any]] = {}
_REPLACED_MAX = 4096


def _replaced(base: Any, **changes: float) -> Any:
    """``dataclasses.replace(base, **changes)``, one copy per base object and values for the whole
    process (a fleet's controllers share them, and so ``perceive``'s per-params tables)."""
    key = (id(base), tuple(changes.items()))
    hit = _REPLACED.get(key)
    if hit is not None and hit[0] is base:
        return hit[1]
    if len(_REPLACED) >= _REPLACED_MAX:
        _REPLACED.clear()
    copy = dataclasses.replace(base, **changes)
    _REPLACED[key] = (base, copy)
    return copy


def _mingap_factor(conn: Any) -> float:
    """SUMO's --collision.mingap-factor of the running simulation; negative (the default) means
    the car-following model's collisionMinGapFactor, 1 for SUMO's models, so 1 is used then and
    when the option cannot be read."""
    factor = float(sumo_option(conn, "collision.mingap-factor", "1"))
    return factor if factor >= 0.0 else 1.0


@dataclass(frozen=True)
class StepEvents:
    """SUMO's own lists of what happened in the last simulation step: vehicles in a collision,
    vehicles that began a teleport, vehicles that arrived (read once per step for any number of
    controlled vehicles)."""

    time_s: float
    collided: frozenset[str]
    teleported: frozenset[str]
    arrived: frozenset[str]
    #: SUMO removes or teleports colliding vehicles (``--collision.action`` remove/teleport);
    #: with warn/none they drive on and a collision is recorded, not terminal.
    collision_ends: bool = False

    @classmethod
    def read(cls, conn: Any, collision_ends: bool | None = None) -> "StepEvents":
        sim = conn.simulation
        if collision_ends is None:
            collision_ends = collision_ends_vehicles(conn)
        return cls(float(sim.getTime()), frozenset(sim.getCollidingVehiclesIDList()),
                   frozenset(sim.getStartingTeleportIDList()), frozenset(sim.getArrivedIDList()),
                   collision_ends)

    def status_of(self, vehicle_id: str, present: bool) -> str | None:
        """The terminal status of ``vehicle_id`` this step, None while it drives on.
        ``present``: the vehicle can still be queried. Collision first: SUMO lists a vehicle
        removed after a collision as arrived (or teleported) too."""
        if vehicle_id in self.collided and (self.collision_ends or not present):
            return COLLIDED
        if vehicle_id in self.teleported:
            return TELEPORTED
        if vehicle_id in self.arrived:
            return ARRIVED
        return None


def collision_ends_vehicles(conn: Any) -> bool:
    """A collision takes the vehicles out of the run: SUMO's --collision.action is 'remove' or
    'teleport' (its default, also when the option cannot be read)."""
    return sumo_option(conn, "collision.action", "teleport") in ("remove", "teleport")


class VehicleNotFoundError(SilSumoError):
    """The vehicle to control is not in the simulation."""


@dataclass(frozen=True)
class VehicleLimits:
    """The controlled vehicle's acceleration limits, m/s^2 (SUMO's vType values unless
    ``PluginParams`` overrides them)."""

    accel_mps2: float
    decel_mps2: float
    emergency_decel_mps2: float

    @classmethod
    def read(cls, conn: Any, vehicle_id: str, p: Any) -> "VehicleLimits":
        """The limits of ``vehicle_id`` from SUMO (``getAccel``/``getDecel``/``getEmergencyDecel``),
        each replaced by the ``PluginParams`` value that is not None."""
        v = conn.vehicle
        accel = p.accel_mps2 if p.accel_mps2 is not None else float(v.getAccel(vehicle_id))
        decel = p.decel_mps2 if p.decel_mps2 is not None else float(v.getDecel(vehicle_id))
        emergency = p.emergency_decel_mps2 if p.emergency_decel_mps2 is not None \
            else float(v.getEmergencyDecel(vehicle_id))
        return cls(accel, decel, max(emergency, decel))


def stop_speed_mps(room_m: float, decel_mps2: float, dt_s: float) -> float:
    """Highest speed, m/s, to command for a step of ``dt_s`` (SUMO's Euler update: the vehicle
    moves v dt) from which the vehicle can still stop within ``room_m`` braking at
    ``decel_mps2``: v dt + v^2 / (2 b) <= room."""
    if room_m <= 0.0:
        return 0.0
    bdt = decel_mps2 * dt_s
    return max(-bdt + math.sqrt(bdt * bdt + 2.0 * decel_mps2 * room_m), 0.0)


@dataclass
class LaneChange:
    """A lane change in progress: requested from SUMO at ``start_s``, held until it ends."""

    edge_id: str
    origin: int
    target: int
    start_s: float
    reason: str                  #: 'sil' (SIL's efficiency/fallback choice) or 'route'
    started: bool = False        #: SUMO has begun moving the vehicle (continuous modes)
    last_offset_m: float = 0.0   #: lateral offset in the lane at the previous step, m
    start_offset_m: float = 0.0  #: lateral offset in the lane when the change was requested, m
    forced: bool = False         #: asked with laneChangeMode 256 after unexecuted requests


@dataclass
class ControlStep:
    """What ``SILController.step()`` did this step."""

    status: str                           #: DRIVING or a terminal status
    time_s: float
    decision: Decision | None = None      #: SIL's decision (its ``explanation`` is the rule trace)
    lane_action: str = LK                 #: what was executed: LK, LLC or RLC
    #: Why: 'sil' (SIL's choice), 'route' (leaving a lane the route cannot follow), 'hold'
    #: (a begun change), 'abort', 'expired', 'internal' (junction lane), or '' when terminal.
    reason: str = ""
    #: The executor's note on the lane action, and the cap or emergency that set the speed.
    note: str = ""
    speed_mps: float = math.nan
    speed_command_mps: float = math.nan
    edge_id: str = ""
    lane_index: int = -1
    target_lane: int = -1
    perception: Perception | None = field(default=None, repr=False)
    vehicle_id: str = ""
    #: The speed SUMO allows the vehicle here (lane limit x speedFactor, links ahead), m/s.
    allowed_speed_mps: float = math.nan
    limit: str = ""

    @property
    def explanation(self) -> str:
        """One readable line: the executed action and why, SIL's rule trace, the speed cap
        (built on demand: a fleet step need not format it)."""
        if self.decision is None:
            return ""
        line = f"{self.lane_action} ({self.reason}{': ' + self.note if self.note else ''}); " \
               f"SIL: {self.decision.explanation}"
        return f"{line}; {self.limit}" if self.limit else line

    @property
    def terminal(self) -> bool:
        return self.status != DRIVING

    def as_dict(self) -> dict[str, Any]:
        """A JSON-safe record (for JSONL logs)."""
        d: dict[str, Any] = {"t": round(self.time_s, 3), "status": self.status}
        if self.vehicle_id:
            d["vehicle"] = self.vehicle_id
        if self.terminal:
            return d
        d.update(lane_action=self.lane_action, reason=self.reason, edge=self.edge_id,
                 lane=self.lane_index, target_lane=self.target_lane,
                 speed_mps=round(self.speed_mps, 3), speed_command_mps=round(self.speed_command_mps, 3),
                 explanation=self.explanation)
        if self.decision is not None:
            d.update(sil_action=self.decision.lane_action, phase=self.decision.phase,
                     accel_mps2=round(float(self.decision.accel_mps2), 3))
            if hasattr(self.decision.explanation, "as_dict"):
                d["decision"] = self.decision.explanation.as_dict()
        if self.perception is not None:
            p = self.perception
            d["predicates"] = list(p.true_predicates())
            d["scene"] = {sector: {"id": p.vehicle_id(sector), "gap_m": round(float(p.gap_m[k]), 2),
                                   "rel_speed_mps": round(float(p.rel_speed_mps[k]), 2)}
                          for k, sector in enumerate(SECTORS) if p.present[k]}
        return d


@dataclass
class SubSteps:
    """Where one step's PI sub-steps start (``SILController._speed_begin``): the policy's view,
    the decision's ``AccelContext`` (None: a_x stays the decision's), whether a leader is in
    front, its bumper gap (m; +inf without one) and speed (m/s; 0 without one), the number of
    sub-steps (0: a cap already set the speed) and their length (s), the speed (m/s), the
    decision's a_x (m/s^2) and the emergency note of the brake phase ('' if none)."""

    view: Perception
    ctx: Any
    front: bool
    gap_m: float
    v_front_mps: float
    n: int
    h_s: float
    v_mps: float
    a_x_mps2: float
    note: str


@dataclass
class Sensed:
    """A step's surroundings as sensed (``SILController.sense``): what ``perceive`` reads (the
    neighbours, with a vehicle SUMO may insert, and the perception parameters of this step's
    C) and the C of the phase equations, m."""

    surroundings: Surroundings
    neighbours: Neighbours
    perception_params: Any
    critical_m: float


@dataclass
class PendingStep:
    """A step decided and its lane action taken, its speed not yet integrated and commanded
    (``SILController.begin_step``; ``finish_step`` completes it)."""

    surroundings: Surroundings
    decision: Decision
    perception: Perception
    view: Perception
    action: str
    reason: str
    note: str
    substeps: SubSteps


class SILController:
    """SIL drives ``vehicle_id`` of the running simulation ``conn`` (libsumo or a traci connection).

    Args:
        conn: the ``libsumo`` module or a ``traci`` connection of a running simulation.
        vehicle_id: the SUMO id of the vehicle to drive; it must be in the network (departed),
            else ``VehicleNotFoundError`` naming it.
        rules: a rule-base file or a loaded ``RuleBase`` (default ``rules/sil_rules.pl``).
        params: ``ControllerParams`` (or anything with ``perception`` and ``longitudinal``,
            e.g. ``sil_sumo.core.params.AllParams``); distances in m, speeds in m/s. A value out of
            range is a ``SilSumoError`` naming the field.
    """

    def __init__(self, conn: Any, vehicle_id: str, rules: str | Path | RuleBase | None = None,
                 params: Any = None) -> None:
        self.conn = conn
        self.vehicle_id = str(vehicle_id)
        self._errors = traci_errors(conn)
        if self.vehicle_id not in conn.vehicle.getIDList():
            t = conn.simulation.getTime()
            raise VehicleNotFoundError(
                f"vehicle {self.vehicle_id!r} is not in the simulation at t={t:g} s "
                "(unknown id, not departed yet, or already arrived)")
        if params is None:
            params = ControllerParams()
        elif not isinstance(params, ControllerParams):
            params = ControllerParams(perception=params.perception, longitudinal=params.longitudinal,
                                      **({"plugin": params.plugin} if hasattr(params, "plugin") else {}))
        for group in (params.perception, params.longitudinal):
            for key, msg in problems(group):
                raise SilSumoError(f"SILController params: {type(group).__name__}.{key}: {msg}")
        self.params: ControllerParams = params
        rulebase = rules if isinstance(rules, RuleBase) else RuleBase.load(rules or DEFAULT_RULES)
        # One lane-end profile: SIL's lane-end fallback uses the plug-in's decel and margin, so
        # its a_x cap and the hard speed cap below (``_speed_end``) agree.
        lane_end = LaneEndParams(decel_mps2=params.plugin.lane_end_decel_mps2,
                                 stop_margin_m=params.plugin.lane_end_margin_m)
        self.policy = SILPolicy(rulebase, params.perception, params.longitudinal, lane_end)
        self.sensor = Sensor(conn, self.vehicle_id, params)
        self.dt_s = float(conn.simulation.getDeltaT())
        #: Gap SUMO still counts as a collision (minGap x collision.mingap-factor), m.
        self.standstill_m = 0.0
        if params.plugin.keep_min_gap:
            self.standstill_m = self.sensor.min_gap_m * _mingap_factor(conn)
        pp = params.plugin
        self.limits = VehicleLimits.read(conn, self.vehicle_id, pp)
        #: Sub-steps of the paper's PI per SUMO step (``PluginParams.substep_s``).
        self.substeps = max(1, math.ceil(self.dt_s / pp.substep_s - 1e-9))
        self._lon_normal = dataclasses.replace(params.longitudinal, max_accel_mps2=self.limits.accel_mps2,
                                               max_decel_mps2=self.limits.decel_mps2)
        self._lon_emergency = dataclasses.replace(self._lon_normal,
                                                  max_decel_mps2=self.limits.emergency_decel_mps2)
        self.lon = LongitudinalController(self._lon_normal)
        self.lon.reset(float(conn.vehicle.getSpeed(self.vehicle_id)))
        self._collision_ends = collision_ends_vehicles(conn)
        self._sublane = float(sumo_option(conn, "lateral-resolution", "0")) > 0.0
        #: The vehicle SUMO may insert behind on a source edge, seen under continuous lane changing.
        self.insertions = InsertionWatch(conn, pp.insertion_speed_factor, params.perception.gap_range_m) \
            if pp.watch_insertions and (self._sublane or float(sumo_option(conn, "lanechange.duration", "0")) > 0.0) else None
        #: Unexecuted route lane-change requests in a row (``route_change_retries``).
        self._route_misses = 0
        self.lane_change: LaneChange | None = None
        #: Counters over the controlled run.
        self.lane_changes = 0
        self.aborts = 0
        self.expired = 0
        self.route_changes = 0
        self.emergencies = 0        #: steps braking beyond decel (each named in the explanation)
        self.steps = 0
        self.status = DRIVING
        self._last_command_mps = float(conn.vehicle.getSpeed(self.vehicle_id))
        conn.vehicle.setSpeedMode(self.vehicle_id, SPEED_MODE)
        conn.vehicle.setLaneChangeMode(self.vehicle_id, LANE_CHANGE_MODE)

    # --- terminal ---------------------------------------------------------------------------
    def _gone(self, events: "StepEvents | None" = None) -> ControlStep:
        """The terminal status from SUMO's own lists of the last step (``StepEvents``)."""
        events = events or StepEvents.read(self.conn, self._collision_ends)
        self.status = events.status_of(self.vehicle_id, present=False) or LEFT
        if self.status == TELEPORTED:
            self.release()
        return ControlStep(self.status, events.time_s, vehicle_id=self.vehicle_id)

    def release(self) -> None:
        """Hand the vehicle back to SUMO's own models (default speed and lane-change modes)."""
        if self.status in (DRIVING, TELEPORTED):
            try:
                v = self.conn.vehicle
                v.setSpeed(self.vehicle_id, -1)
                v.setSpeedMode(self.vehicle_id, DEFAULT_SPEED_MODE)
                v.setLaneChangeMode(self.vehicle_id, DEFAULT_LANE_CHANGE_MODE)
            except self._errors:
                pass

    # --- one step ---------------------------------------------------------------------------
    def step(self, events: "StepEvents | None" = None, state: dict | None = None,
             context: dict | None = None) -> ControlStep:
        """Sense, decide and act once; returns what was done (a terminal status once gone).
        ``begin_step``, the PI sub-steps (``_substeps``) and ``finish_step`` in a row; a
        ``SILFleet`` with ``vectorised`` runs the sub-steps of all its vehicles at once."""
        begun = self.begin_step(events, state, context)
        if isinstance(begun, ControlStep):
            return begun
        return self.finish_step(begun, self._substeps(begun.substeps))

    def begin_step(self, events: "StepEvents | None" = None, state: dict | None = None,
                   context: dict | None = None) -> "ControlStep | PendingStep":
        """Sense, perceive, decide and act on the lane: the ``PendingStep`` whose speed is still
        to integrate, or a terminal ``ControlStep`` once gone (first half of ``step``):
        ``sense``, ``perceive`` and ``decide_step`` in a row."""
        sensed = self.sense(events, state, context)
        if isinstance(sensed, ControlStep):
            return sensed
        return self.decide_step(sensed, perceive(sensed.surroundings.ego, sensed.neighbours,
                                                 sensed.perception_params))

    def sense(self, events: "StepEvents | None" = None, state: dict | None = None,
              context: dict | None = None) -> "ControlStep | Sensed":
        """Read the vehicle's surroundings: what ``perceive`` needs (``Sensed``), or a terminal
        ``ControlStep`` once gone.

        ``events``: SUMO's teleport/arrival/collision lists of the last step (read here when
        not given; ``SILFleet`` reads them once for all its vehicles). A vehicle in one of them
        ends on that step: collided, teleported (handed back to SUMO), or arrived. ``state`` /
        ``context``: this vehicle's (context) subscription results of the step
        (``Sensor.subscribe``; ``SILFleet`` reads them once for all), else getters are used."""
        if self.status != DRIVING:
            return ControlStep(self.status, float(self.conn.simulation.getTime()), vehicle_id=self.vehicle_id)
        events = events or StepEvents.read(self.conn, self._collision_ends)
        if events.status_of(self.vehicle_id, present=True):
            return self._gone(events)    # (checked first: traci prints failed queries)
        try:
            v0 = self._last_command_mps
            s = self.sensor.read(v0 * v0 / (2.0 * self.limits.decel_mps2) + v0 * self.dt_s
                                 + self.params.plugin.query_margin_m, state, context)
        except self._errors:
            return self._gone(events)
        self.steps += 1
        critical = self._critical_m(s.speed_mps)
        nb = s.neighbours if self.insertions is None else \
            self.insertions.neighbours(s, self.sensor.length_m, self.sensor.width_m)
        return Sensed(s, nb, self._perception_params(critical[0]), critical[1])

    def decide_step(self, sensed: "Sensed", perception: Perception) -> "PendingStep":
        """Decide on ``perception`` (``perceive`` of ``sensed``) and act on the lane: the
        ``PendingStep`` whose speed is still to integrate."""
        s = sensed.surroundings
        self._update_lane_change(s, perception)
        lc = self.lane_change
        if lc is None and self._sublane and not s.internal and abs(s.lateral_offset_m) > _STRADDLE_M:
            # Sublane model: no change is held, but the vehicle is off its lane centre (a request
            # given up after SUMO began it, or SUMO's own alignment): back to the centre, so it
            # does not straddle two lanes and block both.
            self.conn.vehicle.changeSublane(self.vehicle_id, -s.lateral_offset_m)
        ego = EgoState(speed_mps=s.speed_mps, lane_index=s.lane_index, n_lanes=s.n_lanes,
                       changing_lanes=lc is not None, origin_lane=lc.origin if lc else s.lane_index,
                       target_lane=lc.target if lc else s.lane_index,
                       lateral_offset_m=s.lateral_offset_m, time_s=s.time_s)
        self._set_desired_speed(s.allowed_speed_mps, sensed.critical_m)
        view = self._policy_view(perception)
        decision = self.policy.decide(view, ego)
        action, reason, note = self._lane(s, decision, perception)
        return PendingStep(s, decision, perception, view, action, reason, note,
                           self._speed_begin(s, decision, view))

    def finish_step(self, pending: "PendingStep", v_mps: float) -> ControlStep:
        """Apply the speed caps to ``v_mps`` (m/s, the sub-steps' end speed of ``pending``),
        command the result and return the step's ``ControlStep`` (second half of ``step``)."""
        s = pending.surroundings
        v_cmd, limit = self._speed_end(s, pending.perception, pending.view, pending.substeps, v_mps)
        lc = self.lane_change
        return ControlStep(DRIVING, s.time_s, pending.decision, pending.action, pending.reason, pending.note,
                           s.speed_mps, v_cmd, s.edge_id, s.lane_index, lc.target if lc else s.lane_index,
                           pending.perception, self.vehicle_id, s.allowed_speed_mps, limit)

    def _policy_view(self, p: Perception) -> Perception:
        """The perception the phase equations see: the front gap beyond SUMO's standstill
        distance (predicates unchanged: they are the paper's)."""
        if self.standstill_m <= 0.0 or not p.present[FRONT]:
            return p
        gaps = p.gap_m.copy()
        gaps[FRONT] -= self.standstill_m
        return dataclasses.replace(p, gap_m=gaps)

    # --- lateral ----------------------------------------------------------------------------
    def _request(self, lane_index: int) -> None:
        self.conn.vehicle.changeLane(self.vehicle_id, int(lane_index),
                                     float(self.params.plugin.lane_change_request_s))

    def _withdraw(self, lane_index: int) -> None:
        """End the pending request (a zero-duration request for the current lane): SUMO keeps
        a request's lane index across edges, where it would mean another lane."""
        self.conn.vehicle.changeLane(self.vehicle_id, int(lane_index), 0.0)

    @staticmethod
    def _gaps_safe(p: Perception, direction: int) -> bool:
        """SIL's gap predicates (h11/h12) hold on side ``direction`` (+1 left, -1 right): the
        target lane's gaps ahead and behind are safe. A forced change (mode 256: SUMO only
        avoids an immediate collision) needs them: forced, a car standing at a lane end was put
        in front of one at 25 m/s (ramp, 0.5 s)."""
        side = "Left" if direction > 0 else "Right"
        return bool(p[f"back{side}Gap_isSafe"]) and bool(p[f"front{side}Gap_isSafe"])

    def _update_lane_change(self, s: Surroundings, p: Perception) -> None:
        """Complete, expire or drop the held lane change from what SUMO did last step."""
        lc = self.lane_change
        if lc is None:
            return
        direction = 1 if lc.target > lc.origin else -1
        if lc.forced and not lc.started and not self._gaps_safe(p, direction):
            # The gap closed before SUMO began the forced change: back to SUMO's gap check.
            lc.forced = False
            self.conn.vehicle.setLaneChangeMode(self.vehicle_id, LANE_CHANGE_MODE)
        if s.edge_id != lc.edge_id:
            self._end_change(lc)             # another edge: its indices are other lanes
            self._route_misses = 0
            self._withdraw(s.lane_index)
            return
        # Settled: centred in the lane, or (sublane model) no longer moving sideways.
        centred = abs(s.lateral_offset_m) < 0.1
        settled = centred or abs(s.lateral_offset_m - lc.last_offset_m) < 0.005
        lc.last_offset_m = s.lateral_offset_m
        if s.lane_index == lc.target and settled:
            self.lane_changes += 1
            self._route_misses = 0
            self._end_change(lc)
            return
        if s.lane_index != lc.origin or abs(s.lateral_offset_m - lc.start_offset_m) > 0.05:
            lc.started = True
        waited = s.time_s - lc.start_s
        limit = self.params.plugin.lane_change_request_s
        if waited >= (3.0 * limit if lc.started else limit) - 1e-9:
            self.expired += 1
            if lc.reason == "route" or lc.started:
                # Not carried out, but it must be: the lane continues nowhere, or the vehicle
                # is already between two lanes (sublane model: withdrawing would leave it
                # straddling them and block both). Ask again; a route change that missed
                # ``route_change_retries`` times, or a begun one, with mode 256.
                if lc.reason == "route":
                    self._route_misses += 1
                if (lc.started or self._route_misses >= self.params.plugin.route_change_retries
                        and self._gaps_safe(p, direction)) and not lc.forced:
                    lc.forced = True
                    self.conn.vehicle.setLaneChangeMode(self.vehicle_id, FORCED_LANE_CHANGE_MODE)
                lc.start_s = s.time_s
                self._request(lc.target)
                return
            # SIL's own choice that SUMO did not begin is given up (SIL decides anew).
            self._end_change(lc)
            self._withdraw(s.lane_index)

    def _end_change(self, lc: LaneChange) -> None:
        """Forget the held change; a forced one gives SUMO back the plug-in's lane-change mode."""
        self.lane_change = None
        if lc.forced:
            self.conn.vehicle.setLaneChangeMode(self.vehicle_id, LANE_CHANGE_MODE)

    def _lane(self, s: Surroundings, decision: Decision, p: Perception) -> tuple[str, str, str]:
        """Hold / abort / route / SIL: which lane action to execute, why, and a note."""
        lc = self.lane_change
        if lc is not None:
            # Only a change SUMO has not begun can be withdrawn (a continuous manoeuvre, once
            # begun, is completed by SUMO); route changes stay pending (see the module doc).
            if decision.abort and s.lane_index == lc.origin and lc.reason != "route" and not lc.started:
                self.aborts += 1
                self._end_change(lc)
                self._withdraw(lc.origin)
                return LK, "abort", f"back to lane {lc.origin}, the change to lane {lc.target} became fatal"
            return _ACTION[1 if lc.target > lc.origin else -1], "hold", \
                f"lane change {lc.origin}->{lc.target} begun at t={lc.start_s:g} s" + \
                (" (forced: mode 256 after unexecuted requests)" if lc.forced else "")
        if s.internal or not s.lanes:
            return LK, "internal", "junction lane"
        here = s.here
        expl = decision.explanation
        p = self.params.plugin
        mandatory = expl is not None and expl.reason == "mandatory"
        if here is not None and here.offset != 0 and not mandatory:
            # SIL's own mandatory merge (h15/h16) comes first; the route change is the last
            # resort, and only into a side no fatal rule (h1/h2, gap rules h11/h12) removed.
            direction = 1 if here.offset > 0 else -1
            urgent = here.remaining_m < p.route_change_urgency * s.lookahead_m * abs(here.offset)
            removed = expl.removed.get(_ACTION[direction]) if expl is not None else ("", "fatal")
            fatal = removed is not None and removed[1] == "fatal"
            if fatal and removed is not None and removed[0] in _GAP_RULES \
                    and s.speed_mps < p.route_change_queue_speed_mps:
                # Queued before the lane end: SUMO's gap check decides (PluginParams doc).
                fatal = False
            side_ok = s.ego.left_valid if direction > 0 else s.ego.right_valid
            if urgent and side_ok and not fatal:
                self._begin(s, direction, "route", p)
                self.route_changes += 1
                return _ACTION[direction], "route", \
                    f"lane {s.lane_index} continues the route {here.remaining_m:.0f} m only"
        direction = LANE_OFFSET[decision.lane_action]
        if direction and (s.ego.left_valid if direction > 0 else s.ego.right_valid):
            self._begin(s, direction, "sil", p)
            return decision.lane_action, "sil", ""
        return LK, "sil", ""

    def _begin(self, s: Surroundings, direction: int, reason: str, p: Perception) -> None:
        forced = reason == "route" and self._route_misses >= self.params.plugin.route_change_retries \
            and self._gaps_safe(p, direction)
        self.lane_change = LaneChange(s.edge_id, s.lane_index, s.lane_index + direction, s.time_s,
                                      reason, last_offset_m=s.lateral_offset_m,
                                      start_offset_m=s.lateral_offset_m, forced=forced)
        if forced:
            # SUMO did not find the gap safe for several requests: let it change as soon as no
            # immediate collision follows (mode 256), as its own strategic changes do at a lane end.
            self.conn.vehicle.setLaneChangeMode(self.vehicle_id, FORCED_LANE_CHANGE_MODE)
        self._request(s.lane_index + direction)

    # --- longitudinal -----------------------------------------------------------------------
    def _critical_m(self, speed_mps: float) -> tuple[float, float]:
        """The critical distance C of this step for the perception (frontDist/backDist_isSafe)
        and for the phase equations, m: the paper's C (15 m, a motorway's), or with
        ``critical_headway_s`` at most headway x speed and at least ``critical_min_m``
        (``PluginParams``; rounded to 0.5 m)."""
        pe, lon, pp = self.params.perception, self.params.longitudinal, self.params.plugin
        if pp.critical_headway_s is None:
            return pe.safe_distance_m, lon.critical_distance_m
        c = max(pp.critical_min_m, round(2.0 * pp.critical_headway_s * speed_mps) / 2.0)
        return min(pe.safe_distance_m, c), min(lon.critical_distance_m, c)

    def _perception_params(self, safe_distance_m: float) -> Any:
        """The perception parameters with this step's C (cached per value)."""
        pe = self.params.perception
        if safe_distance_m == pe.safe_distance_m:
            return pe
        return _replaced(pe, safe_distance_m=safe_distance_m)

    def _set_desired_speed(self, allowed_speed_mps: float, critical_distance_m: float) -> None:
        """V_d = the vehicle's own desired speed in SUMO (lane limit x speedFactor, maxSpeed,
        slower links ahead: ``allowed_speed_mps``) with ``vehicle_desired_speed``, else
        min(paper V_d, that) when respect_speed_limit; and this step's C (``_critical_m``)."""
        base = self.params.longitudinal
        pp = self.params.plugin
        v_d = base.desired_speed_mps
        if pp.respect_speed_limit:
            v_d = round(allowed_speed_mps if pp.vehicle_desired_speed
                        else min(base.desired_speed_mps, allowed_speed_mps), 3)
        self.policy.lon = _replaced(base, desired_speed_mps=v_d, critical_distance_m=critical_distance_m)

    def _speed_begin(self, s: Surroundings, decision: Decision, view: Perception) -> "SubSteps":
        """What the sub-steps of this step start from (``SubSteps``). The paper's PI runs at
        ``substep_s`` along the step on the speed it commands itself (SUMO applies a commanded speed exactly), re-evaluating the decision's
        a_x at the predicted speed, front gap and lane-end distance (the leader at constant
        speed); the caps then hold within the vehicle's decel, or its emergencyDecel in an
        emergency they name."""
        lim = self.limits
        dt = self.dt_s
        if self._last_command_mps - s.speed_mps > _RESYNC_MPS:
            # SUMO held the vehicle back (red light, right of way): restart the PID from the
            # speed it actually has instead of winding up against the junction.
            self.lon.reset(s.speed_mps)
        note = ""
        if decision.phase == BRAKE and decision.accel_mps2 < -lim.decel_mps2:
            note = (f"emergency: the brake phase (h10) needs {-decision.accel_mps2:.1f} m/s^2 "
                    f"> decel {lim.decel_mps2:g}")
        self.lon.p = self._lon_emergency if note else self._lon_normal
        ctx = getattr(decision.explanation, "accel_context", None)
        front = bool(view.present[FRONT])
        gap = float(view.gap_m[FRONT]) if front else math.inf
        v_front = float(view.speed_mps[FRONT]) if front else 0.0
        n = self.substeps
        h = dt / n
        v = s.speed_mps
        a_x = decision.accel_mps2
        pp = self.params.plugin
        here = s.here
        held = math.inf                  # the caps below that do not depend on the sub-steps
        if ctx is not None and ctx.signal_stop:
            held = stop_speed_mps(view.signal_distance_m - self.params.perception.signal_stop_margin_m,
                                  min(self.params.perception.signal_decel_mps2, lim.decel_mps2), dt)
        if here is not None and here.ends:
            held = min(held, stop_speed_mps(here.remaining_m - pp.lane_end_margin_m,
                                            pp.lane_end_decel_mps2, dt))
        if a_x > 0.0 and held <= v + lim.accel_mps2 * h:
            n = 0                        # held at a stop line / lane end: the cap sets the speed
            v = min(v + lim.accel_mps2 * dt, held)
        return SubSteps(view, ctx, front, gap, v_front, n, h, v, a_x, note)

    def _substeps(self, sub: "SubSteps") -> float:
        """The speed at the end of the step, m/s: ``sub.n`` steps of the PI at ``sub.h_s``
        (the reference of ``sil_sumo.plugin.substeps.integrate``, which does the same over arrays)."""
        view, ctx, front, gap, v_front = sub.view, sub.ctx, sub.front, sub.gap_m, sub.v_front_mps
        n, h, v, a_x, dt = sub.n, sub.h_s, sub.v_mps, sub.a_x_mps2, self.dt_s
        travelled = 0.0
        for k in range(n):
            if k and ctx is not None:
                a_x = self.policy.acceleration(view, v, ctx, gap if front else None, travelled)[0]
            a = self.lon.step(a_x, v, h)
            if k == 0 and n > 1 and (abs(a) < _STEADY_MPS2 and abs(a_x) < _STEADY_MPS2
                                     or v <= 0.0 and a <= 0.0 and a_x <= 0.0):
                # At equilibrium (constant speed, or standing and held): the remaining sub-steps
                # would change the speed by less than _STEADY_MPS2 * step; the PI state waits.
                v = max(v + a * dt, 0.0)
                break
            v = max(v + a * h, 0.0)
            gap += (v_front - v) * h
            travelled += v * h
        return v

    def _speed_end(self, s: Surroundings, p: Perception, view: Perception, sub: "SubSteps",
                   v: float) -> tuple[float, str]:
        """The caps on the sub-steps' end speed ``v`` (m/s): the commanded speed, m/s (sent to
        SUMO here), and the cap or emergency that set it ('' if none)."""
        lim = self.limits
        dt = self.dt_s
        note = sub.note
        ctx = sub.ctx
        pp = self.params.plugin
        here = s.here
        v_cmd = v
        floor = max(s.speed_mps - lim.decel_mps2 * dt, 0.0)
        floor_emergency = max(s.speed_mps - lim.emergency_decel_mps2 * dt, 0.0)
        if self.params.plugin.respect_speed_limit and v_cmd > s.allowed_speed_mps:
            # Every phase (follow-up too: the leader may be faster than our limit) stays within
            # the limit, slowing down at most at decel when a lower limit comes into force.
            v_cmd = max(s.allowed_speed_mps, floor)
        if s.leader is not None:
            # Safe speed (SUMO's Krauss rule with tau = one step): the step ends where the
            # vehicle can still stop behind its leader if the leader brakes at the same decel,
            # whether or not the leader is within the radar range the rules see.
            lead_id, lead_gap, lead_v = s.leader
            room = lead_gap - self.standstill_m - _STANDSTILL_MARGIN_M \
                + lead_v * lead_v / (2.0 * lim.decel_mps2)
            safe = stop_speed_mps(room, lim.decel_mps2, dt)
            if v_cmd > safe:
                v_cmd = max(safe, floor_emergency)
                if v_cmd < floor - 1e-9:
                    note = f"emergency: leader {lead_id} {max(lead_gap, 0.0):.0f} m ahead at {lead_v:.1f} m/s"
        if p.present[FRONT] and self.params.plugin.keep_min_gap:
            # Standstill guard: the step never ends inside SUMO's collision distance of the
            # leader, even if the leader brakes at its emergency rate meanwhile.
            v_lead = max(float(p.speed_mps[FRONT]) - _LEADER_EMERGENCY_DECEL_MPS2 * dt, 0.0)
            room = float(p.gap_m[FRONT]) - self.standstill_m - _STANDSTILL_MARGIN_M
            guard = max(room / dt + v_lead, 0.0)
            if v_cmd > guard:
                v_cmd = max(guard, floor_emergency)
                if v_cmd < floor - 1e-9:
                    note = (f"emergency: standstill guard, {max(room, 0.0):.1f} m to "
                            f"{p.vehicle_id('front') or 'the leader'}")
        if here is not None and here.ends:
            cap = stop_speed_mps(here.remaining_m - pp.lane_end_margin_m, pp.lane_end_decel_mps2, dt)
            if v_cmd > cap:
                v_cmd = max(cap, floor)
        for foe in s.merge_foes:
            # Junction merge (PluginParams.merge_yield_headway_s): stop before the conflict area
            # unless the vehicle clears it before the foe with right of way arrives.
            a = lim.accel_mps2
            t_clear = (-s.speed_mps + math.sqrt(s.speed_mps ** 2 + 2.0 * a * foe.ego_exit_m)) / a
            t_foe = max(foe.foe_dist_m, 0.0) / max(foe.foe_speed_mps, 0.1)
            if t_foe >= t_clear + pp.merge_yield_headway_s or foe.foe_yields and \
                    t_foe > foe.ego_dist_m / max(s.speed_mps, 0.1):
                continue                 # clear before it, or (zipper) here first
            cap = stop_speed_mps(foe.ego_dist_m - pp.merge_stop_margin_m, lim.decel_mps2, dt)
            if v_cmd > cap:
                v_cmd = max(cap, floor_emergency)
                note = (f"{'emergency: ' if v_cmd < floor - 1e-9 else ''}yield: {foe.vehicle_id} has "
                        f"right of way at the merge in {foe.ego_dist_m:.0f} m")
        if ctx is not None and ctx.signal_stop:
            # Signal stop (h19): end the step where a stop at the line is still possible at the
            # comfortable signal decel (at most the vehicle's decel); a red light needing more
            # is an emergency (emergencyDecel), named.
            pe = self.params.perception
            cap = stop_speed_mps(view.signal_distance_m - pe.signal_stop_margin_m,
                                 min(pe.signal_decel_mps2, lim.decel_mps2), dt)
            if v_cmd > cap:
                red = view.signal_state == "r"
                v_cmd = max(cap, floor_emergency if red else floor)
                if red and v_cmd < floor - 1e-9:
                    note = f"emergency: signal red in {view.signal_distance_m:.0f} m (h19)"
        if v_cmd < s.speed_mps + self.lon.accel * dt - 1e-9:
            # A cap set the speed: the PI and its jerk state continue from it.
            self.lon.v_ref = min(self.lon.v_ref, v_cmd)
            self.lon.accel = (v_cmd - s.speed_mps) / dt
        if note.startswith("emergency"):
            self.emergencies += 1
        self.conn.vehicle.setSpeed(self.vehicle_id, v_cmd)
        self._last_command_mps = v_cmd
        return v_cmd, note
