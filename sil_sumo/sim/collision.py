"""Collisions of record: exact oriented-box overlap of the AV with every vehicle, and who is at fault.

SUMO without the sublane model checks collisions per lane only (docs/architecture.md), so the metric of
record is our own overlap test, ``overlaps``: separating-axis theorem on oriented rectangles,
vectorised over all vehicles after a cheap pre-filter (the other's bounding circle projected on
the AV's axes). Each AV collision is then explained by ``classify`` (rules in its docstring) as a
``CollisionRecord``. Pure numpy, no SUMO: the caller gathers positions (body centres; SUMO
reports front bumpers, see ``Box.from_front``). SUMO's own collision list is the cross-check.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Union

import numpy as np

__all__ = [
    "Box", "CollisionParams", "CollisionRecord", "KINDS", "overlaps", "classify",
    "REAR_ENDED", "INTO_LEADER", "SIDE_SWIPE_AV_LC", "SIDE_SWIPE_OTHER_LC", "CUT_IN",
    "OTHER_CUT_IN", "OTHER",
]

#: Bodies closer than this to touching are not overlapping (absorbs rounding of rotations), m.
TOUCH_TOLERANCE_M = 1e-9

REAR_ENDED = "rear_ended"                     # the other hit the AV's rear: behind and faster
INTO_LEADER = "into_leader"                   # the AV hit the vehicle ahead
SIDE_SWIPE_AV_LC = "side_swipe_av_lc"         # the AV moved laterally into the other
SIDE_SWIPE_OTHER_LC = "side_swipe_other_lc"   # the other moved laterally into the AV
CUT_IN = "cut_in"                             # the AV cut in and was hit from behind
OTHER_CUT_IN = "other_cut_in"                 # the other cut in ahead of the AV and was hit
OTHER = "other"                               # none of the above explains the geometry
#: Every collision class ``classify`` returns.
KINDS: tuple[str, ...] = (REAR_ENDED, INTO_LEADER, SIDE_SWIPE_AV_LC, SIDE_SWIPE_OTHER_LC, CUT_IN,
                          OTHER_CUT_IN, OTHER)


@dataclass(frozen=True)
class CollisionParams:
    """Thresholds of the collision classification (ours; the paper only counts collisions)."""

    #: A rear hit within this time after the AV's lane change ended is the AV's cut-in, s
    #: (about a follower's reaction plus braking time at highway gaps).
    cut_in_window_s: float = 3.0
    #: Lateral speed above which a vehicle counts as moving sideways into the other, m/s
    #: (lane keeping jitter in HighD stays below it; a lane change is ~0.5-1.5 m/s).
    lateral_speed_threshold_mps: float = 0.2
    #: A reactive follower rear-ending an AV that braked harder than this is the AV's fault
    #: (a brake-check; SUMO's default passenger decel is 4.5 m/s^2), m/s^2.
    brake_check_decel_mps2: float = 4.5
    #: A vehicle behind an AV that is mid lane change is in the lane the AV moves into (a cut-in)
    #: only when it is offset that way by more than this; nearer the AV's own line it is the
    #: follower in the origin lane (a rear-end), m.
    cut_in_lateral_m: float = 0.5


_DEFAULT_PARAMS = CollisionParams()


@dataclass(frozen=True)
class Box:
    """Oriented rectangles: centres (m, SUMO frame), navigational heading (deg: 0 north,
    clockwise, 90 = +x), length along the heading and width across it (m). Arrays of length n."""

    x_m: np.ndarray
    y_m: np.ndarray
    heading_deg: np.ndarray
    length_m: np.ndarray
    width_m: np.ndarray

    def __post_init__(self) -> None:
        n = None
        for name in ("x_m", "y_m", "heading_deg", "length_m", "width_m"):
            raw = getattr(self, name)
            arr = np.atleast_1d(np.asarray(raw, dtype=np.float64))
            if arr is not raw:
                object.__setattr__(self, name, arr)
            if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
                raise ValueError(f"Box.{name}: shape {arr.shape} does not match x_m ({n},)")
            n = arr.shape[0] if n is None else n

    def __len__(self) -> int:
        return int(self.x_m.shape[0])

    @classmethod
    def from_front(cls, x_front_m: Any, y_front_m: Any, heading_deg: Any, length_m: Any,
                   width_m: Any) -> "Box":
        """Boxes from SUMO positions, which are front-bumper centres."""
        h = np.radians(np.asarray(heading_deg, dtype=np.float64))
        half = 0.5 * np.asarray(length_m, dtype=np.float64)
        return cls(np.asarray(x_front_m, dtype=np.float64) - half * np.sin(h),
                   np.asarray(y_front_m, dtype=np.float64) - half * np.cos(h),
                   heading_deg, length_m, width_m)

    def corners(self) -> np.ndarray:
        """Corners (n, 4, 2), counter-clockwise from the front-left (for plots and tests)."""
        h = np.radians(self.heading_deg)
        ux, uy = np.sin(h), np.cos(h)
        lx, ly = -uy, ux
        out = np.empty((len(self), 4, 2))
        for k, (a, b) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
            out[:, k, 0] = self.x_m + a * 0.5 * self.length_m * ux + b * 0.5 * self.width_m * lx
            out[:, k, 1] = self.y_m + a * 0.5 * self.length_m * uy + b * 0.5 * self.width_m * ly
        return out


BoxLike = Union[Box, tuple[float, float, float, float, float]]


def _scalar_box(b: BoxLike) -> tuple[float, float, float, float, float]:
    if isinstance(b, Box):
        if len(b) != 1:
            raise ValueError(f"expected one box, got {len(b)}")
        return (float(b.x_m[0]), float(b.y_m[0]), float(b.heading_deg[0]), float(b.length_m[0]),
                float(b.width_m[0]))
    x, y, h, length, width = b
    return float(x), float(y), float(h), float(length), float(width)


#: Up to this many pre-filter survivors are tested one by one (fewer numpy calls: faster).
_SCALAR_MAX = 4


def _sat_overlap(dl: float, dt: float, dx: float, dy: float, el2: float, ew2: float, he: float,
                 ol2: float, ow2: float, oh: float) -> bool:
    """Separating-axis test of one pair: offsets in the ego frame (dl, dt) and SUMO frame."""
    c, s = abs(math.cos(oh - he)), abs(math.sin(oh - he))
    tol = TOUCH_TOLERANCE_M
    if abs(dl) >= el2 + ol2 * c + ow2 * s - tol or abs(dt) >= ew2 + ol2 * s + ow2 * c - tol:
        return False
    oux, ouy = math.sin(oh), math.cos(oh)
    return (abs(dx * oux + dy * ouy) < ol2 + el2 * c + ew2 * s - tol
            and abs(dy * oux - dx * ouy) < ow2 + el2 * s + ew2 * c - tol)


def overlaps(ego: BoxLike, others: Box | np.ndarray, y_m: np.ndarray | None = None,
             heading_deg: np.ndarray | None = None, length_m: np.ndarray | None = None,
             width_m: np.ndarray | None = None) -> np.ndarray:
    """Which of the other boxes overlap ``ego`` (bool, shape (n,)); exact for oriented rectangles.

    ``ego`` is a Box of one or a tuple (x_m, y_m, heading_deg, length_m, width_m); the others
    are a ``Box`` or, to skip building one, five equal-length arrays
    ``overlaps(ego, x_m, y_m, heading_deg, length_m, width_m)``. Separating axis theorem on the
    four edge normals; bodies that only touch (edges or corners meet, within
    ``TOUCH_TOLERANCE_M``) do not overlap. Vehicles whose bounding circle clears the AV along
    one of its axes (e.g. a car centred in the next lane) are rejected before any trigonometry.
    """
    ex, ey, eh, el, ew = _scalar_box(ego)
    if isinstance(others, Box):
        ox, oy, oh, ol, ow = (others.x_m, others.y_m, others.heading_deg, others.length_m,
                              others.width_m)
    else:
        if y_m is None or heading_deg is None or length_m is None or width_m is None:
            raise TypeError("overlaps: pass a Box or all five arrays x, y, heading, length, width")
        ox, oy, oh, ol, ow = (np.asarray(a, dtype=np.float64)
                              for a in (others, y_m, heading_deg, length_m, width_m))
    n = ox.shape[0]
    result = np.zeros(n, dtype=bool)
    if n == 0:
        return result
    he = math.radians(eh)
    ux, uy = math.sin(he), math.cos(he)  # ego heading; its left normal is (-uy, ux)
    el2, ew2 = 0.5 * el, 0.5 * ew
    if n <= _SCALAR_MAX:
        # A few boxes (the usual case: the AV's close neighbours): the same arithmetic on plain
        # floats, one by one, costs less than the numpy calls below.
        radii = np.hypot(ol, ow).tolist()
        for i, (x, y, h, L, W, r) in enumerate(zip(ox.tolist(), oy.tolist(), oh.tolist(), ol.tolist(),
                                                   ow.tolist(), radii)):
            dx, dy = x - ex, y - ey
            dl = dx * ux + dy * uy
            dt = dy * ux - dx * uy
            r *= 0.5
            if abs(dl) < el2 + r and abs(dt) < ew2 + r:
                result[i] = _sat_overlap(dl, dt, dx, dy, el2, ew2, he, 0.5 * L, 0.5 * W, math.radians(h))
        return result
    dx = ox - ex
    dy = oy - ey
    dl = dx * ux
    dl += dy * uy  # offset along the ego heading
    dt = dy * ux
    dt -= dx * uy  # offset to the ego's left
    # Pre-filter (conservative): the other's bounding circle clears the ego along one ego axis.
    radius = np.hypot(ol, ow)
    radius *= 0.5
    near = np.flatnonzero((np.abs(dl) < el2 + radius) & (np.abs(dt) < ew2 + radius))
    if near.size == 0:
        return result
    if near.size <= _SCALAR_MAX:
        for i in near.tolist():
            result[i] = _sat_overlap(float(dl[i]), float(dt[i]), float(dx[i]), float(dy[i]),
                                     el2, ew2, he, 0.5 * float(ol[i]), 0.5 * float(ow[i]),
                                     math.radians(float(oh[i])))
        return result
    dl, dt = dl[near], dt[near]
    dx, dy = dx[near], dy[near]
    ol = 0.5 * ol[near]
    ow = 0.5 * ow[near]
    oh = np.radians(oh[near])
    delta = oh - he
    c = np.abs(np.cos(delta))
    s = np.abs(np.sin(delta))
    tol = TOUCH_TOLERANCE_M
    # Ego axes: longitudinal and lateral offsets vs ego half extent + other's projected extent.
    sep = np.abs(dl) >= el2 + ol * c + ow * s - tol
    sep |= np.abs(dt) >= ew2 + ol * s + ow * c - tol
    # Other's axes.
    oux, ouy = np.sin(oh), np.cos(oh)
    sep |= np.abs(dx * oux + dy * ouy) >= ol + el2 * c + ew2 * s - tol
    sep |= np.abs(dy * oux - dx * ouy) >= ow + el2 * s + ew2 * c - tol
    result[near] = ~sep
    return result


@dataclass(frozen=True)
class CollisionRecord:
    """One AV collision, its class, fault, and the geometry (AV frame) that decided them."""

    #: One of KINDS.
    kind: str
    #: The AV's fault (see ``classify``).
    at_fault: bool
    #: "longitudinal" (front/rear contact) or "lateral" (side contact).
    contact: str
    #: Other's centre relative to the AV's: along the AV's heading (+ ahead) and left of it, m.
    ds_m: float
    dy_m: float
    #: Penetration of the bodies along / across the AV's heading (projected extents), m.
    longitudinal_overlap_m: float
    lateral_overlap_m: float
    ego_speed_mps: float
    #: The other's speed along the AV's heading, m/s.
    other_speed_mps: float
    #: Speed at which the two close along the contact direction, m/s (+ = approaching).
    closing_speed_mps: float
    #: Lateral speeds (+ = left), m/s, and the parts of them directed at the other vehicle.
    ego_lateral_speed_mps: float
    other_lateral_speed_mps: float
    ego_lateral_toward_mps: float
    other_lateral_toward_mps: float
    ego_changing_lanes: bool
    time_since_lane_change_s: float
    other_replayed: bool
    other_id: str = ""
    time_s: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        """A flat row for result tables."""
        return asdict(self)


def classify(ego: BoxLike, ego_speed_mps: float, ego_lateral_speed_mps: float,
             ego_changing_lanes: bool, time_since_lane_change_s: float | None,
             other: BoxLike, other_speed_mps: float, other_lateral_speed_mps: float,
             other_replayed: bool, params: CollisionParams = _DEFAULT_PARAMS, *,
             ego_accel_mps2: float | None = None, other_id: str = "",
             time_s: float = math.nan, step_s: float = 0.0) -> CollisionRecord:
    """Class and fault of one AV-vehicle collision (boxes as in ``overlaps``).

    Speeds are along each vehicle's heading (m/s); lateral speeds are road-frame, + = left of
    the driving direction (m/s); ``time_since_lane_change_s`` is since the AV's last lane change
    ended (None or inf: never); ``step_s``: the contact was found after a step of this length
    (s), and the other's side is where it was at the step's start, by the lateral speeds (a car
    that jumps a lane in one step, as SUMO's lane changes do, can land beyond the AV's centre).
    Rules, in order, with thr = ``lateral_speed_threshold_mps``:

    1. contact is *lateral* if the bodies interpenetrate less across the AV's heading than along
       it, else *longitudinal*. "Toward" lateral speeds are the parts aimed at the other vehicle.
    2. lateral: the AV moves into the other (mid lane change toward it, or faster than thr toward
       it) and at least as fast as the other moves toward it -> ``side_swipe_av_lc`` (fault);
       else the other moves toward the AV faster than thr -> ``side_swipe_other_lc`` (no fault);
       else ``other`` (fault only if the AV is mid lane change).
    3. longitudinal, other ahead (ds > 0): the other moves toward the AV laterally faster than
       thr -> ``other_cut_in`` (no fault); else ``into_leader`` (fault).
    4. longitudinal, other behind: the AV is mid lane change toward its side (the other offset
       that way by more than ``cut_in_lateral_m``) or ended one within ``cut_in_window_s`` ->
       ``cut_in`` (fault); else the other is faster -> ``rear_ended``
       (no fault, unless the follower is reactive, not replayed, and the AV braked harder than
       ``brake_check_decel_mps2``); else ``other`` (no fault).
    """
    ex, ey, eh, el, ew = _scalar_box(ego)
    ox, oy, oh, ol, ow = _scalar_box(other)
    he = math.radians(eh)
    ux, uy = math.sin(he), math.cos(he)
    dx, dy_ = ox - ex, oy - ey
    ds = dx * ux + dy_ * uy
    dy = dy_ * ux - dx * uy
    delta = math.radians(oh - eh)
    c, s = abs(math.cos(delta)), abs(math.sin(delta))
    lon_overlap = 0.5 * el + 0.5 * (ol * c + ow * s) - abs(ds)
    lat_overlap = 0.5 * ew + 0.5 * (ol * s + ow * c) - abs(dy)
    v_e = float(ego_speed_mps)
    v_o = float(other_speed_mps) * math.cos(delta)
    dy_before = dy - (float(other_lateral_speed_mps) - float(ego_lateral_speed_mps)) * float(step_s)
    side = 1.0 if dy_before >= 0 else -1.0  # the other is (was) left (+) or right (-) of the AV
    ego_toward = float(ego_lateral_speed_mps) * side
    other_toward = -float(other_lateral_speed_mps) * side
    t_lc = math.inf if time_since_lane_change_s is None else float(time_since_lane_change_s)
    thr = params.lateral_speed_threshold_mps
    changing = bool(ego_changing_lanes)

    if lat_overlap < lon_overlap:
        contact = "lateral"
        closing = ego_toward + other_toward
        av_moves = (changing and ego_toward > 0) or ego_toward > thr
        if av_moves and ego_toward >= other_toward:
            kind, fault = SIDE_SWIPE_AV_LC, True
        elif other_toward > thr:
            kind, fault = SIDE_SWIPE_OTHER_LC, False
        else:
            kind, fault = OTHER, changing
    elif ds > 0:
        contact = "longitudinal"
        closing = v_e - v_o
        if other_toward > thr:
            kind, fault = OTHER_CUT_IN, False
        else:
            kind, fault = INTO_LEADER, True
    else:
        contact = "longitudinal"
        closing = v_o - v_e
        into_its_lane = changing and ego_toward > 0 and abs(dy) > params.cut_in_lateral_m
        if into_its_lane or (not changing and t_lc <= params.cut_in_window_s):
            kind, fault = CUT_IN, True
        elif v_o > v_e:
            brake_check = (not other_replayed and ego_accel_mps2 is not None
                           and ego_accel_mps2 < -params.brake_check_decel_mps2)
            kind, fault = REAR_ENDED, bool(brake_check)
        else:
            kind, fault = OTHER, False
    return CollisionRecord(
        kind=kind, at_fault=fault, contact=contact, ds_m=ds, dy_m=dy,
        longitudinal_overlap_m=lon_overlap, lateral_overlap_m=lat_overlap, ego_speed_mps=v_e,
        other_speed_mps=v_o, closing_speed_mps=closing,
        ego_lateral_speed_mps=float(ego_lateral_speed_mps),
        other_lateral_speed_mps=float(other_lateral_speed_mps), ego_lateral_toward_mps=ego_toward,
        other_lateral_toward_mps=other_toward, ego_changing_lanes=changing,
        time_since_lane_change_s=t_lc, other_replayed=bool(other_replayed), other_id=other_id,
        time_s=float(time_s))
