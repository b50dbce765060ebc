"""Physical plausibility of recorded tracks, shared by the HighD and NGSIM readers.

A recording that passes the cell checks may still describe impossible motion; the replay check
would not notice (it compares SUMO with the same data). Each check raises ``DatasetError`` naming
the file, the first offending line and the column. Thresholds (documented in docs/faults.md):

- ``MAX_PLAUSIBLE_SPEED_MPS`` 70 m/s (252 km/h): above every vehicle in highD (its fastest
  tracks are near 200 km/h; the dataset paper gives positioning errors below 10 cm, so a frame's
  step never exceeds speed x dt by more than ``JUMP_TOLERANCE_M``);
- a track whose net displacement runs against its driving direction by more than
  ``BACKWARD_TOLERANCE_M`` drives backwards;
- two vehicles in one lane whose boxes overlap by more than ``OVERLAP_TOLERANCE_M`` in
  ``OVERLAP_MIN_FRAMES`` frames (1 s at 25 Hz) or more overlap persistently (a collision does not
  last; a duplicated or mis-placed vehicle does);
- a speed against the driving direction beyond ``SPEED_SIGN_TOLERANCE_MPS``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from converters.errors import DatasetError

#: Highest plausible speed, m/s (252 km/h).
MAX_PLAUSIBLE_SPEED_MPS = 70.0
#: Position noise allowed on top of speed x dt in one frame, m.
JUMP_TOLERANCE_M = 1.0
#: Net displacement against the driving direction that counts as driving backwards, m.
BACKWARD_TOLERANCE_M = 2.0
#: Overlap of two boxes in one lane that counts, m.
OVERLAP_TOLERANCE_M = 0.5
#: Frames an overlap must last to be refused (a recorded collision lasts less).
OVERLAP_MIN_FRAMES = 25
#: Speed against the driving direction that counts as a flipped sign, m/s.
SPEED_SIGN_TOLERANCE_MPS = 0.5
#: The largest integer a 64-bit id holds (ids are read as int64).
INT64_MAX = 2**63 - 1


def check_motion(ids: np.ndarray, frames: np.ndarray, forward_m: np.ndarray, dt_s: float,
                 lines: np.ndarray, path: Path, column: str, jumps: bool = True) -> None:
    """Per vehicle (rows in any order): no step longer than the highest plausible speed x dt
    (unless ``jumps`` is False: a reader that drops and counts such tracks), and no net
    displacement against the driving direction. ``forward_m`` is the position along the driving
    direction (increasing forward), m."""
    order = np.lexsort((frames, ids))
    i_s, f_s, x_s = ids[order], frames[order], forward_m[order]
    same = i_s[1:] == i_s[:-1]
    step = x_s[1:] - x_s[:-1]
    gap = np.maximum(f_s[1:] - f_s[:-1], 1)
    jump = same & (np.abs(step) > MAX_PLAUSIBLE_SPEED_MPS * dt_s * gap + JUMP_TOLERANCE_M) & jumps
    if jump.any():
        j = int(np.flatnonzero(jump)[0])
        raise DatasetError(f"vehicle {int(i_s[j + 1])} moves {abs(float(step[j])):.1f} m in "
                           f"{int(gap[j])} frame(s): faster than {MAX_PLAUSIBLE_SPEED_MPS:g} m/s",
                           path, int(lines[order][j + 1]), column)
    starts = np.flatnonzero(np.r_[True, ~same])
    ends = np.r_[starts[1:] - 1, len(i_s) - 1]
    net = x_s[ends] - x_s[starts]
    back = net < -BACKWARD_TOLERANCE_M
    if back.any():
        k = int(np.flatnonzero(back)[0])
        raise DatasetError(f"vehicle {int(i_s[starts[k]])} drives backwards ({float(net[k]):.1f} m against "
                           f"its driving direction)", path, int(lines[order][ends[k]]), column)


def check_speed_sign(ids: np.ndarray, forward_speed_mps: np.ndarray, lines: np.ndarray, path: Path,
                     column: str) -> None:
    """No recorded speed against the driving direction (``forward_speed_mps`` >= 0 forward)."""
    bad = forward_speed_mps < -SPEED_SIGN_TOLERANCE_MPS
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DatasetError(f"vehicle {int(ids[i])}: speed {float(forward_speed_mps[i]):.2f} m/s points against "
                           f"its driving direction (flipped sign)", path, int(lines[i]), column)


def check_overlaps(ids: np.ndarray, frames: np.ndarray, lanes: np.ndarray, lo_m: np.ndarray,
                   hi_m: np.ndarray, lines: np.ndarray, path: Path, column: str) -> None:
    """No two vehicles of one lane whose boxes [lo, hi] (along the road, m) overlap by more than
    ``OVERLAP_TOLERANCE_M`` in ``OVERLAP_MIN_FRAMES`` frames or more."""
    order = np.lexsort((lo_m, lanes, frames))
    f, ln, lo, hi, vid = frames[order], lanes[order], lo_m[order], hi_m[order], ids[order]
    same = (f[1:] == f[:-1]) & (ln[1:] == ln[:-1])
    over = same & (hi[:-1] - lo[1:] > OVERLAP_TOLERANCE_M)
    if not over.any():
        return
    j = np.flatnonzero(over)
    a, b = np.minimum(vid[j], vid[j + 1]), np.maximum(vid[j], vid[j + 1])
    pairs, inverse, counts = np.unique(np.stack([a, b], 1), axis=0, return_inverse=True, return_counts=True)
    persistent = counts >= OVERLAP_MIN_FRAMES
    if persistent.any():
        k = int(np.flatnonzero(persistent)[0])
        first = int(j[np.flatnonzero(inverse.ravel() == k)[0]])
        raise DatasetError(f"vehicles {int(pairs[k][0])} and {int(pairs[k][1])} overlap in one lane for "
                           f"{int(counts[k])} frames (a collision does not last that long: duplicated or "
                           f"misplaced tracks)", path, int(lines[order][first + 1]), column)


def check_int64(values: np.ndarray, lines: np.ndarray, path: Path, column: str) -> None:
    """Integers (read as float or unsigned) that a 64-bit id holds; else a ``DatasetError``."""
    v = np.asarray(values)
    if v.dtype.kind == "u":
        bad = v > np.uint64(INT64_MAX)
    elif v.dtype.kind == "f":
        bad = np.abs(v) >= 2.0**63
    elif v.dtype.kind == "O":
        bad = np.array([not -INT64_MAX - 1 <= int(x) <= INT64_MAX for x in v])
    else:
        return
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DatasetError(f"{v[i]!r} is outside the 64-bit integer range", path, int(lines[i]), column)
