"""The paper's perception predicates (Appendix A1), by name, in one canonical order.

The same names are used by perception (the boolean vector computed every step), by the
knowledge-acquisition datasets and the ILP learner (body predicates), and by the SIL policy
(rules compiled over this vector). One list, so a learned rule runs unchanged in simulation.
"""
from __future__ import annotations

#: The eight sectors around the AV; left/right are relative to the driving direction.
SECTORS: tuple[str, ...] = (
    "front", "frontRight", "right", "backRight", "back", "backLeft", "left", "frontLeft",
)

#: Relative-speed classes of the vehicle in a sector (threshold eta_v on v_TV - v_AV).
VELOCITY_CLASSES: tuple[str, ...] = ("isBigger", "isEqual", "isLower")

BUSY: tuple[str, ...] = tuple(f"{s}_isBusy" for s in SECTORS)
VALID: tuple[str, ...] = ("right_isValid", "left_isValid")
VELOCITY: tuple[str, ...] = tuple(f"{s}Vel_{c}" for s in SECTORS for c in VELOCITY_CLASSES)
DISTANCE: tuple[str, ...] = ("backDist_isSafe", "frontDist_isSafe")

#: Ours: the gap to every vehicle behind / ahead in an adjacent lane is longer than
#: the gap needed at the current speeds (``sil_sumo.core.perception``, ``PerceptionParams``):
#: gap_m > gap_min_m + c * gap_reaction_s + c^2 / (2 * gap_closing_decel_mps2), c = the closing
#: speed (follower minus AV behind, AV minus leader ahead), 0 when they separate. True when no
#: vehicle is within ``gap_range_m``. Diagonal sectors only: alongside is h1/h2's business.
GAP: tuple[str, ...] = ("backRightGap_isSafe", "frontRightGap_isSafe",
                        "backLeftGap_isSafe", "frontLeftGap_isSafe")
#: Ours: the vehicles behind in the AV's own lane that close in on it leave a gap
#: > gap_min_m + c * gap_reaction_s + c^2 / (2 * gap_closing_decel_mps2) (no headway term: the
#: follower chose its headway; c = max(v_TV - v_AV, 0), a vehicle not closing in is safe).
#: ``backTtc_isShort``: that vehicle reaches the AV (gap / c) within lane_clear_time_s, before
#: a lane change begun now could take the AV out of its lane: starting one is fatal.
BACK_GAP: tuple[str, ...] = ("backGap_isSafe", "backTtc_isShort")
#: Ours: the AV's lane / its left / its right neighbour lane ends ahead within the
#: speed-dependent distance v * lane_end_time_s + lane_end_margin_m (remaining length measured
#: from the AV's front bumper; a lane that continues to the end of the road never 'ends').
LANE_END: tuple[str, ...] = ("lane_isEnding", "leftLane_isEnding", "rightLane_isEnding")

#: Ours (SUMO studies with traffic lights): the next signal on the AV's route is red
#: (or red-yellow) / yellow and its stop line is within the signal range
#: v * signal_time_s + v^2 / (2 signal_decel_mps2) + signal_margin_m ahead of the front
#: bumper; ``signalDist_isStoppable``: the AV can stop signal_stop_margin_m before that line
#: braking at signal_decel_mps2 (v^2 / (2 b) <= D - margin). False without a signal ahead.
SIGNAL: tuple[str, ...] = ("signal_isRed", "signal_isYellow", "signalDist_isStoppable")
#: Ours: the vehicle in the front sector stands or crawls (slower than
#: stopped_speed_mps): a vehicle stopped in the lane, a queue, a breakdown.
BLOCKED: tuple[str, ...] = ("front_isStopped",)
#: Ours: an object ahead that stands on the road but moves across it (a pedestrian) is in the
#: AV's path, or walks into it before the AV has passed, within the stopping range
#: v^2 / (2 crossing_decel_mps2) + v * crossing_time_s + crossing_margin_m (``PerceptionParams``).
#: Over every object ahead, not only the front sector's: it is seen while it still walks in
#: an adjacent lane, and after it has left the front sector for the lane it walks into.
CROSSING: tuple[str, ...] = ("crossing_isAhead",)

#: Every base predicate, in the order of the perception predicate vector (the paper's A1
#: predicates first, at their historical positions, then ours).
PREDICATES: tuple[str, ...] = (BUSY + VALID + VELOCITY + DISTANCE + GAP + BACK_GAP + LANE_END + SIGNAL + BLOCKED
                               + CROSSING)

#: Position of each predicate in the perception predicate vector.
INDEX: dict[str, int] = {name: i for i, name in enumerate(PREDICATES)}

#: The ten rule heads of the paper (h1-h10), in the paper's §3.2 order.
HEADS: tuple[str, ...] = (
    "rlc_isFatal", "llc_isFatal",
    "rlc_isRisky", "llc_isRisky", "lk_isRisky",
    "llc_isBetter", "rlc_isBetter",
    "reachDesiredSpeed", "reachFrontSpeed", "brake",
)

#: Our additions, h11-h17, learned the paper's way from their own labelled datasets:
#: a lane change into a gap the vehicles there cannot absorb is fatal (h11 RLC, h12 LLC); a
#: lane change into a lane that ends is risky (h13 RLC, h14 LLC); leaving a lane that ends is
#: mandatory (h15 LLC, h16 RLC: left first, the paper's LLC priority); keeping the lane while a
#: vehicle behind closes in faster than the gap allows is risky (h17); beginning any lane change
#: the follower would hit before it completes is fatal (h18).
SAFETY_HEADS: tuple[str, ...] = (
    "rlcGap_isFatal", "llcGap_isFatal",
    "rlcLaneEnd_isRisky", "llcLaneEnd_isRisky",
    "llc_isMandatory", "rlc_isMandatory",
    "lkGap_isRisky", "lc_isTooLate",
)

#: Ours, h19-h20, learned the same way: stop for the next signal (h19: red, or
#: yellow while the AV can still stop comfortably); a right lane change is better when the
#: vehicle ahead stands in the lane, the right side is free and no red signal explains the
#: standstill (h20: passing a stopped vehicle on either side; a moving leader is still passed
#: on the left only, h6/h7).
#: h21, learned the same way: stop for an object crossing the road ahead (h21: a pedestrian on
#: or walking into the AV's path within the stopping range; the stopping profile ends
#: crossing_stop_margin_m behind it, whatever the lane action).
ROAD_HEADS: tuple[str, ...] = ("signal_isStop", "rlcBlocked_isBetter", "crossing_isStop")

#: The optional heads (a rule base without one still runs: it never holds), h11-h21.
OPTIONAL_HEADS: tuple[str, ...] = SAFETY_HEADS + ROAD_HEADS

#: Every rule head of a SIL rule base, h1-h21.
ALL_HEADS: tuple[str, ...] = HEADS + SAFETY_HEADS + ROAD_HEADS
