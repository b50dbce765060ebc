"""Parameters of SIL as a plug-in controller on any SUMO network (ours; the paper drives straight
highways only). The paper's perception and longitudinal parameters come from ``sil_sumo.core.params``."""
from __future__ import annotations

from dataclasses import dataclass, field

from sil_sumo.core.params import LongitudinalParams, PerceptionParams

#: speedMode used for the controlled vehicle: bit 3 (right of way at intersections) + bit 4
#: (brake for red lights) = 24. Bits 0-2 (safe speed to the leader, max accel, max decel) are
#: off, so SUMO applies SIL's commanded speed unchanged except at junctions and red lights,
#: which the paper's highway rules do not cover.
SPEED_MODE = 0b011000
#: laneChangeMode: no lane change of SUMO's own (strategic, cooperative, speed-gain and
#: keep-right bits 0-7 all 0); bits 8-9 = 2: a TraCI change request is carried out when the
#: gaps to the new leader and follower are safe by SUMO's lane-change model (SIL's rules
#: decide; SUMO's gap check is a second guard). Not 3 (768): under the sublane model
#: (``--lateral-resolution``) mode 768 blocks TraCI requests; 512 completes them under LC2013,
#: SL2015 and continuous lane changing (DESIGN §8; ``tests/plugin/test_plugin_studies.py``).
LANE_CHANGE_MODE = 0b10_0000_0000
#: laneChangeMode of a route change SUMO did not carry out ``route_change_retries`` times, while
#: SIL's gap predicates (h11/h12) hold for the target lane: bits 8-9 = 1, SUMO only avoids
#: immediate collisions (a vehicle must not stand at a lane end).
FORCED_LANE_CHANGE_MODE = 0b01_0000_0000


@dataclass(frozen=True)
class PluginParams:
    """How the controller maps SIL's decisions onto SUMO's lanes, routes and lane changes."""

    #: A lane change is requested from SUMO for this long (``changeLane`` duration), s; the
    #: controller holds it until the vehicle is in the target lane or this time has passed.
    lane_change_request_s: float = 3.0
    #: Lane-end look-ahead: a lane must let the route continue at least
    #: max(lane_end_lookahead_m, lane_end_lookahead_s * speed) per lane change still needed
    #: after entering it, else it counts as not valid (ramps, lane drops, turn lanes), m and s.
    lane_end_lookahead_m: float = 120.0
    lane_end_lookahead_s: float = 8.0
    #: Within this many look-aheads of its end a lane the route cannot follow is left as soon as
    #: the side is not fatal by SIL's rules (a route lane change), even against SIL's choice.
    route_change_urgency: float = 1.5
    #: Comfortable deceleration used to stop before the end of a lane the route cannot follow
    #: when the lane change has not been possible yet, m/s^2.
    lane_end_decel_mps2: float = 3.0
    #: Deceleration with which lower speed limits ahead (junction turns, slower edges) are
    #: anticipated when capping V_d, m/s^2.
    anticipation_decel_mps2: float = 2.0
    #: Keep SUMO's standstill distance: the phase equations see the bumper gap minus the
    #: vehicle's minGap x ``collision.mingap-factor`` (SUMO counts a gap below it as a
    #: collision), so SIL stops that far behind its leader.
    keep_min_gap: bool = True
    #: Stop this far before such a lane end, m.
    lane_end_margin_m: float = 3.0
    #: Cap SIL's desired speed V_d at the lane's speed limit times the vehicle's speedFactor
    #: (SUMO's ``getAllowedSpeed``) and at the vehicle's maxSpeed.
    respect_speed_limit: bool = True
    #: SIL's V_d is the vehicle's own desired speed in the study (lane limit x its speedFactor,
    #: capped by its maxSpeed), as SUMO's model drives it, not the paper's 110 km/h (the HighD
    #: episodes' V_d): a study compares vehicles at their own desired speeds.
    vehicle_desired_speed: bool = True
    #: Extra range beyond radar_range_m asked from SUMO's leader/follower queries (covers the
    #: vehicle lengths the sector gaps subtract), m.
    query_margin_m: float = 20.0
    #: Route facts (SUMO's best lanes and next links) are re-read on a new edge or lane and at
    #: least this often (rerouting devices change routes), s.
    route_refresh_s: float = 2.0
    #: The control period of the paper's thrust PI (HighD's 25 Hz): a SUMO step longer than
    #: this is integrated in ceil(step / substep_s) sub-steps, re-evaluating the decision's
    #: a_x along the step, and the speed reached at its end is commanded (exact for the step:
    #: SUMO applies it), s.
    substep_s: float = 0.04
    #: The vehicle's limits, m/s^2: None reads them from SUMO (the vType's accel, decel,
    #: emergencyDecel); a value overrides. Commands stay within accel/decel; emergencyDecel
    #: only in an emergency the explanation names (the brake phase h10, a red light, the
    #: standstill guard or a lane end needing more than decel).
    accel_mps2: float | None = None
    decel_mps2: float | None = None
    emergency_decel_mps2: float | None = None
    #: A route lane change that SUMO has not carried out after this many requests in a row
    #: (each ``lane_change_request_s`` long) is asked for with laneChangeMode 256 (SUMO only
    #: avoids immediate collisions) while the vehicle slows towards the lane end to find a gap.
    route_change_retries: int = 2
    #: Below this speed (a queue at the lane end) SIL's gap rules (h11/h12) no longer veto an
    #: urgent route lane change: the request goes to SUMO, whose own gap check (mode 512, then
    #: 256 after ``route_change_retries``) decides, as SUMO's drivers squeeze into a slow queue;
    #: the rules' gap demand assumes a follower that does not brake for the merge, m/s.
    route_change_queue_speed_mps: float = 5.0
    #: Junction merges: a foe with right of way (``Surroundings.merge_foes``) that reaches the
    #: conflict area less than this after the vehicle could have cleared it (accelerating at
    #: its accel) makes the vehicle stop before the conflict area, s (SUMO's right of way at
    #: the link does not separate two vehicles that enter a merge together).
    merge_yield_headway_s: float = 1.0
    #: ... stopping this far before the conflict area, m.
    merge_stop_margin_m: float = 1.0
    #: The paper's critical distance C (15 m, learned on motorways at 30 m/s) becomes
    #: min(C, max(critical_min_m, critical_headway_s x speed)) in the plug-in, for the
    #: perception (frontDist/backDist_isSafe) and the phase equations: in queues and city
    #: traffic SIL stopped 15 m behind its leader where SUMO's drivers keep their minGap, and
    #: missed greens a queue of SUMO cars got through; s (None: the paper's constant C) and m
    #: (beyond SUMO's standstill distance, which the phase equations already keep).
    critical_headway_s: float | None = 1.0
    critical_min_m: float = 2.0
    #: Continuous lane changing (sublane model, --lanechange.duration): SIL's rules see the
    #: vehicle SUMO may insert at the start of an adjacent lane of a source edge
    #: (``sil_sumo.plugin.insertion``), at that lane's speed limit x ``insertion_speed_factor``
    #: (departSpeed="max" is the limit x the vehicle's speedFactor; SUMO's default speedDev 0.1
    #: is cut at 2 deviations: <= 1.2).
    watch_insertions: bool = True
    insertion_speed_factor: float = 1.2


@dataclass(frozen=True)
class ControllerParams:
    """Everything ``SILController`` reads: the paper's perception and longitudinal parameters and
    the plug-in's own (the controlled vehicle's size and speed limits are read from SUMO)."""

    perception: PerceptionParams = field(default_factory=PerceptionParams)
    longitudinal: LongitudinalParams = field(default_factory=LongitudinalParams)
    plugin: PluginParams = field(default_factory=PluginParams)
