"""Every parameter taken from the paper (Sharifi et al., Appl. Sci. 2025), in one typed place.

Units are in the names. Where the paper is silent, the value is ours and the docstring says why.
Use ``default_config()`` to see them all with their documentation.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

KMH = 1.0 / 3.6  #: km/h -> m/s


@dataclass(frozen=True)
class PerceptionParams:
    """How the scene around the AV becomes the paper's predicate vector (§3, Appendix A1)."""

    #: eta_v: |v_TV - v_AV| above it is 'bigger'/'lower', at or below it 'equal' (paper: 5 km/h).
    velocity_threshold_mps: float = 5.0 * KMH
    #: C: a bumper-to-bumper gap above it is safe (backDist_isSafe / frontDist_isSafe); paper: 15 m.
    safe_distance_m: float = 15.0
    #: Longitudinal reach of the front/back sectors (ours; the paper does not state it), m.
    radar_range_m: float = 100.0
    #: A vehicle in an adjacent lane counts as 'left'/'right' (alongside) when its body comes
    #: within this gap of the AV's body, front or back (ours: a lane change needs this room), m.
    side_buffer_m: float = 5.0
    #: Distance reported for an empty sector in the continuous features (the DNNIL normaliser), m.
    empty_distance_m: float = 250.0
    # --- ours: gaps in the adjacent lanes, ``<diagonal sector>Gap_isSafe`` ---------
    # A vehicle behind (ahead) in an adjacent lane leaves a safe gap when its bumper gap to the
    # AV exceeds  gap_min_m + gap_headway_s * v_rear + c * gap_reaction_s + c^2 / (2 b),
    # c = max(closing speed, 0) (behind: v_TV - v_AV; ahead: v_AV - v_TV), v_rear the speed of
    # the rear one of the pair (the TV behind, the AV ahead), b = gap_closing_decel_mps2.
    #: Smallest bumper gap ever accepted in the target lane, m (ours: the side buffer B + 1 m).
    gap_min_m: float = 6.0
    #: Time headway the rear vehicle keeps after the change, s (ours: a short but real headway).
    gap_headway_s: float = 0.5
    #: Time during which the closing speed is not yet being absorbed: the AV reaches the target
    #: lane only about half-way through a lane change (3.5-3.9 m at 1.5 m/s lateral), s.
    gap_reaction_s: float = 1.0
    #: Rate at which the closing speed is absorbed, m/s^2 (ours: the AV's max_accel; recorded
    #: vehicles in replay never brake, so the AV has to match them by accelerating).
    gap_closing_decel_mps2: float = 3.0
    #: Time a lane change needs to take the AV's body out of its follower's path, s: a follower
    #: with a shorter time to collision makes a lane change fatal (``backTtc_isShort``). From
    #: rest at the lateral controller's bounds (2 m/s^2 up to 1.5 m/s) the centre needs 1.64 s to
    #: move one car width (1.9 m: the bodies no longer overlap), plus 0.36 s for the AV's own
    #: braking for its leader during the change (ngsim_us101 s0/e39: a change begun at TTC 1.7 s
    #: was hit 0.6 s later). Was 1.5 s (1.9 m at a constant 1.5 m/s, no ramp).
    lane_clear_time_s: float = 2.0
    #: Vehicles in the adjacent lanes are judged up to this bumper gap, m (beyond the radar range
    #: of the sectors: a vehicle 25 m/s faster needs ~150 m).
    gap_range_m: float = 160.0
    # --- ours: lanes that end, ``lane_isEnding``/``leftLane_isEnding``/... --------
    #: A lane 'ends' when its remaining length ahead of the AV's front bumper is below
    #: v_AV * lane_end_time_s + lane_end_margin_m (time to find a gap and merge at speed), s.
    lane_end_time_s: float = 10.0
    #: Distance part of the lane-end threshold, m (ours: room to stop and still merge).
    lane_end_margin_m: float = 50.0
    # --- ours: vehicles on a lane line ---------------------------------------------
    #: A vehicle counts in every lane its body reaches into by more than this, not only in the
    #: lane of its centre (a car changing lanes, or a wide truck on the line), m. 0.3 m: about
    #: the AV's lateral tracking error, so a car merely off-centre stays in one lane.
    body_overlap_m: float = 0.3
    # --- ours: signals and stopped vehicles ahead (``SIGNAL``/``BLOCKED``) --------
    #: Comfortable deceleration for a signal stop, m/s^2 (below a car's decel, 4.5 in SUMO).
    signal_decel_mps2: float = 3.0
    #: Time and distance parts of the signal range (the stopping distance plus v * time +
    #: margin: a red signal farther ahead does not matter yet), s and m.
    signal_time_s: float = 2.0
    signal_margin_m: float = 20.0
    #: The AV stops this far before the stop line, m.
    signal_stop_margin_m: float = 1.0
    #: A front vehicle slower than this stands in the lane (``front_isStopped``), m/s.
    stopped_speed_mps: float = 2.0
    # --- ours: objects crossing the road ahead (``CROSSING``: a pedestrian) ----------
    # An object ahead that does not move along the road (slower than stopped_speed_mps) but
    # across it (|lateral speed| >= crossing_lateral_speed_mps) crosses the AV's path when its
    # body is within the AV's corridor (the two half widths + crossing_corridor_margin_m of the
    # AV's centre line) or its lateral motion takes it there before the AV has passed it, and
    # its bumper gap is within the stopping range v^2 / (2 crossing_decel_mps2) +
    # v * crossing_time_s + crossing_margin_m (the signal range's form).
    #: Lateral speed above which a standing object is crossing, m/s (ours: half a slow walk).
    crossing_lateral_speed_mps: float = 0.5
    #: Room beside the two bodies within which a crossing object is in the AV's path, m (ours:
    #: the AV's lateral tracking error plus a step of walking).
    crossing_corridor_margin_m: float = 0.5
    #: Deceleration of the stop for a crossing object, m/s^2 (the signal's comfortable value).
    crossing_decel_mps2: float = 3.0
    #: Time and distance parts of the crossing range, s and m (the signal range's values).
    crossing_time_s: float = 2.0
    crossing_margin_m: float = 20.0
    #: The AV stops this far behind a crossing object, m (ours: a person is not a stop line).
    crossing_stop_margin_m: float = 3.0
    # --- ours: vehicles cutting in (``Perception.cut_in``, read by SIL) -----------------
    # A vehicle wholly ahead (bumper gap >= 0) in an adjacent lane, moving along the road (at
    # least stopped_speed_mps), that moves towards the AV's lane at |v_lat| >=
    # cut_in_lateral_speed_mps and whose body enters the AV's corridor (the two half widths +
    # crossing_corridor_margin_m) within cut_in_horizon_s counts in the AV's lane too in
    # ``Perception.cut_in``: SIL's phase rules brake for it while it drifts in, not only once its
    # body is body_overlap_m into the lane, unless the follower makes braking a risk (the
    # rear-threat fallback's trigger; ``SILPolicy.decide``, docs/sil_policy.md "Cut-ins").
    #: Build the cut-in view at all (off by default: with it, SIL has no collision in a preventable
    #: suite case but one at-fault collision in the results/safety rerun, docs/sil_policy.md
    #: "Cut-ins"; off reproduces the stored rows, where SIL brakes for a car once it is in the lane).
    cut_in_view: bool = False
    #: Lateral speed towards the AV's lane above which a vehicle is moving in, m/s (ours: above
    #: the lateral jitter of lane keeping, below the lateral speed of a lane change).
    cut_in_lateral_speed_mps: float = 0.3
    #: Look-ahead of that lateral motion, s (ours: about the first half of a lane change's
    #: lateral move, 3-6 s in highD, so a car counts from early in its move).
    cut_in_horizon_s: float = 3.0


@dataclass(frozen=True)
class LaneEndParams:
    """The SIL aggregation's fallback in a lane that ends (ours): when no change out
    of the lane is allowed, the AV slows so that it can always stop before the lane's end, and
    merges behind the next gap the rules accept (never drives off the end)."""

    #: Deceleration of the lane-end speed profile v_max = sqrt(2 b (D - stop_margin)), D the
    #: remaining length ahead of the front bumper, m/s^2 (ours: comfortable, below max_decel).
    decel_mps2: float = 2.5
    #: The AV stops this far before the lane's end, m.
    stop_margin_m: float = 4.0


@dataclass(frozen=True)
class AbortParams:
    """When the SIL aggregation may abort a lane change in progress (ours).

    An abort steers back to the origin lane and keeps it, so it is a lane-keeping decision: it
    needs the origin lane to be safe to stay in, and the AV to be still able to stay in it."""

    #: An abort for a gap rule (h11/h12) or a risky rule is possible only while the AV's centre
    #: is at most this far from its origin lane's centre, m: half a 3.5 m lane (1.75 m) minus the
    #: lateral stopping distance at the lateral controller's bounds (1.5 m/s at 2 m/s^2: 0.56 m)
    #: minus 0.2 m. Beyond it the centre crosses the line anyway, and the abort becomes a second
    #: lane change back (side-swipes in ngsim_us101 s1/e87, s3/e9; off-road end s4/e6).
    max_offset_m: float = 1.0


@dataclass(frozen=True)
class LongitudinalParams:
    """The three acceleration phases (paper Eq. 'accelerations') and the thrust PID."""

    #: V_d: the catch-up phase's desired speed (paper: 110 km/h).
    desired_speed_mps: float = 110.0 * KMH
    #: C: critical braking distance in the follow-up and brake phases (paper: 15 m). Within a
    #: ``Scenario`` it is always ``PerceptionParams.safe_distance_m`` (one C for both).
    critical_distance_m: float = 15.0
    #: Delta t in the catch-up equation and v_d = v + a*dt (paper: 0.04 s, HighD's frame period).
    dt_s: float = 0.04
    #: Thrust PID on the speed error (paper: Kp, Ki, Kd = 3, 1, 0).
    kp: float = 3.0
    ki: float = 1.0
    kd: float = 0.0
    #: Physical bounds (ours: a passenger car's traction and comfort limits).
    max_accel_mps2: float = 3.0
    max_decel_mps2: float = 8.0
    max_jerk_mps3: float = 15.0
    #: Anti-windup bound on the PID integral term, m/s.
    integral_limit_mps: float = 2.0
    #: Closer than C behind a leader that no phase rule brakes for (the 'match' filler: not
    #: slower by eta_v), the AV drops back to C with this time constant, s (ours; the paper's
    #: rules leave the case open, and holding the gap kept a 0.45 s headway for 15 s:
    #: ngsim_us101 hybrid s3/e98). A gap 6 m short opens at -1.5 m/s^2 at first.
    gap_recovery_time_s: float = 2.0


@dataclass(frozen=True)
class LateralParams:
    """The lateral PID that steers to the target lane centre (paper: Kp, Ki, Kd = 4, 1, 0)."""

    kp: float = 4.0
    ki: float = 1.0
    kd: float = 0.0
    #: Bounds (ours): lateral speed of a brisk but normal lane change, and lateral acceleration.
    max_lateral_speed_mps: float = 1.5
    max_lateral_accel_mps2: float = 2.0
    #: Anti-windup bound on the PID integral term, m*s.
    integral_limit_m_s: float = 1.0
    #: A lane change is complete when the centre is this close to the target lane centre, m.
    arrive_tolerance_m: float = 0.1
    #: No new lane change begins this soon after the last one ended or was aborted (ours:
    #: against flip-flopping between lanes), s.
    lane_change_cooldown_s: float = 2.0
    #: Drop the integral once settled on the centre (ours, against oscillating around it; the
    #: authors' PI keeps it: ``PaperProtocolParams``).
    settle_resets_integral: bool = True


@dataclass(frozen=True)
class AVParams:
    """The ego vehicle (AV): size and SUMO type (ours: a mid-size car like HighD's)."""

    length_m: float = 4.5
    width_m: float = 1.9
    max_speed_mps: float = 50.0


@dataclass(frozen=True)
class PaperProtocolParams:
    """The authors' own evaluation loop (their SIL/train.py with SIL=True driving SIL/libs/agent.py),
    in the pixels of their pygame replay of the highD video frame; metres are derived.

    ``--protocol paper`` uses these; docs/protocols.md compares them point by point with ``strict``.
    Lane tuples are ordered from the rightmost lane of a carriageway to the leftmost (SUMO lane
    index 0 = rightmost): our reading of the authors' lanes is slow on the right, fast on the left.
    """

    #: Scale of the video frame along the road (x), px per metre (1366 px for ~420 m).
    px_per_m_x: float = 3.25
    #: Scale across the road (y), px per metre.
    px_per_m_y: float = 3.27
    #: Where the AV's centre enters (and re-enters) each lap, px from the road's upstream end.
    entry_x_px: float = 15.0
    #: One lap, px: from entry_x_px to where the AV is put back (5 laps = 2,054 m).
    lap_px: float = 1335.0
    #: Laps per episode: the track length is laps x lap.
    laps: int = 5
    #: AV start speed by lane (rightmost first), px/s: 80 / 90 / 100 px/s.
    start_speed_px_s: tuple[float, ...] = (80.0, 90.0, 100.0)
    #: AV desired speed V_d = the maximum of the lane it drives in (rightmost first), px/s.
    lane_max_speed_px_s: tuple[float, ...] = (100.0, 110.0, 120.0)
    #: C, the safe / critical distance of perception and the follow-up phase, px.
    safe_distance_px: float = 15.0
    #: AV box: length along x and width across, px.
    av_length_px: float = 15.0
    av_width_px: float = 8.0
    #: Point 3 (sight): a vehicle is seen when the Euclidean distance from the AV's centre to its
    #: bounding box's top-left corner in the video frame (x left, y up the image: the rear of an
    #: L2R vehicle, the front of an R2L one) is below this, px; own-carriageway lanes only. Only
    #: seen vehicles are perceived (sectors and gap rules) and tested for collisions.
    neighbour_range_px: float = 70.0
    #: Collisions are checked only when the AV's centre is beyond this x, px from the upstream end.
    collision_check_from_px: float = 200.0
    #: Point 5 (starts): recording frame the first episode of a run (episode 0) starts at ...
    start_frame: int = 1
    #: ... and every later episode (the authors' loop starts again at frame 2).
    later_start_frame: int = 2
    #: The authors' code has no acceleration limits; the AV in SUMO is bounded at 1 g (about the
    #: tyre-road friction limit; SUMO's own emergencyDecel default is 9 m/s^2), m/s^2.
    max_accel_mps2: float = 9.81
    max_decel_mps2: float = 9.81
    #: ... and no jerk limit (ours: high enough never to bind at 25 Hz), m/s^3.
    max_jerk_mps3: float = 1000.0
    #: Point 1 (lateral control): their PI on the lateral offset to the target lane centre, output
    #: a lateral speed, with no speed, acceleration or integral bound and no cooldown (gains).
    lateral_kp: float = 4.0
    lateral_ki: float = 2.0
    #: Point 2 (lane-keeping lock-out): more than ``lockout_max_non_lk_steps`` steps with a lane
    #: change among the last ``lockout_window_steps`` force lane keeping (~7.8 s after a change).
    lockout_window_steps: int = 199
    lockout_max_non_lk_steps: int = 5
    #: Point 4 (laps): the distance they log is laps x the frame's width + x, px (420 m per lap).
    frame_width_px: float = 1366.0
    #: Point 8 (``--policy authors``): a lane change only when the leader is closer than C + this, px.
    authors_change_margin_px: float = 5.0
    #: ... a right change only when the AV is also slower than this, px/s.
    authors_right_below_px_s: float = 100.0
    #: ... and the commanded speed is clamped to this range, px/s.
    authors_speed_min_px_s: float = 20.0
    authors_speed_max_px_s: float = 120.0

    def x_m(self, px: float) -> float:
        """A distance along the road, px -> m."""
        return px / self.px_per_m_x

    @property
    def entry_m(self) -> float:
        return self.x_m(self.entry_x_px)

    @property
    def lap_m(self) -> float:
        return self.x_m(self.lap_px)

    @property
    def track_length_m(self) -> float:
        return self.laps * self.lap_m

    @property
    def safe_distance_m(self) -> float:
        return self.x_m(self.safe_distance_px)

    @property
    def av_length_m(self) -> float:
        return self.x_m(self.av_length_px)

    @property
    def av_width_m(self) -> float:
        return self.av_width_px / self.px_per_m_y

    @property
    def neighbour_range_m(self) -> float:
        return self.x_m(self.neighbour_range_px)

    @property
    def collision_check_from_m(self) -> float:
        return self.x_m(self.collision_check_from_px)

    @property
    def frame_width_m(self) -> float:
        return self.x_m(self.frame_width_px)

    def start_frame_of(self, episode: int) -> int:
        """Point 5: the recording frame episode ``episode`` of a run starts at."""
        return self.start_frame if episode == 0 else self.later_start_frame

    def lane_speed_index(self, lane: int, n_lanes: int) -> int:
        """Which entry of the per-lane tuples lane ``lane`` (0 = rightmost) of ``n_lanes`` gets:
        the leftmost lanes get the last (fastest) entries, any further-right lane the first."""
        k = len(self.start_speed_px_s)
        return min(max(lane - (n_lanes - k), 0), k - 1)

    def start_speed_mps(self, lane: int, n_lanes: int) -> float:
        return self.x_m(self.start_speed_px_s[self.lane_speed_index(lane, n_lanes)])

    def desired_speed_mps(self, lane: int, n_lanes: int) -> float:
        return self.x_m(self.lane_max_speed_px_s[self.lane_speed_index(lane, n_lanes)])


@dataclass(frozen=True)
class RegimeParams:
    """The traffic regime at an episode's start, from the recorded vehicles on the AV's
    carriageway within the recorded road at the start time (ours; HCM-style thresholds).

    Congested when the space-mean speed is below ``congested_speed_mps`` or the density is
    above ``congested_density_veh_km_lane``; else free flow.
    """

    #: 60 km/h: below it a motorway is in congested flow (the usual highD / HCM breakpoint).
    congested_speed_mps: float = 60.0 * KMH
    #: Density above which flow is congested even at speed (HCM level of service F: 28 pc/km/lane).
    congested_density_veh_km_lane: float = 28.0


@dataclass(frozen=True)
class SafetyParams:
    """Surrogate safety measures reported per episode (ours; common thresholds in AV evaluation)."""

    #: An episode whose minimum TTC to the leader is below this counts as a critical encounter, s.
    critical_ttc_s: float = 1.5
    #: An episode whose minimum time headway to the leader is below this counts as tailgating, s.
    critical_headway_s: float = 0.5



@dataclass(frozen=True)
class SurrogateParams:
    """What the AV does to others: time-exposed / time-integrated TTC (TET / TIT,
    Minderhoud & Bovy 2001, as in FHWA's SSAM) and the decelerations it induces in SUMO-driven
    followers (``sil_sumo.episode.observers.SurrogateObserver``)."""

    #: TTC*: a pair whose time to collision is at or below it is exposed (SSAM's default 1.5 s), s.
    ttc_threshold_s: float = 1.5
    #: An induced deceleration is counted within this time after an AV lane change or AV brake, s.
    induced_window_s: float = 5.0
    #: A follower's deceleration above it is a hard induced brake (3 m/s^2), m/s^2.
    induced_decel_mps2: float = 3.0
    #: ... and above it a severe one (4.5 m/s^2), m/s^2.
    induced_severe_decel_mps2: float = 4.5
    #: The AV 'brakes' when its acceleration is at or below minus this (ours: well beyond the
    #: speed controller's ripple, a clear brake light), m/s^2.
    av_brake_mps2: float = 1.0
    #: The AV's follower is the nearest vehicle behind it in its lane within this bumper gap, m.
    follower_range_m: float = 100.0


@dataclass(frozen=True)
class RSSParams:
    """Responsibility-Sensitive Safety (Shalev-Shwartz et al. 2017) through the ad-rss library
    (``sil_sumo.episode.rss``). Values: CARLA's RSS sensor defaults for the ego and other
    vehicles (docs/rss.md cites them); accelerations are magnitudes here, the library's sign
    convention (brakes negative) is applied where they are handed over."""

    #: rho: response time of the AV, s.
    ego_response_time_s: float = 1.0
    #: rho of the other vehicles, s (CARLA: 2 s for others, a human's slower reaction).
    other_response_time_s: float = 2.0
    #: a_max,accel: longitudinal acceleration during the response time, m/s^2.
    accel_max_mps2: float = 3.5
    #: b_max: the strongest braking anyone may apply (the front vehicle's), m/s^2.
    brake_max_mps2: float = 8.0
    #: b_min: the braking the rear vehicle is sure to apply after its response time, m/s^2.
    brake_min_mps2: float = 4.0
    #: b_min,correct: braking of a vehicle on its correct lane in opposite-direction cases, m/s^2.
    brake_min_correct_mps2: float = 3.0
    #: Lateral acceleration during the response time, m/s^2.
    lat_accel_max_mps2: float = 0.2
    #: Lateral braking after it, m/s^2.
    lat_brake_min_mps2: float = 0.8
    #: mu: lateral fluctuation margin, m.
    lateral_fluctuation_margin_m: float = 0.1
    #: Neighbours farther than this bumper gap (along the road) are not checked, m (ours: beyond
    #: any RSS distance at 130 km/h with these values: ~210 m for a stopped leader).
    range_m: float = 250.0
    #: Only neighbours within this many lanes of the AV's are checked (ours: the AV's own lane
    #: and the adjacent ones are the only ones its own actions can make dangerous).
    lanes_around: int = 1
    #: Tolerance on the AV's acceleration against the proper response's range (numerical noise
    #: of the speed integration), m/s^2.
    accel_tolerance_mps2: float = 0.05


@dataclass(frozen=True)
class CCParams:
    """The "competent and careful" (CC) human driver of UN R157 (ALKS) Annex 4 Appendix 3, the
    regulation's reference for which collisions are preventable (docs/benchmark.md cites every
    value: the regulation, Mattas et al. 2022, esmini's ReferenceDriver).

    A risk is perceived ``perception_time_s`` after its onset: a vehicle beside moving towards
    the AV's lane by more than ``wandering_m`` (cut-in) or its leader moving out by as much
    (cut-out), or the leader decelerating harder than ``lead_decel_onset_mps2``; then, when the
    situation is critical (time to collision below ``critical_ttc_s`` or time headway below
    ``critical_thw_s``), the driver reacts after ``reaction_time_s`` (only lifting off the
    throttle, ``release_decel_mps2``) and brakes at up to ``max_decel_g`` g, reached within
    ``brake_ramp_s``, until it is no longer closing in on the hazard or stops."""

    #: Lateral wandering distance: a lateral movement below it is normal lane keeping, m.
    wandering_m: float = 0.375
    #: Risk perception time after the onset, s.
    perception_time_s: float = 0.4
    #: Reaction time (from the perceived risk to braking), s.
    reaction_time_s: float = 0.75
    #: Full braking deceleration, in g (9.81 m/s^2).
    max_decel_g: float = 0.774
    #: Time in which braking rises from 0 to full, s (jerk = full / ramp: 12.65 m/s^3).
    brake_ramp_s: float = 0.6
    #: Deceleration while reacting: the foot leaves the throttle, m/s^2 (esmini's value).
    release_decel_mps2: float = 0.4
    #: A leader decelerating harder than this is a perceived risk, m/s^2 (esmini's reading).
    lead_decel_onset_mps2: float = 5.0
    #: The situation is critical below these, s (esmini's reading of the regulation).
    critical_ttc_s: float = 2.0
    critical_thw_s: float = 2.0
    #: Ours: a time to collision to the leader below critical_ttc_s is also a risk onset (a
    #: leader braking more gently than lead_decel_onset_mps2 becomes noticeable that way).
    ttc_onset: bool = True
    #: Ours: following the leader needing more than comfort_decel_mps2 is a risk onset too
    #: (its braking has become noticeable: more than cruising absorbs).
    demand_onset: bool = True
    # --- ours: how the CC driver cruises outside a risk (the regulation's model only reacts) --
    #: Minimum following distance while cruising: standstill part, m, and time part, s
    #: (esmini's 2 m + 2 s x v).
    min_gap_m: float = 2.0
    min_gap_time_s: float = 2.0
    #: Speed tracking towards V_d (time constant, s) and relative-speed gain behind a leader, 1/s.
    speed_time_constant_s: float = 2.0
    relative_speed_gain_per_s: float = 1.0
    #: Gap gain when closer than the minimum following distance, 1/s^2 (small: the driver
    #: drops back gently, as a careful human, without braking hard).
    gap_gain_per_s2: float = 0.01
    #: Comfort bounds while cruising, m/s^2.
    comfort_accel_mps2: float = 2.0
    comfort_decel_mps2: float = 3.0
    #: Ours: where its lane ends, the CC driver (which never changes lanes) stops this far
    #: before the end, m.
    lane_end_stop_margin_m: float = 4.0

    @property
    def max_decel_mps2(self) -> float:
        return self.max_decel_g * 9.81

    @property
    def jerk_mps3(self) -> float:
        return self.max_decel_mps2 / self.brake_ramp_s


@dataclass(frozen=True)
class AllParams:
    """Every parameter group together, as ``default_config()`` returns it (``Config`` is the same class)."""

    perception: PerceptionParams = field(default_factory=PerceptionParams)
    longitudinal: LongitudinalParams = field(default_factory=LongitudinalParams)
    lateral: LateralParams = field(default_factory=LateralParams)
    lane_end: LaneEndParams = field(default_factory=LaneEndParams)
    av: AVParams = field(default_factory=AVParams)


#: The former name of ``AllParams`` (public: the plug-in docs name it).
Config = AllParams


def default_config() -> dict[str, Any]:
    """The default parameters as a nested dict (units in the key names)."""
    return asdict(AllParams())


def describe() -> str:
    """A readable listing of every parameter with its default value."""
    lines = []
    for group in fields(AllParams):
        obj = group.default_factory()  # type: ignore[misc,operator]
        lines.append(f"[{group.name}]  {(type(obj).__doc__ or '').strip()}")
        for f in fields(obj):
            lines.append(f"  {f.name} = {getattr(obj, f.name)!r}")
    return "\n".join(lines)


def problems(params: PerceptionParams | LongitudinalParams | LateralParams) -> list[tuple[str, str]]:
    """(field, what is wrong) for every value of ``params`` outside its valid range; empty when valid.

    The one check of these parameters: the scenario loader reports the first problem with its
    file and section, and ``SILController`` with its own message."""
    out: list[tuple[str, str]] = []
    if isinstance(params, PerceptionParams):
        for key in ("velocity_threshold_mps", "safe_distance_m", "radar_range_m", "empty_distance_m"):
            if not getattr(params, key) > 0:
                out.append((key, "must be > 0"))
        for key in ("side_buffer_m", "body_overlap_m"):
            if getattr(params, key) < 0:
                out.append((key, "must be >= 0"))
        if params.radar_range_m > params.empty_distance_m:
            out.append(("radar_range_m", "must not exceed empty_distance_m"))
    elif isinstance(params, LongitudinalParams):
        for key in ("dt_s", "max_accel_mps2", "max_decel_mps2", "max_jerk_mps3", "gap_recovery_time_s"):
            if not getattr(params, key) > 0:
                out.append((key, "dt_s, the bounds and the gap recovery time must be > 0"))
    elif isinstance(params, LateralParams):
        for key in ("max_lateral_speed_mps", "max_lateral_accel_mps2"):
            if not getattr(params, key) > 0:
                out.append((key, "bounds must be > 0"))
    return out
