"""The scene around the AV as the paper's eight sectors and predicate vector (§3, Appendix A1).

One vectorised call per simulation step, ``perceive(ego, neighbours)``, turns the surrounding
vehicles (already expressed in the AV's frame, see ``neighbours_from_frame``) into a
``Perception``: the boolean predicate vector in the order of ``sil_sumo.core.predicates.PREDICATES``
(what the SIL rules read), the per-sector nearest vehicle with its gap and speeds (what the
longitudinal phases read) and ``features()``, the continuous state of the neural baselines. The
simulation calls it on SUMO's neighbours; the baseline trainers call it on recorded tracks, so
both see one implementation. Pure numpy, no SUMO. ``perceive_fleet`` perceives many AVs at
once (the plug-in's ``SILFleet``): the same ``Perception`` each, the sector assignment of all
of them in one pass, the predicates by the same code as ``perceive`` (``_finish``).

Sector rules (η_v = ``velocity_threshold_mps``, C = ``safe_distance_m``, R = ``radar_range_m``,
B = ``side_buffer_m`` of ``PerceptionParams``; L = vehicle lengths):

* gaps: ``gap_ahead = ds - (L_tv + L_av)/2``, ``gap_behind = -ds - (L_tv + L_av)/2``; the
  sector gap is the bumper-to-bumper one, ``|ds| - (L_tv + L_av)/2`` (= the larger of the two),
  negative when the bodies overlap longitudinally.
* same lane (``rel_lane == 0``): ``front`` if ds > 0 and gap_ahead <= R; ``back`` if ds <= 0 and
  gap_behind <= R. Nearest (smallest gap) wins.
* adjacent lane (``rel_lane`` +1 left / -1 right): alongside (``left``/``right``) if
  gap_ahead < B and gap_behind < B (strict: a gap of exactly B is not alongside); otherwise
  ``frontLeft``/``frontRight`` if ds > 0 and gap_ahead <= R, ``backLeft``/``backRight`` if ds < 0
  and gap_behind <= R. Nearest wins: smallest gap, for alongside smallest |ds|.
* other ``rel_lane`` values are ignored; so is every vehicle on a side whose lane is invalid
  (``Ego.left_valid``/``right_valid`` false), so an invalid side is never busy.
* ``<s>_isBusy`` = sector present; velocity class only when busy, exactly one, on
  Δv = v_TV - v_AV: ``isBigger`` if Δv > η_v, ``isLower`` if Δv < -η_v, else ``isEqual``
  (|Δv| = η_v exactly is equal); all three false when empty.
* ``frontDist_isSafe``/``backDist_isSafe``: true when the sector is empty or its gap > C
  (strictly); a gap of exactly C is unsafe.

Ours (thresholds in ``PerceptionParams``):

* ``backRightGap_isSafe``/``frontRightGap_isSafe``/``backLeftGap_isSafe``/``frontLeftGap_isSafe``:
  false when ANY vehicle of that adjacent lane behind (ds <= 0) / ahead (ds > 0), within
  ``gap_range_m`` bumper gap (not only the sector's nearest, and beyond the radar range), has
  gap <= gap_min_m + gap_headway_s * v_rear + c * gap_reaction_s + c^2 / (2 gap_closing_decel_mps2),
  c = max(v_TV - v_AV, 0) behind, max(v_AV - v_TV, 0) ahead; v_rear = v_TV behind, v_AV ahead.
  A vehicle alongside (negative gap) is always unsafe. An invalid side is always safe (no
  vehicle is seen there; h1/h2 remove the change anyway).
* ``backGap_isSafe``: the same for the ``back`` sector's vehicle (own lane) without the headway
  term, and only when it closes in (c > 0): gap > gap_min_m + c * gap_reaction_s + c^2 / (2 b).
* ``backTtc_isShort``: that vehicle closes in (c > 0) and gap < c * lane_clear_time_s.
* ``lane_isEnding``/``leftLane_isEnding``/``rightLane_isEnding``: the remaining length of the
  AV's lane / its left / right neighbour ahead of the AV's front bumper (``Ego.*_remaining_m``,
  +inf for a lane that continues to the end of the road) is < v_AV * lane_end_time_s +
  lane_end_margin_m. An invalid neighbour never 'ends'.
* ``crossing_isAhead``: some object with ds > 0 and bumper gap g >= 0, slower along the road
  than stopped_speed_mps, moving across it at |v_lat| >= crossing_lateral_speed_mps
  (``Neighbours.lat_speed_mps``), is in the AV's corridor (|dy| < w = (W_TV + W_AV)/2 +
  crossing_corridor_margin_m) or moves towards it (dy * v_lat < 0) and reaches it,
  (|dy| - w) / |v_lat|, before the AV has passed it, (ds + (L_TV + L_AV)/2) / v_AV; and
  g <= v_AV^2 / (2 crossing_decel_mps2) + v_AV * crossing_time_s + crossing_margin_m.
  ``Perception.crossing_gap_m`` is the smallest such g (+inf: none), for the stop (h21).
* ``Perception.cut_in`` (ours): a vehicle with ``rel_lane`` +1/-1, bumper gap >= 0 ahead,
  moving along the road (|v| >= stopped_speed_mps: slower, it is crossing, h21's domain) and
  towards the AV (dy * v_lat < 0, |v_lat| >= cut_in_lateral_speed_mps) whose body
  enters the AV's corridor (|dy| < (W_TV + W_AV)/2 + crossing_corridor_margin_m) within
  cut_in_horizon_s, (|dy| - corridor) / |v_lat|, is cutting in. When one is, ``cut_in`` is the
  perception of the same scene in which it is also a vehicle of the AV's lane (a second row
  with ``rel_lane`` 0, as a car on a lane line is in both lanes): the front sector's leader.
  None otherwise. SIL decides on it; the other policies (the cc reference driver, lane
  keeping, the baselines) read the plain perception.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from sil_sumo.core.params import KMH, PerceptionParams
from sil_sumo.core.predicates import (
    BACK,
    DISTANCE,
    FRONT,
    GAP,
    INDEX,
    LANE_END,
    PREDICATES,
    SECTOR_INDEX,
    SECTORS,
    SIGNAL,
)

__all__ = [
    "Ego", "Neighbours", "Perception", "FeatureScale", "FEATURE_NAMES", "FEATURE_NAMES_WITH_SPEEDS",
    "perceive", "perceive_fleet", "identical", "neighbours_from_frame", "front_to_centre",
]

_N_SECT = len(SECTORS)
_SECT = SECTOR_INDEX
_FRONT, _BACK = FRONT, BACK
_N_PRED = len(PREDICATES)
_BUSY0 = INDEX[f"{SECTORS[0]}_isBusy"]
_VEL0 = INDEX[f"{SECTORS[0]}Vel_isBigger"]
_RIGHT_VALID, _LEFT_VALID = INDEX["right_isValid"], INDEX["left_isValid"]
_BACK_SAFE, _FRONT_SAFE = INDEX["backDist_isSafe"], INDEX["frontDist_isSafe"]
assert DISTANCE == ("backDist_isSafe", "frontDist_isSafe")
_GAP0 = INDEX[GAP[0]]
# Gap slot of an adjacent-lane vehicle: rel_lane + 1 + ahead -> 0 backRight, 1 frontRight,
# 2 backLeft, 3 frontLeft (GAP order).
assert all(INDEX[g] == _GAP0 + i for i, g in enumerate(
    ("backRightGap_isSafe", "frontRightGap_isSafe", "backLeftGap_isSafe", "frontLeftGap_isSafe")))
_LANE_END, _LEFT_END, _RIGHT_END = (INDEX[n] for n in LANE_END)
_SIG_RED, _SIG_YELLOW, _SIG_STOPPABLE = (INDEX[n] for n in SIGNAL)
_FRONT_STOPPED = INDEX["front_isStopped"]
_CROSSING = INDEX["crossing_isAhead"]
_BACK_GAP, _BACK_TTC = INDEX["backGap_isSafe"], INDEX["backTtc_isShort"]
# The vectorised assembly below relies on the canonical layout of predicates.py.
assert all(INDEX[f"{s}_isBusy"] == _BUSY0 + i for i, s in enumerate(SECTORS))
assert all(INDEX[f"{s}Vel_{c}"] == _VEL0 + 3 * i + k
           for i, s in enumerate(SECTORS) for k, c in enumerate(("isBigger", "isEqual", "isLower")))

_DEFAULT_PARAMS = PerceptionParams()
_ARANGE_SECT = np.arange(_N_SECT)
_IGNORED = _N_SECT  # sector code of an ignored vehicle: sorts after every real sector

# Sector code of every vehicle, from one flat table lookup: index = 6 * rel_lane + 2 * zone + ahead
# + 12, with zone 0 within the side buffer, 1 within radar range, 2 beyond; ahead = ds > 0.
# Rows for rel_lane -2 and +2 are all ignored, and take(mode="clip") maps any farther lane onto them.
_ROW = 6
_OFFSET = 2 * _ROW


def _code_table(left_valid: bool, right_valid: bool) -> np.ndarray:
    i = _SECT
    x = _IGNORED
    #        (buffer, behind), (buffer, ahead), (range, behind), (range, ahead), beyond x 2
    right = (i["right"], i["right"], i["backRight"], i["frontRight"], x, x)
    same = (i["back"], i["front"], i["back"], i["front"], x, x)
    left = (i["left"], i["left"], i["backLeft"], i["frontLeft"], x, x)
    other = (x,) * _ROW
    rows = (other, right if right_valid else other, same, left if left_valid else other, other)
    return np.array(rows, dtype=np.intp).ravel()


_CODE_TABLES = {(lv, rv): _code_table(lv, rv) for lv in (False, True) for rv in (False, True)}
# 1.0 for the alongside sectors (nearest = smallest |ds| = gap + half lengths), else 0.0.
_SIDE_KEY = np.zeros(_N_SECT + 1)
_SIDE_KEY[[_SECT["left"], _SECT["right"]]] = 1.0
_ZERO = np.zeros(1)
# Predicate templates (validity bits set, all else false) and the slot of each velocity class:
# class c = 0 lower, 1 equal, 2 bigger (from searchsorted), slot = _VEL_SLOT - c.
_PRED_TEMPLATES = {}
for _lv in (False, True):
    for _rv in (False, True):
        _t = np.zeros(_N_PRED, dtype=bool)
        _t[_LEFT_VALID], _t[_RIGHT_VALID] = _lv, _rv
        _PRED_TEMPLATES[(_lv, _rv)] = _t
_VEL_SLOT = _VEL0 + 3 * np.arange(_N_SECT) + 2
# Sentinel column of the gather matrix (rows gap, ds, dy, speed, rel speed) for empty sectors.
_ROWS = 5
_CACHE: dict[int, tuple[PerceptionParams, np.ndarray, np.ndarray, np.ndarray]] = {}


def _bins(params: PerceptionParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-params lookup arrays: gap bins (offset + zone * 2), velocity bins, sentinel column."""
    hit = _CACHE.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1], hit[2], hit[3]
    b, r = float(params.side_buffer_m), float(params.radar_range_m)
    if not 0.0 <= b <= r:
        raise ValueError(f"PerceptionParams: need 0 <= side_buffer_m ({b}) <= radar_range_m ({r})")
    if params.velocity_threshold_mps < 0:
        raise ValueError("PerceptionParams.velocity_threshold_mps must be >= 0")
    # searchsorted(side="right") counts edges <= gap: 12 x -inf (the offset), then gap >= B adds
    # 2 (not alongside: strict gap < B is alongside), gap > R adds 2 more (gap == R is in range).
    r_up = float(np.nextafter(r, np.inf))
    gap_bins = np.array([-np.inf] * _OFFSET + [b, b, r_up, r_up])
    eta = float(params.velocity_threshold_mps)
    # dv < -eta -> 0 (lower); -eta <= dv <= eta -> 1 (equal); dv > eta -> 2 (bigger).
    vel_bins = np.array([-eta, float(np.nextafter(eta, np.inf))])
    sentinel = np.array([params.empty_distance_m, np.nan, np.nan, np.nan, 0.0])
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[id(params)] = (params, gap_bins, vel_bins, sentinel)
    return gap_bins, vel_bins, sentinel


@dataclass(frozen=True)
class Ego:
    """The AV as perception needs it: speed (m/s), size (m) and which adjacent lanes exist."""

    #: Longitudinal speed of the AV, m/s.
    speed_mps: float
    length_m: float
    width_m: float
    #: A lane exists left of the AV's lane (relative to the driving direction).
    left_valid: bool
    #: A lane exists right of the AV's lane.
    right_valid: bool
    #: Remaining length of the AV's lane / of its left / right neighbour ahead of the AV's
    #: front bumper, m; +inf when the lane continues to the end of the road (ours).
    lane_remaining_m: float = float("inf")
    left_remaining_m: float = float("inf")
    right_remaining_m: float = float("inf")
    #: The next signal on the AV's route (ours): distance from the front bumper to its
    #: stop line, m (+inf: none), and its state: 'r' red (or red-yellow), 'y' yellow, 'g' go.
    signal_distance_m: float = float("inf")
    signal_state: str = ""


@dataclass(frozen=True)
class Neighbours:
    """The surrounding vehicles in the AV's frame: equal-length arrays, n may be 0.

    ``ds_m``: centre-to-centre offset along the AV's driving direction (+ = ahead), m;
    ``dy_m``: lateral centre offset (+ = left of the AV), m; ``rel_lane``: lane offset (0 same,
    +1 adjacent left, -1 adjacent right, others ignored); ``speed_mps``: speed along the AV's
    driving direction; ``length_m``/``width_m``: body size; ``ids``: optional vehicle ids;
    ``lat_speed_mps``: optional lateral speed (+ = towards the AV's left), m/s; None: not
    measured (then nothing is seen crossing).
    """

    ds_m: np.ndarray
    dy_m: np.ndarray
    rel_lane: np.ndarray
    speed_mps: np.ndarray
    length_m: np.ndarray
    width_m: np.ndarray
    ids: tuple[str, ...] = ()
    lat_speed_mps: np.ndarray | None = None

    def __post_init__(self) -> None:
        # Coerce to float64 / intp arrays (no copy when they already are) and check lengths.
        n = None
        for name in ("ds_m", "dy_m", "rel_lane", "speed_mps", "length_m", "width_m"):
            raw = getattr(self, name)
            arr = np.asarray(raw, dtype=np.intp if name == "rel_lane" else np.float64)
            if arr is not raw:
                object.__setattr__(self, name, arr)
            if arr.ndim != 1:
                raise ValueError(f"Neighbours.{name}: expected a 1-d array, got shape {arr.shape}")
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(f"Neighbours.{name}: length {arr.shape[0]} != ds_m length {n}")
        if self.ids and len(self.ids) != n:
            raise ValueError(f"Neighbours.ids: length {len(self.ids)} != ds_m length {n}")
        if self.lat_speed_mps is not None:
            lat = np.asarray(self.lat_speed_mps, dtype=np.float64)
            if lat.shape != (n,):
                raise ValueError(f"Neighbours.lat_speed_mps: shape {lat.shape} != ({n},)")
            object.__setattr__(self, "lat_speed_mps", lat)

    def __len__(self) -> int:
        return int(self.ds_m.shape[0])

    @classmethod
    def of_arrays(cls, ds_m: np.ndarray, dy_m: np.ndarray, rel_lane: np.ndarray, speed_mps: np.ndarray,
                  length_m: np.ndarray, width_m: np.ndarray, ids: tuple[str, ...] = (),
                  lat_speed_mps: np.ndarray | None = None) -> "Neighbours":
        """From 1-d arrays of one length that already are float64 (``rel_lane``: intp), without
        the coercions and checks of the constructor (the simulation's hot loop builds them so)."""
        nb = object.__new__(cls)
        for name, value in (("ds_m", ds_m), ("dy_m", dy_m), ("rel_lane", rel_lane), ("speed_mps", speed_mps),
                            ("length_m", length_m), ("width_m", width_m), ("ids", ids),
                            ("lat_speed_mps", lat_speed_mps)):
            object.__setattr__(nb, name, value)
        return nb

    @classmethod
    def empty(cls) -> "Neighbours":
        """No surrounding vehicles."""
        z = np.zeros(0)
        return cls(z, z, np.zeros(0, dtype=np.intp), z, z, z)


@dataclass(frozen=True)
class FeatureScale:
    """Normalisers of the neural baselines' state (paper §5: HighD maxima 250 m and 118.8 km/h)."""

    distance_m: float = 250.0
    speed_mps: float = 118.8 * KMH


_DEFAULT_SCALE = FeatureScale()

#: Continuous state of the neural baselines: per sector (SECTORS order) the normalised
#: longitudinal and lateral offsets, then the AV's normalised speed (2*8 + 1 = 17 values).
FEATURE_NAMES: tuple[str, ...] = tuple(
    f"{s}_{q}" for s in SECTORS for q in ("ds", "dy")) + ("ego_speed",)
#: ``FEATURE_NAMES`` followed by each sector's normalised relative speed (25 values).
FEATURE_NAMES_WITH_SPEEDS: tuple[str, ...] = FEATURE_NAMES + tuple(f"{s}_dv" for s in SECTORS)

# Longitudinal value of an empty sector in the features: +1 ahead and alongside, -1 behind.
_EMPTY_DS = np.array([-1.0 if s.startswith("back") else 1.0 for s in SECTORS])


@dataclass(slots=True)
class Perception:
    """What the AV perceives in one step.

    ``predicates``: bool vector in ``PREDICATES`` order. Per-sector arrays in ``SECTORS`` order,
    shape (8,): ``present``; ``index`` into the ``Neighbours`` (-1 if empty); ``gap_m``
    bumper-to-bumper longitudinal gap (negative on overlap; ``empty_distance_m`` if empty);
    ``ds_m``, ``dy_m``, ``speed_mps`` of the sector's vehicle (NaN if empty); ``rel_speed_mps``
    = v_TV - v_AV (0 if empty). ``ego_speed_mps`` and ``ids`` are kept for features/explanations.
    """

    predicates: np.ndarray
    present: np.ndarray
    index: np.ndarray
    gap_m: np.ndarray
    ds_m: np.ndarray
    dy_m: np.ndarray
    speed_mps: np.ndarray
    rel_speed_mps: np.ndarray
    ego_speed_mps: float
    ids: tuple[str, ...] = field(default=())
    #: Remaining length of the AV's lane ahead of its front bumper, m (+inf: it does not end).
    lane_remaining_m: float = float("inf")
    #: The next signal's stop line ahead of the front bumper, m (+inf: none), and its state.
    signal_distance_m: float = float("inf")
    signal_state: str = ""
    #: Bumper gap to the nearest object crossing ahead (``crossing_isAhead``), m (+inf: none),
    #: and its id ('' without ids).
    crossing_gap_m: float = float("inf")
    crossing_id: str = ""
    #: The same scene with every vehicle cutting in also in the AV's lane (module docstring);
    #: None when no vehicle is cutting in.
    cut_in: "Perception | None" = None

    def __getitem__(self, name: str) -> bool:
        """The value of one predicate by name, e.g. ``p["front_isBusy"]``."""
        return bool(self.predicates[INDEX[name]])

    def as_dict(self) -> dict[str, bool]:
        """All predicates by name."""
        return dict(zip(PREDICATES, self.predicates.tolist()))

    def true_predicates(self) -> tuple[str, ...]:
        """Names of the predicates that hold (for explanations and logs)."""
        return tuple(PREDICATES[i] for i in np.flatnonzero(self.predicates))

    def vehicle_id(self, sector: str) -> str | None:
        """Id of the vehicle in ``sector`` (None if empty or no ids were given)."""
        i = int(self.index[_SECT[sector]])
        return self.ids[i] if i >= 0 and self.ids else None

    def describe(self) -> str:
        """One line per busy sector (id, gap m, v_TV - v_AV m/s) for explanations and logs."""
        lines = []
        for k, s in enumerate(SECTORS):
            if self.present[k]:
                vid = self.ids[self.index[k]] if self.ids else f"#{self.index[k]}"
                lines.append(f"{s}: {vid} gap {self.gap_m[k]:.1f} m, "
                             f"dv {self.rel_speed_mps[k]:+.1f} m/s")
        if self.lane_remaining_m != float("inf"):
            lines.append(f"lane ends in {self.lane_remaining_m:.1f} m")
        if self.crossing_gap_m != float("inf"):
            lines.append(f"crossing: {self.crossing_id or 'object'} in {self.crossing_gap_m:.1f} m")
        return "\n".join(lines) if lines else "no vehicle in any sector"

    @property
    def front_gap_m(self) -> float:
        """Gap to the front vehicle, m (``empty_distance_m`` if none)."""
        return float(self.gap_m[_FRONT])

    @property
    def front_speed_mps(self) -> float:
        """Speed of the front vehicle, m/s (NaN if none)."""
        return float(self.speed_mps[_FRONT])

    @property
    def back_gap_m(self) -> float:
        """Gap to the back vehicle, m (``empty_distance_m`` if none)."""
        return float(self.gap_m[_BACK])

    def features(self, scale: FeatureScale = _DEFAULT_SCALE, *,
                 with_speeds: bool = False) -> np.ndarray:
        """The neural baselines' state vector (float32, names in ``FEATURE_NAMES``).

        Per sector: ds / distance_m and dy / distance_m, clipped to [-1, 1]; an empty sector
        reads (+1, 0) for front and alongside sectors and (-1, 0) for back sectors, i.e. a
        vehicle at the normaliser's distance. Last: AV speed / speed_mps, clipped to [0, 1].
        ``with_speeds`` appends each sector's (v_TV - v_AV) / speed_mps clipped to [-1, 1]
        (0 if empty), names in ``FEATURE_NAMES_WITH_SPEEDS``.
        """
        n = 2 * _N_SECT + 1
        out = np.empty(n + (_N_SECT if with_speeds else 0), dtype=np.float32)
        present = self.present
        inv_d = 1.0 / scale.distance_m
        out[0:2 * _N_SECT:2] = np.where(present, self.ds_m * inv_d, _EMPTY_DS).clip(-1.0, 1.0)
        out[1:2 * _N_SECT:2] = np.where(present, self.dy_m * inv_d, 0.0).clip(-1.0, 1.0)
        out[2 * _N_SECT] = min(max(self.ego_speed_mps / scale.speed_mps, 0.0), 1.0)
        if with_speeds:
            out[n:] = (self.rel_speed_mps * (1.0 / scale.speed_mps)).clip(-1.0, 1.0)
        return out


def _empty_perception(ego: Ego, params: PerceptionParams, ids: tuple[str, ...]) -> Perception:
    pred = np.zeros(_N_PRED, dtype=bool)
    pred[_RIGHT_VALID] = ego.right_valid
    pred[_LEFT_VALID] = ego.left_valid
    pred[_BACK_SAFE] = True
    pred[_FRONT_SAFE] = True
    pred[_GAP0:_GAP0 + 4] = True
    pred[_BACK_GAP] = True
    _lane_end(pred, ego, params)
    _signal(pred, ego, params)
    nan = np.full(_N_SECT, np.nan)
    return Perception(pred, np.zeros(_N_SECT, dtype=bool), np.full(_N_SECT, -1, dtype=np.intp),
                      np.full(_N_SECT, float(params.empty_distance_m)), nan, nan.copy(), nan.copy(),
                      np.zeros(_N_SECT), float(ego.speed_mps), ids, float(ego.lane_remaining_m),
                      float(ego.signal_distance_m), ego.signal_state)


def _crossing(nb: "Neighbours", gap: np.ndarray, ego: Ego, params: PerceptionParams) -> tuple[float, str]:
    """(bumper gap m, id) of the nearest object crossing ahead (module docstring), (inf, '')
    if none. Plain Python over the few objects that stand and move sideways (usually none)."""
    lat = nb.lat_speed_mps
    if lat is None:
        return math.inf, ""
    cand = np.flatnonzero((nb.ds_m > 0.0) & (gap >= 0.0) & (np.abs(nb.speed_mps) < params.stopped_speed_mps)
                          & (np.abs(lat) >= params.crossing_lateral_speed_mps))
    if cand.shape[0] == 0:
        return math.inf, ""
    v = float(ego.speed_mps)
    reach = v * v / (2.0 * params.crossing_decel_mps2) + v * params.crossing_time_s + params.crossing_margin_m
    best, who = math.inf, ""
    for i in cand.tolist():
        g = float(gap[i])
        if g > reach or g >= best:
            continue
        dy, vl = float(nb.dy_m[i]), float(lat[i])
        outside = abs(dy) - (0.5 * (float(nb.width_m[i]) + ego.width_m) + params.crossing_corridor_margin_m)
        if outside > 0.0:
            if dy * vl >= 0.0:   # beside the path and walking away from it
                continue
            t_pass = (float(nb.ds_m[i]) + 0.5 * (float(nb.length_m[i]) + ego.length_m)) / v if v > 0.0 else math.inf
            if outside / abs(vl) > t_pass:   # the AV is past before it steps in
                continue
        best, who = g, (nb.ids[i] if nb.ids else f"#{i}")
    return best, who


def _signal(pred: np.ndarray, ego: Ego, params: PerceptionParams) -> None:
    """Set the signal predicates (``sil_sumo.core.predicates.SIGNAL``) in ``pred``."""
    d = ego.signal_distance_m
    if d == float("inf") or not ego.signal_state:
        return
    v = ego.speed_mps
    b = params.signal_decel_mps2
    stop = v * v / (2.0 * b)
    near = d <= stop + v * params.signal_time_s + params.signal_margin_m
    pred[_SIG_RED] = near and ego.signal_state == "r"
    pred[_SIG_YELLOW] = near and ego.signal_state == "y"
    pred[_SIG_STOPPABLE] = stop <= d - params.signal_stop_margin_m


def _lane_end(pred: np.ndarray, ego: Ego, params: PerceptionParams) -> None:
    """Set the three lane-end predicates (module docstring) in ``pred``."""
    limit = ego.speed_mps * params.lane_end_time_s + params.lane_end_margin_m
    pred[_LANE_END] = ego.lane_remaining_m < limit
    pred[_LEFT_END] = ego.left_valid and ego.left_remaining_m < limit
    pred[_RIGHT_END] = ego.right_valid and ego.right_remaining_m < limit


def _gaps(pred: np.ndarray, nb: "Neighbours", gap: np.ndarray, ego: Ego,
          valid: tuple[bool, bool], params: PerceptionParams) -> None:
    """Set the four adjacent-lane gap predicates (module docstring) in ``pred``.

    Plain Python over the few vehicles (each numpy call on arrays this small costs more than
    the arithmetic); the same float operations in the same order as the formula."""
    safe = [True, True, True, True]
    gap_range = params.gap_range_m
    v_av = float(ego.speed_mps)
    reaction, decel2 = params.gap_reaction_s, 2.0 * params.gap_closing_decel_mps2
    headway, gap_min = params.gap_headway_s, params.gap_min_m
    left_ok, right_ok = valid
    for r, g, d, v_tv in zip(nb.rel_lane.tolist(), gap.tolist(), nb.ds_m.tolist(), nb.speed_mps.tolist()):
        if r == 1:
            if not left_ok:
                continue
        elif r == -1:
            if not right_ok:
                continue
        else:
            continue
        if not g <= gap_range:
            continue
        ahead = d > 0.0
        closing = max(v_av - v_tv if ahead else v_tv - v_av, 0.0)
        need = closing * (reaction + closing / decel2)
        need += (v_av if ahead else v_tv) * headway
        need += gap_min
        if g <= need:
            safe[r + 1 + ahead] = False
    pred[_GAP0:_GAP0 + 4] = safe


def _with_cut_ins(ego: Ego, nb: Neighbours, params: PerceptionParams) -> Neighbours:
    """``nb`` plus a row in the AV's lane (``rel_lane`` 0) for every vehicle cutting in (module
    docstring); ``nb`` itself when none is (the common case) or no lateral speed is measured."""
    lat = nb.lat_speed_mps
    if lat is None or lat.shape[0] == 0:
        return nb
    dy = nb.dy_m
    moving_in = ((np.abs(nb.rel_lane) == 1) & (dy * lat < 0.0) & (np.abs(lat) >= params.cut_in_lateral_speed_mps)
                 & (np.abs(nb.speed_mps) >= params.stopped_speed_mps))
    if not moving_in.any():
        return nb
    ahead = nb.ds_m - 0.5 * (nb.length_m + ego.length_m) >= 0.0
    outside = np.abs(dy) - (0.5 * (nb.width_m + ego.width_m) + params.crossing_corridor_margin_m)
    rows = np.flatnonzero(moving_in & ahead & (outside <= params.cut_in_horizon_s * np.abs(lat)))
    if rows.shape[0] == 0:
        return nb
    idx = np.concatenate([np.arange(len(nb)), rows])
    rel = np.concatenate([nb.rel_lane, np.zeros(rows.shape[0], dtype=nb.rel_lane.dtype)])
    ids = tuple(nb.ids[i] for i in idx.tolist()) if nb.ids else ()
    return Neighbours.of_arrays(nb.ds_m.take(idx), dy.take(idx), rel, nb.speed_mps.take(idx),
                                nb.length_m.take(idx), nb.width_m.take(idx), ids, lat.take(idx))


def perceive(ego: Ego, nb: Neighbours, params: PerceptionParams = _DEFAULT_PARAMS) -> Perception:
    """The AV's ``Perception`` of ``nb`` under the sector rules of the module docstring, with
    ``cut_in`` set when a vehicle is cutting in (only with ``params.cut_in_view``)."""
    perc = _perceive(ego, nb, params)
    if params.cut_in_view:
        with_cut_ins = _with_cut_ins(ego, nb, params)
        if with_cut_ins is not nb:
            perc.cut_in = _perceive(ego, with_cut_ins, params)
    return perc


def _perceive(ego: Ego, nb: Neighbours, params: PerceptionParams) -> Perception:
    """``perceive`` without the cut-in view."""
    ds = nb.ds_m
    n = ds.shape[0]
    gap_bins, vel_bins, sentinel = _bins(params)
    if n == 0:
        return _empty_perception(ego, params, nb.ids)
    valid = (bool(ego.left_valid), bool(ego.right_valid))
    # Gather matrix: rows gap, ds, dy, speed, v_TV - v_AV; column n = the empty-sector values.
    mat = np.empty((_ROWS, n + 1))
    half = nb.length_m + ego.length_m
    half *= 0.5
    gap = mat[0, :n]
    np.abs(ds, out=gap)
    gap -= half
    flat = nb.rel_lane * _ROW
    flat += gap_bins.searchsorted(gap, "right")
    flat += _ZERO.searchsorted(ds)  # 1 where ds > 0 (ahead), 0 where ds <= 0
    code = _CODE_TABLES[valid].take(flat, mode="clip")
    # Nearest wins: smallest gap, or smallest |ds| in the alongside sectors; ignored sort last.
    key = _SIDE_KEY.take(code)
    key *= half
    key += gap
    order = np.lexsort((key, code))
    sorted_code = code.take(order)
    first = sorted_code.searchsorted(_ARANGE_SECT)
    present = sorted_code.take(first, mode="clip") == _ARANGE_SECT
    index = np.where(present, order.take(first, mode="clip"), -1)
    mat[1, :n] = ds
    mat[2, :n] = nb.dy_m
    speed = nb.speed_mps
    mat[3, :n] = speed
    np.subtract(speed, ego.speed_mps, out=mat[4, :n])
    mat[:, n] = sentinel
    got = mat.take(index, axis=1)  # index -1 reads the sentinel column
    return _finish(ego, nb, params, valid, vel_bins, gap, present, index, got[0], got[1], got[2], got[3], got[4])


def _finish(ego: Ego, nb: Neighbours, params: PerceptionParams, valid: tuple[bool, bool], vel_bins: np.ndarray,
            gap: np.ndarray, present: np.ndarray, index: np.ndarray, gap_s: np.ndarray, ds_s: np.ndarray,
            dy_s: np.ndarray, speed_s: np.ndarray, dv: np.ndarray) -> Perception:
    """The predicates and the ``Perception`` from the sector assignment (``_perceive``,
    ``perceive_fleet``): ``gap`` per neighbour, per sector ``present``, ``index`` and the
    sector vehicle's gap, ds, dy, speed and v_TV - v_AV (m, m/s)."""
    pred = _PRED_TEMPLATES[valid].copy()
    pred[_BUSY0:_BUSY0 + _N_SECT] = present
    slot = _VEL_SLOT - vel_bins.searchsorted(dv, "right")
    pred[slot[present]] = True
    c = params.safe_distance_m
    pred[_BACK_SAFE] = not present[_BACK] or gap_s[_BACK] > c
    pred[_FRONT_SAFE] = not present[_FRONT] or gap_s[_FRONT] > c
    closing = float(dv[_BACK])
    if present[_BACK] and closing > 0.0:
        g = float(gap_s[_BACK])
        pred[_BACK_GAP] = g > params.gap_min_m + closing * (
            params.gap_reaction_s + closing / (2.0 * params.gap_closing_decel_mps2))
        pred[_BACK_TTC] = g < closing * params.lane_clear_time_s
    else:
        pred[_BACK_GAP] = True
    _gaps(pred, nb, gap, ego, valid, params)
    _lane_end(pred, ego, params)
    _signal(pred, ego, params)
    pred[_FRONT_STOPPED] = bool(present[0]) and float(speed_s[0]) < params.stopped_speed_mps
    crossing_gap, crossing_id = _crossing(nb, gap, ego, params)
    pred[_CROSSING] = crossing_gap != math.inf
    return Perception(pred, present, index, gap_s, ds_s, dy_s, speed_s, dv,
                      float(ego.speed_mps), nb.ids, float(ego.lane_remaining_m),
                      float(ego.signal_distance_m), ego.signal_state, crossing_gap, crossing_id)


def identical(a: Perception, b: Perception) -> bool:
    """Two Perceptions equal in every field, bit for bit (NaN equal to NaN), their cut-in views
    too (``perceive_fleet`` against ``perceive``)."""
    for name in ("predicates", "present", "index", "gap_m", "ds_m", "dy_m", "speed_mps", "rel_speed_mps"):
        x, y = getattr(a, name), getattr(b, name)
        if x.dtype != y.dtype or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
            return False
    scalars = ("ego_speed_mps", "ids", "lane_remaining_m", "signal_distance_m", "signal_state",
               "crossing_gap_m", "crossing_id")
    if any(getattr(a, n) != getattr(b, n) for n in scalars):
        return False
    if a.cut_in is None or b.cut_in is None:
        return a.cut_in is None and b.cut_in is None
    return identical(a.cut_in, b.cut_in)


#: The sector-code tables of ``_CODE_TABLES`` stacked, row 2 x left_valid + right_valid.
_CODE_STACK = np.stack([_CODE_TABLES[(lv, rv)] for lv in (False, True) for rv in (False, True)])


def perceive_fleet(egos: Sequence[Ego], nbs: Sequence[Neighbours],
                   params: Sequence[PerceptionParams]) -> list[Perception]:
    """``perceive(egos[j], nbs[j], params[j])`` for every j, the sector assignment of all AVs
    in one pass over their concatenated neighbours (one sort by AV, sector and gap: the same
    order as each AV's own sort, which is stable). The same ``Perception`` values as
    ``perceive``; AVs without neighbours or with lateral speeds (cut-ins, crossings) are
    perceived one by one."""
    out: list[Perception | None] = [None] * len(egos)
    groups: dict[tuple[float, float, float, float], list[int]] = {}
    for j, (ego, nb, p) in enumerate(zip(egos, nbs, params, strict=True)):
        if nb.ds_m.shape[0] == 0 or nb.lat_speed_mps is not None:
            out[j] = perceive(ego, nb, p)
        else:
            # AVs whose sector bins are the same (``_bins``) share one pass.
            key = (float(p.side_buffer_m), float(p.radar_range_m), float(p.velocity_threshold_mps),
                   float(p.empty_distance_m))
            groups.setdefault(key, []).append(j)
    for rows in groups.values():
        for j, perc in zip(rows, _perceive_batch([egos[j] for j in rows], [nbs[j] for j in rows],
                                                 [params[j] for j in rows]), strict=True):
            out[j] = perc
    return [p for p in out if p is not None]


def _perceive_batch(egos: list[Ego], nbs: list[Neighbours], params: list[PerceptionParams]) -> list[Perception]:
    """``_perceive`` of AVs that all have neighbours and the same sector bins (``perceive_fleet``)."""
    gap_bins, vel_bins, sentinel = _bins(params[0])
    m = len(egos)
    counts = np.array([nb.ds_m.shape[0] for nb in nbs], dtype=np.intp)
    starts = np.concatenate([np.zeros(1, dtype=np.intp), np.cumsum(counts)[:-1]])
    ds = np.concatenate([nb.ds_m for nb in nbs])
    length = np.concatenate([nb.length_m for nb in nbs])
    rel = np.concatenate([nb.rel_lane for nb in nbs])
    speed = np.concatenate([nb.speed_mps for nb in nbs])
    dy = np.concatenate([nb.dy_m for nb in nbs])
    valid = [(bool(e.left_valid), bool(e.right_valid)) for e in egos]
    ego_len = np.repeat(np.array([e.length_m for e in egos], dtype=np.float64), counts)
    ego_speed = np.repeat(np.array([e.speed_mps for e in egos], dtype=np.float64), counts)
    table = np.repeat(np.array([2 * lv + rv for lv, rv in valid], dtype=np.intp), counts)
    half = length + ego_len
    half *= 0.5
    gap = np.abs(ds)
    gap -= half
    flat = rel * _ROW
    flat += gap_bins.searchsorted(gap, "right")
    flat += _ZERO.searchsorted(ds)
    code = _CODE_STACK[table, np.clip(flat, 0, _CODE_STACK.shape[1] - 1)]
    key = _SIDE_KEY.take(code)
    key *= half
    key += gap
    av = np.repeat(np.arange(m, dtype=np.intp), counts)
    order = np.lexsort((key, code, av))
    width = _N_SECT + 1
    combined = (av * width + code).take(order)
    wanted = (np.arange(m, dtype=np.intp)[:, None] * width + _ARANGE_SECT[None, :]).ravel()
    first = combined.searchsorted(wanted)
    present = (combined.take(first, mode="clip") == wanted).reshape(m, _N_SECT)
    row = order.take(first, mode="clip").reshape(m, _N_SECT)
    index = np.where(present, row - starts[:, None], -1)
    gap_s = np.where(present, gap.take(row), sentinel[0])
    ds_s = np.where(present, ds.take(row), sentinel[1])
    dy_s = np.where(present, dy.take(row), sentinel[2])
    speed_s = np.where(present, speed.take(row), sentinel[3])
    dv = np.where(present, np.subtract(speed, ego_speed).take(row), sentinel[4])
    out = []
    for j in range(m):
        a, b = int(starts[j]), int(starts[j] + counts[j])
        out.append(_finish(egos[j], nbs[j], params[j], valid[j], vel_bins, gap[a:b], present[j], index[j],
                           gap_s[j], ds_s[j], dy_s[j], speed_s[j], dv[j]))
    return out


def front_to_centre(xy: np.ndarray, heading_deg: np.ndarray | float,
                    length_m: np.ndarray | float) -> np.ndarray:
    """Body centres (n, 2) from SUMO positions, which are front-bumper centres (m, degrees)."""
    xy = np.asarray(xy, dtype=np.float64)
    h = np.radians(heading_deg)
    half = 0.5 * np.asarray(length_m, dtype=np.float64)
    return np.stack([xy[..., 0] - half * np.sin(h), xy[..., 1] - half * np.cos(h)], axis=-1)


def neighbours_from_frame(ego_xy: tuple[float, float] | np.ndarray, ego_heading_deg: float,
                          ego_lane_index: int, others_xy: np.ndarray,
                          others_lane_index: np.ndarray, same_edge: np.ndarray,
                          lane_width_m: float, speeds: np.ndarray, lengths: np.ndarray,
                          widths: np.ndarray, headings: np.ndarray,
                          ids: tuple[str, ...] = ()) -> Neighbours:
    """``Neighbours`` from SUMO-frame body centres (m) and navigational headings (degrees).

    ds/dy project the centre offsets onto the AV's heading and its left normal; speeds (m/s,
    along each vehicle's own heading) become speeds along the AV's heading. rel_lane is the
    SUMO lane-index difference (index grows leftwards) where ``same_edge``, else
    round(dy / lane_width_m). For straight roads; SUMO gives front bumpers: see front_to_centre.
    """
    h = np.radians(ego_heading_deg)
    ux, uy = np.sin(h), np.cos(h)  # driving direction; the left normal is (-uy, ux)
    xy = np.asarray(others_xy, dtype=np.float64).reshape(-1, 2)
    dx = xy[:, 0] - float(ego_xy[0])
    dy_ = xy[:, 1] - float(ego_xy[1])
    ds = dx * ux + dy_ * uy
    dy = dy_ * ux - dx * uy
    same = np.asarray(same_edge, dtype=bool)
    lanes = np.asarray(others_lane_index, dtype=np.intp) - int(ego_lane_index)
    rel_lane = np.where(same, lanes, np.rint(dy / lane_width_m).astype(np.intp))
    rel_heading = np.radians(np.asarray(headings, dtype=np.float64) - ego_heading_deg)
    v = np.asarray(speeds, dtype=np.float64) * np.cos(rel_heading)
    return Neighbours(ds, dy, rel_lane, v, np.asarray(lengths, dtype=np.float64),
                      np.asarray(widths, dtype=np.float64), tuple(ids))
