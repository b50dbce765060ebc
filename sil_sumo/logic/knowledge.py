"""Knowledge acquisition (paper §3.1): the labelled induction datasets, in Popper's format:
the paper's ten (h1-h10) and our eight on gaps and lanes that end (h11-h18).

Each dataset enumerates every assignment of ten perception predicates (2^10 = 1024 scenarios,
constants ``s0``..``s1023``) and labels each scenario with an *expert labelling function* written
from the paper's prose definitions of fatal, risky and efficient lane changes and of the three
acceleration phases (never from the learned rules). Predicates that a dataset does not enumerate
take the value of an empty, ordinary road: sector empty, no velocity class, distance safe, lane
valid (a busy sector not enumerated for its velocity is 'equal', as perception would compute).

Physically inconsistent scenarios (busy sector in a lane that does not exist, a velocity class or
an unsafe distance without a vehicle, two velocity classes at once) are *kept* by default: the
expert definitions are conjunctive ("a vehicle is in backRight AND faster"), so their label is
well defined, and keeping them gives exactly 1024 scenarios and the paper's N+/N- for h1, h2, h6,
h7, h8. ``inconsistent="drop"`` removes them instead (fewer scenarios; the minimal rule is then
shorter, e.g. ``backRightVel_isBigger`` alone, and equivalent on every consistent scenario).
"""
from __future__ import annotations

import hashlib
import os
import random
import shutil
import tempfile
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Callable, Iterable, Mapping

from sil_sumo.core.predicates import (
    ALL_HEADS,
    BLOCKED,
    BUSY,
    CROSSING,
    DISTANCE,
    GAP,
    LANE_END,
    PREDICATES,
    SECTORS,
    SIGNAL,
    VALID,
    VELOCITY_CLASSES,
)

Scenario = Mapping[str, bool]

#: Noise levels of the paper's Appendix table (fraction of labels flipped), and its seed.
NOISE_LEVELS: tuple[float, ...] = (0.02, 0.05, 0.10, 0.20)
NOISE_SEED: int = 42

_RIGHT_SECTORS = ("frontRight", "right", "backRight")
_LEFT_SECTORS = ("frontLeft", "left", "backLeft")


# ------------------------------------------------------------- expert labelling functions
def rlc_is_fatal(s: Scenario) -> bool:
    """Fatal RLC: 'if a TV is present in the right section, or if that section is marked as
    invalid, performing an RLC action is deemed unsafe due to the high risk of collision'."""
    return s["right_isBusy"] or not s["right_isValid"]


def llc_is_fatal(s: Scenario) -> bool:
    """Fatal LLC: a TV in the left section, or the left section invalid."""
    return s["left_isBusy"] or not s["left_isValid"]


def rlc_is_risky(s: Scenario) -> bool:
    """Risky RLC: 'a vehicle in the backRight section with a higher velocity than the AV, or the
    frontRight section occupied by a slower-moving vehicle'."""
    return (s["backRight_isBusy"] and s["backRightVel_isBigger"]) or \
        (s["frontRight_isBusy"] and s["frontRightVel_isLower"])


def llc_is_risky(s: Scenario) -> bool:
    """Risky LLC: a faster vehicle in backLeft, or a slower vehicle in frontLeft."""
    return (s["backLeft_isBusy"] and s["backLeftVel_isBigger"]) or \
        (s["frontLeft_isBusy"] and s["frontLeftVel_isLower"])


def lk_is_risky(s: Scenario) -> bool:
    """Risky LK: 'a TV is present in the back section, the distance to the AV is unsafe, and the
    TV is approaching at a higher velocity'."""
    return s["back_isBusy"] and not s["backDist_isSafe"] and s["backVel_isBigger"]


def llc_is_better(s: Scenario) -> bool:
    """Efficient LLC: the AV must overtake a front vehicle and the left lane (left and frontLeft)
    is clear: 'if both RLC and LLC are viable, the AV should prefer LLC'."""
    return s["front_isBusy"] and not s["left_isBusy"] and not s["frontLeft_isBusy"]


def rlc_is_better(s: Scenario) -> bool:
    """Efficient RLC: overtaking is needed, LLC is not feasible (left and frontLeft busy) and the
    right side (right, frontRight) is clear: 'RLC should be considered only when LLC is not'."""
    return (s["front_isBusy"] and s["left_isBusy"] and s["frontLeft_isBusy"]
            and not s["right_isBusy"] and not s["frontRight_isBusy"])


def reach_desired_speed(s: Scenario) -> bool:
    """Catch-up phase: 'applies when the front sector is unoccupied'."""
    return not s["front_isBusy"]


def reach_front_speed(s: Scenario) -> bool:
    """Follow-up phase: 'a TV occupies the front sector and the longitudinal distance between the
    AV and the TV is considered safe'."""
    return s["front_isBusy"] and s["frontDist_isSafe"]


def brake(s: Scenario) -> bool:
    """Brake phase: a vehicle in front, 'D falls below a critical threshold C' (distance not
    safe) 'and is traveling at a higher speed than the front TV' (front vehicle slower)."""
    return s["front_isBusy"] and not s["frontDist_isSafe"] and s["frontVel_isLower"]


# --- ours: gaps and lane ends ---------------------------------------------------
def rlc_gap_is_fatal(s: Scenario) -> bool:
    """Fatal RLC by gap: a vehicle behind or ahead in the right lane is closer than the gap
    it needs at the current speeds (``backRightGap_isSafe``/``frontRightGap_isSafe`` false):
    changing in front of / behind it leaves no room to absorb the closing speed."""
    return not s["backRightGap_isSafe"] or not s["frontRightGap_isSafe"]


def llc_gap_is_fatal(s: Scenario) -> bool:
    """Fatal LLC by gap: the same for the left lane."""
    return not s["backLeftGap_isSafe"] or not s["frontLeftGap_isSafe"]


def lc_is_too_late(s: Scenario) -> bool:
    """Too late to change lanes: the vehicle behind in the AV's own lane reaches it before a
    lane change begun now takes the AV out of the lane (``backTtc_isShort``); it would hit the
    AV's side instead of its rear. (About the origin lane: it forbids beginning a change, it
    never aborts one - an abort drives back into that vehicle's path.)"""
    return s["backTtc_isShort"]


def rlc_lane_end_is_risky(s: Scenario) -> bool:
    """Risky RLC: the right lane ends ahead within the speed-dependent distance: entering it
    forces a merge back soon (the US-101 auxiliary lane)."""
    return s["rightLane_isEnding"]


def llc_lane_end_is_risky(s: Scenario) -> bool:
    """Risky LLC: the left lane ends ahead within the speed-dependent distance."""
    return s["leftLane_isEnding"]


def llc_is_mandatory(s: Scenario) -> bool:
    """Mandatory LLC: the AV's lane ends ahead, and a left lane exists that does not end."""
    return s["lane_isEnding"] and s["left_isValid"] and not s["leftLane_isEnding"]


def rlc_is_mandatory(s: Scenario) -> bool:
    """Mandatory RLC: the AV's lane ends ahead, a right lane exists that does not end, and no
    left lane that does not end is there (LLC first, the paper's priority)."""
    return (s["lane_isEnding"] and s["right_isValid"] and not s["rightLane_isEnding"]
            and (not s["left_isValid"] or s["leftLane_isEnding"]))


def lk_gap_is_risky(s: Scenario) -> bool:
    """Risky LK by gap: a vehicle behind in the AV's lane closes in faster than its gap can
    absorb (``backGap_isSafe`` false): keeping the lane waits for a rear-end collision (replayed
    vehicles never brake), so a safe lane change is better - long before the gap falls below C."""
    return not s["backGap_isSafe"]


def signal_is_stop(s: Scenario) -> bool:
    """Stop for the signal (ours): the next signal is red within the signal range,
    or yellow while the AV can still stop before the line at a comfortable deceleration (a
    driver who cannot passes on yellow, as the traffic rules allow)."""
    return s["signal_isRed"] or (s["signal_isYellow"] and s["signalDist_isStoppable"])


def rlc_blocked_is_better(s: Scenario) -> bool:
    """Passing a stopped vehicle on the right (ours): the vehicle ahead stands in the
    lane, the right side (alongside and ahead) is free, and no red signal explains the
    standstill (a queue at a light is not overtaken)."""
    return s["front_isStopped"] and not s["right_isBusy"] and not s["frontRight_isBusy"] \
        and not s["signal_isRed"]


def crossing_is_stop(s: Scenario) -> bool:
    """Stop for an object crossing ahead (ours): a pedestrian on the AV's path, or walking into
    it before the AV has passed, within the stopping range is stopped for whatever else the
    scene holds (a free front sector, a free lane beside, a green road): an evasive lane change
    goes where it walks, and it is hit as soon as it leaves the front sector."""
    return s["crossing_isAhead"]


@dataclass(frozen=True)
class DatasetSpec:
    """One induction dataset: head, the ten enumerated predicates, the expert labelling."""

    head: str
    #: The paper's dataset category and action (Table 'rules').
    category: str
    action: str
    #: Enumerated predicates (2^len scenarios); the relevant ones first, then distractors.
    enumerated: tuple[str, ...]
    label: Callable[[Scenario], bool]
    #: The paper's Table 'rules': N_BP, N+, N- (for the comparison in docs and benchmark).
    paper_nbp: int
    paper_pos: int
    paper_neg: int
    #: Hypothesis label in the paper's text (h1-h10, text order == HEADS order).
    text_label: str
    #: Hypothesis label in the paper's Table 'rules' (differs for h3-h7).
    table_label: str


_SPECS: tuple[DatasetSpec, ...] = (
    DatasetSpec("rlc_isFatal", "Fatal Lane Changing", "RLC",
                ("right_isBusy", "right_isValid", "front_isBusy", "frontRight_isBusy",
                 "backRight_isBusy", "back_isBusy", "backLeft_isBusy", "left_isBusy",
                 "frontLeft_isBusy", "left_isValid"),
                rlc_is_fatal, 38, 768, 256, "h1", "h1"),
    DatasetSpec("llc_isFatal", "Fatal Lane Changing", "LLC",
                ("left_isBusy", "left_isValid", "front_isBusy", "frontLeft_isBusy",
                 "backLeft_isBusy", "back_isBusy", "backRight_isBusy", "right_isBusy",
                 "frontRight_isBusy", "right_isValid"),
                llc_is_fatal, 38, 768, 256, "h2", "h2"),
    DatasetSpec("rlc_isRisky", "Risky Lane Changing", "RLC",
                ("backRight_isBusy", "backRightVel_isBigger", "frontRight_isBusy",
                 "frontRightVel_isLower", "backRightVel_isLower", "frontRightVel_isBigger",
                 "backRightVel_isEqual", "frontRightVel_isEqual", "right_isBusy",
                 "right_isValid"),
                rlc_is_risky, 38, 320, 704, "h3", "h4"),
    DatasetSpec("llc_isRisky", "Risky Lane Changing", "LLC",
                ("backLeft_isBusy", "backLeftVel_isBigger", "frontLeft_isBusy",
                 "frontLeftVel_isLower", "backLeftVel_isLower", "frontLeftVel_isBigger",
                 "backLeftVel_isEqual", "frontLeftVel_isEqual", "left_isBusy", "left_isValid"),
                llc_is_risky, 38, 308, 717, "h4", "h5"),
    DatasetSpec("lk_isRisky", "Risky Lane Changing", "LK",
                ("back_isBusy", "backDist_isSafe", "backVel_isBigger", "backVel_isEqual",
                 "backVel_isLower", "front_isBusy", "frontDist_isSafe", "frontVel_isLower",
                 "backLeft_isBusy", "backRight_isBusy"),
                lk_is_risky, 43, 87, 937, "h5", "h3"),
    DatasetSpec("llc_isBetter", "Efficient Lane Changing", "LLC",
                ("front_isBusy", "left_isBusy", "frontLeft_isBusy", "right_isBusy",
                 "frontRight_isBusy", "backLeft_isBusy", "backRight_isBusy", "back_isBusy",
                 "left_isValid", "right_isValid"),
                llc_is_better, 25, 128, 896, "h6", "h7"),
    DatasetSpec("rlc_isBetter", "Efficient Lane Changing", "RLC",
                ("front_isBusy", "left_isBusy", "frontLeft_isBusy", "right_isBusy",
                 "frontRight_isBusy", "backLeft_isBusy", "backRight_isBusy", "back_isBusy",
                 "left_isValid", "right_isValid"),
                rlc_is_better, 25, 32, 992, "h7", "h6"),
    DatasetSpec("reachDesiredSpeed", "Smooth Longitudinal Velocity", "Catch-up",
                ("front_isBusy", "frontDist_isSafe", "frontVel_isBigger", "frontVel_isEqual",
                 "frontVel_isLower", "back_isBusy", "backDist_isSafe", "backVel_isBigger",
                 "left_isBusy", "right_isBusy"),
                reach_desired_speed, 43, 512, 512, "h8", "h8"),
    DatasetSpec("reachFrontSpeed", "Smooth Longitudinal Velocity", "Follow-up",
                ("front_isBusy", "frontDist_isSafe", "frontVel_isBigger", "frontVel_isEqual",
                 "frontVel_isLower", "back_isBusy", "backDist_isSafe", "backVel_isBigger",
                 "left_isBusy", "right_isBusy"),
                reach_front_speed, 43, 253, 771, "h9", "h9"),
    DatasetSpec("brake", "Smooth Longitudinal Velocity", "Brake",
                ("front_isBusy", "frontDist_isSafe", "frontVel_isBigger", "frontVel_isEqual",
                 "frontVel_isLower", "back_isBusy", "backDist_isSafe", "backVel_isBigger",
                 "left_isBusy", "right_isBusy"),
                brake, 43, 253, 771, "h10", "h10"),
    # Ours: not in the paper (paper_* = 0); distractors are the predicates a rule
    # on the same side might wrongly use (busy sectors, speed classes, the other side's gaps).
    DatasetSpec("rlcGap_isFatal", "Fatal Lane Changing (gap)", "RLC",
                ("backRightGap_isSafe", "frontRightGap_isSafe", "backRight_isBusy",
                 "frontRight_isBusy", "backRightVel_isBigger", "frontRightVel_isLower",
                 "right_isBusy", "right_isValid", "backLeftGap_isSafe", "frontLeftGap_isSafe"),
                rlc_gap_is_fatal, 0, 0, 0, "h11", "-"),
    DatasetSpec("llcGap_isFatal", "Fatal Lane Changing (gap)", "LLC",
                ("backLeftGap_isSafe", "frontLeftGap_isSafe", "backLeft_isBusy",
                 "frontLeft_isBusy", "backLeftVel_isBigger", "frontLeftVel_isLower",
                 "left_isBusy", "left_isValid", "backRightGap_isSafe", "frontRightGap_isSafe"),
                llc_gap_is_fatal, 0, 0, 0, "h12", "-"),
    DatasetSpec("rlcLaneEnd_isRisky", "Risky Lane Changing (lane end)", "RLC",
                ("rightLane_isEnding", "lane_isEnding", "leftLane_isEnding", "right_isValid",
                 "left_isValid", "right_isBusy", "frontRight_isBusy", "backRight_isBusy",
                 "front_isBusy", "backRightGap_isSafe"),
                rlc_lane_end_is_risky, 0, 0, 0, "h13", "-"),
    DatasetSpec("llcLaneEnd_isRisky", "Risky Lane Changing (lane end)", "LLC",
                ("leftLane_isEnding", "lane_isEnding", "rightLane_isEnding", "left_isValid",
                 "right_isValid", "left_isBusy", "frontLeft_isBusy", "backLeft_isBusy",
                 "front_isBusy", "backLeftGap_isSafe"),
                llc_lane_end_is_risky, 0, 0, 0, "h14", "-"),
    DatasetSpec("llc_isMandatory", "Mandatory Lane Changing", "LLC",
                ("lane_isEnding", "left_isValid", "leftLane_isEnding", "right_isValid",
                 "rightLane_isEnding", "left_isBusy", "front_isBusy", "frontLeft_isBusy",
                 "backLeftGap_isSafe", "frontDist_isSafe"),
                llc_is_mandatory, 0, 0, 0, "h15", "-"),
    DatasetSpec("rlc_isMandatory", "Mandatory Lane Changing", "RLC",
                ("lane_isEnding", "right_isValid", "rightLane_isEnding", "left_isValid",
                 "leftLane_isEnding", "right_isBusy", "front_isBusy", "frontRight_isBusy",
                 "backRightGap_isSafe", "frontDist_isSafe"),
                rlc_is_mandatory, 0, 0, 0, "h16", "-"),
    DatasetSpec("lkGap_isRisky", "Risky Lane Changing (gap)", "LK",
                ("backGap_isSafe", "back_isBusy", "backVel_isBigger", "backDist_isSafe",
                 "front_isBusy", "frontDist_isSafe", "frontVel_isLower", "backLeftGap_isSafe",
                 "backRightGap_isSafe", "lane_isEnding"),
                lk_gap_is_risky, 0, 0, 0, "h17", "-"),
    DatasetSpec("lc_isTooLate", "Fatal Lane Changing (follower)", "RLC/LLC",
                ("backTtc_isShort", "backGap_isSafe", "back_isBusy", "backVel_isBigger",
                 "backDist_isSafe", "right_isBusy", "left_isBusy", "backRightGap_isSafe",
                 "backLeftGap_isSafe", "front_isBusy"),
                lc_is_too_late, 0, 0, 0, "h18", "-"),
    # Ours: signals and stopped vehicles in SUMO studies.
    DatasetSpec("signal_isStop", "Signal", "Stop",
                ("signal_isRed", "signal_isYellow", "signalDist_isStoppable", "front_isBusy",
                 "frontDist_isSafe", "frontVel_isLower", "lane_isEnding", "back_isBusy",
                 "front_isStopped", "left_isBusy"),
                signal_is_stop, 0, 0, 0, "h19", "-"),
    DatasetSpec("rlcBlocked_isBetter", "Efficient Lane Changing (blocked lane)", "RLC",
                ("front_isStopped", "right_isBusy", "frontRight_isBusy", "signal_isRed",
                 "front_isBusy", "left_isBusy", "frontLeft_isBusy", "backRight_isBusy",
                 "signal_isYellow", "frontVel_isLower"),
                rlc_blocked_is_better, 0, 0, 0, "h20", "-"),
    DatasetSpec("crossing_isStop", "Crossing object", "Stop",
                ("crossing_isAhead", "front_isBusy", "frontDist_isSafe", "frontVel_isLower",
                 "front_isStopped", "left_isBusy", "right_isBusy", "frontLeft_isBusy",
                 "frontRight_isBusy", "signal_isRed"),
                crossing_is_stop, 0, 0, 0, "h21", "-"),
)

#: Dataset specification per head, in ALL_HEADS order (the paper's h1-h10, then ours).
SPECS: dict[str, DatasetSpec] = {s.head: s for s in _SPECS}
assert tuple(SPECS) == ALL_HEADS


# --------------------------------------------------------------------------- scenarios
def _complete(assigned: dict[str, bool], enumerated: frozenset[str]) -> dict[str, bool]:
    """Fill the predicates a dataset does not enumerate with an ordinary road's values."""
    s = dict(assigned)
    for b in BUSY:
        s.setdefault(b, False)
    for v in VALID:
        s.setdefault(v, True)
    for sector in SECTORS:
        names = [f"{sector}Vel_{c}" for c in VELOCITY_CLASSES]
        if any(n in enumerated for n in names):
            for n in names:
                s.setdefault(n, False)
        else:  # not enumerated: 'equal' when the sector is busy, as perception computes it
            for n in names:
                s[n] = bool(s[f"{sector}_isBusy"]) and n.endswith("isEqual")
    for d in DISTANCE + GAP + ("backGap_isSafe",):
        s.setdefault(d, True)
    s.setdefault("backTtc_isShort", False)
    for e in LANE_END + SIGNAL + BLOCKED + CROSSING:
        s.setdefault(e, False)
    return s


def is_consistent(s: Scenario) -> bool:
    """True when perception could produce the scenario (see module docstring)."""
    for side, sectors in (("right", _RIGHT_SECTORS), ("left", _LEFT_SECTORS)):
        if not s[f"{side}_isValid"] and any(s[f"{x}_isBusy"] for x in sectors):
            return False
    for sector in SECTORS:
        classes = sum(bool(s[f"{sector}Vel_{c}"]) for c in VELOCITY_CLASSES)
        if classes != (1 if s[f"{sector}_isBusy"] else 0):
            return False
    for d, sector in (("backDist_isSafe", "back"), ("frontDist_isSafe", "front"),
                      ("backGap_isSafe", "back")):
        if not s[d] and not s[f"{sector}_isBusy"]:
            return False
    if s["backTtc_isShort"] and s["backGap_isSafe"]:   # a follower that short is never safe
        return False
    if s["signal_isRed"] and s["signal_isYellow"]:     # one signal, one state
        return False
    if s["front_isStopped"] and not s["front_isBusy"]:
        return False
    # An invalid side is never seen: its gaps are safe and it never 'ends'.
    for side, gaps in (("right", ("backRightGap_isSafe", "frontRightGap_isSafe")),
                       ("left", ("backLeftGap_isSafe", "frontLeftGap_isSafe"))):
        if not s[f"{side}_isValid"] and (not all(s[g] for g in gaps) or s[f"{side}Lane_isEnding"]):
            return False
    return True


def _random_fill(assigned: dict[str, bool], enumerated: frozenset[str],
                 rng: random.Random) -> dict[str, bool]:
    """Fill the non-enumerated predicates with random but physically consistent values
    (a stress test: every candidate predicate varies, none is relevant)."""
    s = dict(assigned)
    for side in ("right", "left"):
        s.setdefault(f"{side}_isValid", rng.random() < 0.8)
    lane_of = {x: "right" for x in _RIGHT_SECTORS} | {x: "left" for x in _LEFT_SECTORS}
    for sector in SECTORS:
        b = f"{sector}_isBusy"
        if b not in s:
            side = lane_of.get(sector)
            s[b] = (side is None or s[f"{side}_isValid"]) and rng.random() < 0.5
        names = [f"{sector}Vel_{c}" for c in VELOCITY_CLASSES]
        if not any(n in enumerated for n in names):
            pick = rng.randrange(3)
            for i, n in enumerate(names):
                s[n] = bool(s[b]) and i == pick
        else:
            for n in names:
                s.setdefault(n, False)
    for d, sector in (("backDist_isSafe", "back"), ("frontDist_isSafe", "front")):
        s.setdefault(d, (not s[f"{sector}_isBusy"]) or rng.random() < 0.5)
    for g in GAP:
        side = "left" if "Left" in g else "right"
        s.setdefault(g, (not s[f"{side}_isValid"]) or rng.random() < 0.7)
    s.setdefault("backGap_isSafe", (not s["back_isBusy"]) or rng.random() < 0.7)
    s.setdefault("backTtc_isShort", (not s["backGap_isSafe"]) and rng.random() < 0.5)
    s.setdefault("lane_isEnding", rng.random() < 0.2)
    for side in ("left", "right"):
        s.setdefault(f"{side}Lane_isEnding", s[f"{side}_isValid"] and rng.random() < 0.2)
    red = rng.random() < 0.2
    s.setdefault("signal_isRed", red)
    s.setdefault("signal_isYellow", not s["signal_isRed"] and rng.random() < 0.1)
    s.setdefault("signalDist_isStoppable", rng.random() < 0.5)
    s.setdefault("front_isStopped", s["front_isBusy"] and rng.random() < 0.2)
    s.setdefault("crossing_isAhead", rng.random() < 0.1)
    return s


def scenarios(spec: DatasetSpec, inconsistent: str = "keep", fill: str = "road",
              seed: int = NOISE_SEED) -> list[dict[str, bool]]:
    """Every assignment of the enumerated predicates (first predicate = most significant bit);
    the others from an ordinary road (``fill="road"``) or random (``"random"``, seeded)."""
    if inconsistent not in ("keep", "drop"):
        raise ValueError("inconsistent must be 'keep' or 'drop'")
    if fill not in ("road", "random"):
        raise ValueError("fill must be 'road' or 'random'")
    enum = frozenset(spec.enumerated)
    rng = random.Random(seed)
    out = []
    for bits in product((False, True), repeat=len(spec.enumerated)):
        assigned = dict(zip(spec.enumerated, bits))
        s = _complete(assigned, enum) if fill == "road" else _random_fill(assigned, enum, rng)
        if inconsistent == "drop" and not is_consistent(s):
            continue
        out.append(s)
    return out


def flip_labels(labels: list[bool], fraction: float, seed: int = NOISE_SEED) -> list[bool]:
    """Flip ``round(fraction * n)`` labels chosen uniformly without replacement (``random.Random(seed)``)."""
    k = round(fraction * len(labels))
    idx = random.Random(seed).sample(range(len(labels)), k)
    out = list(labels)
    for i in idx:
        out[i] = not out[i]
    return out


# ------------------------------------------------------------------------------ writing
def _derived(name: str) -> tuple[str, str] | None:
    """Derived negation predicate of a base predicate: (derived name, base name)."""
    if name.endswith("_isBusy"):
        return name[: -len("_isBusy")] + "_isFree", name
    if name.endswith("_isValid"):
        return name[: -len("_isValid")] + "_isInvalid", name
    if name.endswith("Dist_isSafe") or name.endswith("Gap_isSafe"):
        return name[: -len("_isSafe")] + "_isUnsafe", name
    if name.endswith("_isEnding"):
        return name[: -len("_isEnding")] + "_isContinuing", name
    if name.startswith("signal_is"):
        return "signal_isNot" + name[len("signal_is"):], name
    if name == "signalDist_isStoppable":
        return "signalDist_isTooShort", name
    if name.endswith("_isStopped"):
        return name[: -len("_isStopped")] + "_isMoving", name
    if name == "crossing_isAhead":
        return "crossing_isNotAhead", name
    return None


@dataclass(frozen=True)
class Dataset:
    """A generated task: scenarios, labels and the text of its three Popper files."""

    spec: DatasetSpec
    scenarios: tuple[dict[str, bool], ...]
    labels: tuple[bool, ...]
    clean_labels: tuple[bool, ...]
    noise: float
    full_bias: bool
    files: dict[str, str] = field(repr=False)

    @property
    def n_pos(self) -> int:
        return sum(self.labels)

    @property
    def n_neg(self) -> int:
        return len(self.labels) - self.n_pos

    def sha256(self) -> str:
        """Digest of bias.pl + bk.pl + exs.pl (the provenance of a learned rule)."""
        return files_sha256(self.files)

    def write(self, folder: str | os.PathLike) -> Path:
        """Write bias.pl, bk.pl, exs.pl atomically (a temporary folder renamed into place)."""
        return write_task(folder, self.files)


def files_sha256(files: Mapping[str, str]) -> str:
    h = hashlib.sha256()
    for name in ("bias.pl", "bk.pl", "exs.pl"):
        h.update(name.encode())
        h.update(b"\0")
        h.update(files[name].encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


def write_task(folder: str | os.PathLike, files: Mapping[str, str]) -> Path:
    """Write a task folder atomically: nothing half-written if interrupted."""
    dest = Path(folder)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8", newline="\n")
        if dest.exists():
            old = dest.with_name(f".{dest.name}.old")
            if old.exists():
                shutil.rmtree(old)
            dest.rename(old)
            tmp.rename(dest)
            shutil.rmtree(old)
        else:
            tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dest


def make_dataset(head: str, *, noise: float = 0.0, seed: int = NOISE_SEED,
                 full_bias: bool = False, inconsistent: str = "keep",
                 fill: str = "road") -> Dataset:
    """Generate one task; ``full_bias`` declares all base predicates (and their derived
    negations) instead of the dataset's ten; ``noise`` flips that fraction of labels;
    ``fill="random"`` gives the non-enumerated predicates random consistent values."""
    if head not in SPECS:
        raise ValueError(f"unknown head {head!r}; expected one of {', '.join(ALL_HEADS)}")
    spec = SPECS[head]
    scen = scenarios(spec, inconsistent, fill, seed)
    clean = [bool(spec.label(s)) for s in scen]
    labels = flip_labels(clean, noise, seed) if noise > 0 else list(clean)
    declared = list(PREDICATES) if full_bias else list(spec.enumerated)
    files = {
        "bias.pl": _bias_text(spec, declared, noise, full_bias),
        "bk.pl": _bk_text(spec, scen, declared),
        "exs.pl": _exs_text(spec, labels, noise),
    }
    return Dataset(spec, tuple(scen), tuple(labels), tuple(clean), noise, full_bias, files)


def _bias_text(spec: DatasetSpec, declared: list[str], noise: float, full: bool) -> str:
    lines = [f"% SIL knowledge acquisition: {spec.category} / {spec.action} "
             f"(paper {spec.text_label}; Table 'rules' {spec.table_label}).",
             f"% Candidate body predicates: {'all base predicates' if full else 'enumerated'}"
             f" plus their derived negations. Generated by sil_sumo.logic.knowledge.",
             f"head_pred({spec.head},1).",
             f"type({spec.head},(scenario,))."]
    for name in declared:
        lines.append(f"body_pred({name},1).")
    for name in declared:
        d = _derived(name)
        if d:
            lines.append(f"body_pred({d[0]},1).")
    return "\n".join(lines) + "\n"


def _bk_text(spec: DatasetSpec, scen: list[dict[str, bool]], declared: list[str]) -> str:
    lines = [f"% Background knowledge: {len(scen)} scenarios over "
             f"{', '.join(spec.enumerated)}.",
             ":- style_check(-discontiguous).",
             ":- dynamic " + ", ".join(f"{n}/1" for n in declared) + "."]
    for i, s in enumerate(scen):
        lines.append(f"scenario(s{i}).")
        lines.extend(f"{n}(s{i})." for n in declared if s[n])
    lines.append("% Derived predicates (negation as failure).")
    for name in declared:
        d = _derived(name)
        if d:
            lines.append(f"{d[0]}(X):-not({d[1]}(X)),!.")
    return "\n".join(lines) + "\n"


def _exs_text(spec: DatasetSpec, labels: list[bool], noise: float) -> str:
    lines = [f"% Examples for {spec.head}: {sum(labels)} positive, "
             f"{len(labels) - sum(labels)} negative"
             + (f", {noise:.0%} of labels flipped (seed {NOISE_SEED})." if noise else ".")]
    lines.extend(f"{'pos' if y else 'neg'}({spec.head}(s{i}))." for i, y in enumerate(labels))
    return "\n".join(lines) + "\n"


def task_name(head: str, noise: float = 0.0, full_bias: bool = False) -> str:
    """Folder name of a generated task: ``rlc_isFatal``, ``rlc_isFatal_noise05``, ``..._full``."""
    name = head
    if noise:
        name += f"_noise{round(noise * 100):02d}"
    if full_bias:
        name += "_full"
    return name


def write_all(root: str | os.PathLike, *, heads: Iterable[str] = ALL_HEADS,
              noise_levels: Iterable[float] = (0.0, *NOISE_LEVELS), full_bias: bool = True,
              inconsistent: str = "keep") -> list[Path]:
    """Write every task folder under ``root`` (clean, noisy copies and full-bias variants)."""
    out = []
    for head in heads:
        for noise in noise_levels:
            ds = make_dataset(head, noise=noise, inconsistent=inconsistent)
            out.append(ds.write(Path(root) / task_name(head, noise)))
        if full_bias:
            ds = make_dataset(head, full_bias=True, inconsistent=inconsistent)
            out.append(ds.write(Path(root) / task_name(head, 0.0, True)))
    return out
