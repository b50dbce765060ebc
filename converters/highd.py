"""HighD reader and converter: ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv`` ->
the normalised track table (``sil_sumo.core.schema``) -> a SUMO scenario folder.

HighD facts used (docs/architecture.md, checked against the dataset's tools): (x, y) is the top-left
corner of the bounding box with y growing downward; ``width`` is the extent along x (the length)
and ``height`` the extent along y (the width); frames count from 1 at ``frameRate`` Hz;
drivingDirection 1 = upper carriageway driving -x, 2 = lower carriageway driving +x. Lane ids
number the areas between markings from the top: with ``u`` upper and ``l`` lower markings the
upper lanes are ``2 .. u`` and the lower lanes ``u + 2 .. u + l`` (2x3 lanes: 2, 3, 4 and 6, 7, 8).
SUMO frame: y flipped, centre = (x + width/2, -(y + height/2)); lane index 0 = rightmost in the
driving direction (upper: the top lane; lower: the bottom lane). Step 1 is the recording's first
frame (SUMO's state at step 0, before any step, is empty), so time_s = frame / frameRate.
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from converters.errors import DatasetError
from converters.netbuild import EdgeSpec, LaneSpec, NetworkSpec, NodeSpec
from converters.plausibility import check_int64, check_motion, check_overlaps, check_speed_sign
from converters.scenario_files import LANE_CENTRE_TOLERANCE_M, check_output, source_entry, write_scenario
from sil_sumo.core.schema import TRACK_COLUMN_NAMES, ScenarioFiles, ScenarioMeta

log = logging.getLogger(__name__)

TRACKS_COLUMNS: tuple[str, ...] = (
    "frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
    "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
    "precedingXVelocity", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
    "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId")
TRACKS_META_COLUMNS: tuple[str, ...] = (
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class", "drivingDirection",
    "traveledDistance", "minXVelocity", "maxXVelocity", "meanXVelocity", "minDHW", "minTHW", "minTTC",
    "numLaneChanges")
RECORDING_META_COLUMNS: tuple[str, ...] = (
    "id", "frameRate", "locationId", "speedLimit", "month", "weekDay", "startTime", "duration",
    "totalDrivenDistance", "totalDrivenTime", "numVehicles", "numCars", "numTrucks",
    "upperLaneMarkings", "lowerLaneMarkings")

#: tracks/tracksMeta columns that hold integers (frames, ids, counts, lanes).
_INT_COLUMNS = {"frame", "id", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
                "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
                "initialFrame", "finalFrame", "numFrames", "drivingDirection", "numLaneChanges"}

#: Edge speed when recordingMeta has speedLimit = -1 (no limit): 130 km/h, Germany's advisory
#: motorway speed (Richtgeschwindigkeit), m/s.
DEFAULT_SPEED_LIMIT_MPS: float = 130.0 / 3.6  # 130 km/h; / 3.6, not * KMH: bit-exact in the generator's digest

#: The edges extend this far beyond the recorded x-range at both ends, m.
EDGE_MARGIN_M: float = 50.0

#: Below this speed the heading is the carriageway's (a velocity direction is noise), m/s.
HEADING_MIN_SPEED_MPS: float = 1.0

#: The heading from the velocity is clamped to this yaw off the carriageway's direction
#: (lane changes stay well below it; near-standstill velocity noise does not), degrees.
MAX_YAW_DEG: float = 20.0

#: drivingDirection -> track-table direction / edge id.
DIRECTION_OF: dict[int, str] = {1: "r2l", 2: "l2r"}
CLASS_OF: dict[str, str] = {"car": "car", "truck": "truck", "bus": "truck", "motorcycle": "motorcycle"}


def file_names(recording: int) -> dict[str, str]:
    """The three file names of recording NN, plus the synthetic marker this project writes."""
    nn = f"{int(recording):02d}"
    return {"tracks": f"{nn}_tracks.csv", "tracksMeta": f"{nn}_tracksMeta.csv",
            "recordingMeta": f"{nn}_recordingMeta.csv", "synthetic": f"{nn}_synthetic.json"}


@dataclass(frozen=True)
class LaneLayout:
    """Lanes of both carriageways from the markings (HighD y-down positions, m)."""

    upper_markings: tuple[float, ...]
    lower_markings: tuple[float, ...]

    def lanes(self) -> dict[int, tuple[str, int, float, float]]:
        """HighD laneId -> (direction, SUMO lane index, top marking y, bottom marking y)."""
        out: dict[int, tuple[str, int, float, float]] = {}
        u, low = self.upper_markings, self.lower_markings
        for i in range(len(u) - 1):                       # r2l: rightmost = top
            out[i + 2] = ("r2l", i, u[i], u[i + 1])
        n = len(low) - 1
        for j in range(n):                                # l2r: rightmost = bottom
            out[len(u) + 2 + j] = ("l2r", n - 1 - j, low[j], low[j + 1])
        return out

    def lane_widths(self, direction: str) -> list[float]:
        """Lane widths by SUMO lane index (0 = rightmost), m."""
        lanes = sorted((v for v in self.lanes().values() if v[0] == direction), key=lambda v: v[1])
        return [v[3] - v[2] for v in lanes]

    def sumo_lane_index(self, direction: str, y_sumo: np.ndarray) -> np.ndarray:
        """SUMO lane index of SUMO-frame lateral positions on ``direction``'s carriageway,
        clamped to its outer lanes."""
        lanes = sorted((v for v in self.lanes().values() if v[0] == direction), key=lambda v: v[2])
        tops = np.array([v[2] for v in lanes])            # y-down, increasing
        index = np.array([v[1] for v in lanes])
        k = np.clip(np.searchsorted(tops, -np.asarray(y_sumo, float), side="right") - 1, 0, len(lanes) - 1)
        return index[k]

    def carriageway_centre_y(self, direction: str) -> float:
        """SUMO-frame y of the middle between the carriageway's outer markings, m."""
        m = self.upper_markings if direction == "r2l" else self.lower_markings
        return -0.5 * (m[0] + m[-1])


@dataclass
class HighDRecording:
    """The three raw tables of one recording, as read (dataset column names)."""

    recording: int
    tracks: pd.DataFrame
    tracks_meta: pd.DataFrame
    recording_meta: dict[str, Any]
    layout: LaneLayout
    files: dict[str, Path]
    synthetic: bool = False
    synthetic_info: dict[str, Any] = field(default_factory=dict)

    @property
    def frame_rate_hz(self) -> float:
        return float(self.recording_meta["frameRate"])

    @property
    def speed_limit_mps(self) -> float:
        s = float(self.recording_meta["speedLimit"])
        return DEFAULT_SPEED_LIMIT_MPS if s <= 0 else s


# --------------------------------------------------------------------------------------------
# reading with precise errors

def _read_csv(path: Path, columns: tuple[str, ...], numeric: tuple[str, ...]) -> pd.DataFrame:
    """Read a CSV, check its columns, and make ``numeric`` columns numbers (errors name the cell)."""
    if not path.is_file():
        raise DatasetError("file not found", file=path)
    if path.stat().st_size == 0:
        raise DatasetError("empty file", file=path)
    df = _read_fast(path, columns, numeric)
    if df is not None:
        return df
    try:
        df = pd.read_csv(path, skip_blank_lines=False, skipinitialspace=True, low_memory=False)
    except pd.errors.EmptyDataError:
        raise DatasetError("empty file", file=path) from None
    except pd.errors.ParserError as exc:
        raise DatasetError(f"not a valid CSV file ({exc})", file=path) from None
    df.columns = [str(c).strip() for c in df.columns]
    for col in columns:
        if col not in df.columns:
            raise DatasetError(f"missing column (header has: {', '.join(df.columns)})",
                               file=path, line=1, column=col)
    filled = ~df.isna().all(axis=1).to_numpy()
    if filled.any() and not filled[-1]:   # blank lines at the end of the file are no rows
        df = df.iloc[: int(np.flatnonzero(filled)[-1]) + 1]
    if len(df) == 0:
        raise DatasetError("no data rows", file=path, line=2)
    df = df.loc[:, list(columns)]
    for col in columns:
        s = df[col]
        if col in numeric:
            if not pd.api.types.is_numeric_dtype(s.dtype):
                num = pd.to_numeric(s, errors="coerce")
                bad = num.isna() & s.notna()
                if bad.any():
                    i = int(np.flatnonzero(bad.to_numpy())[0])
                    raise DatasetError(f"not a number: {s.iloc[i]!r}", file=path, line=i + 2, column=col)
                s = num
            nan = s.isna().to_numpy()
            if nan.any():
                i = int(np.flatnonzero(nan)[0])
                raise DatasetError("empty or NaN cell", file=path, line=i + 2, column=col)
            if col in _INT_COLUMNS:
                v = s.to_numpy()
                check_int64(v, np.arange(len(v)) + 2, path, col)
                v = v.astype("float64") if v.dtype.kind in "uO" else v
                frac = v != np.round(v)
                if frac.any():
                    i = int(np.flatnonzero(frac)[0])
                    raise DatasetError(f"not an integer: {v[i]!r}", file=path, line=i + 2, column=col)
                s = s.astype(np.int64)
            df[col] = s
        else:
            nan = s.isna().to_numpy()
            if nan.any():
                i = int(np.flatnonzero(nan)[0])
                raise DatasetError("empty cell", file=path, line=i + 2, column=col)
    return df


def _read_fast(path: Path, columns: tuple[str, ...], numeric: tuple[str, ...]) -> pd.DataFrame | None:
    """Typed read of a well-formed file (the common case: ~3x faster, half the memory); None when
    anything is off, so the careful reader below finds and names the bad cell."""
    try:
        header = pd.read_csv(path, nrows=0, skipinitialspace=True).columns
        if [str(c).strip() for c in header] != [str(c) for c in header] or not set(columns) <= set(header):
            return None
        dtypes = {c: (np.int64 if c in _INT_COLUMNS else np.float64) for c in numeric}
        df = pd.read_csv(path, usecols=list(columns), dtype=dtypes, skip_blank_lines=False,
                         engine="c", na_filter=True)
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError, OverflowError):
        return None
    if len(df) == 0:
        return None
    df = df.loc[:, list(columns)]
    if df[list(numeric)].isna().to_numpy().any() or df.drop(columns=list(numeric)).isna().to_numpy().any():
        return None
    return df


def _markings(value: Any, path: Path, column: str) -> tuple[float, ...]:
    try:
        m = tuple(float(v) for v in str(value).strip().split(";") if v.strip() != "")
    except ValueError:
        raise DatasetError(f"lane markings must be ';'-separated numbers, got {value!r}",
                           file=path, line=2, column=column) from None
    if len(m) < 2 or any(b <= a for a, b in zip(m, m[1:])) or any(not np.isfinite(x) for x in m):
        raise DatasetError(f"need >= 2 increasing marking positions, got {value!r}",
                           file=path, line=2, column=column)
    return m


def read_recording(data_dir: Path, recording: int) -> HighDRecording:
    """Read and check the three files of recording ``recording`` in ``data_dir``."""
    data_dir = Path(data_dir).expanduser()
    names = file_names(recording)
    files = {k: data_dir / v for k, v in names.items()}
    csvs = ("tracks", "tracksMeta", "recordingMeta")
    if not any(files[k].is_file() for k in csvs):
        found = sorted({p.name[:2] for p in data_dir.glob("*_tracks.csv")}) if data_dir.is_dir() else []
        raise DatasetError(f"recording {int(recording)} does not exist in {data_dir} "
                           f"(recordings found: {', '.join(found) or 'none'})", file=files["tracks"])
    rm_path = files["recordingMeta"]
    rm = _read_csv(rm_path, RECORDING_META_COLUMNS,
                   numeric=("id", "frameRate", "locationId", "speedLimit", "duration"))
    if len(rm) != 1:
        raise DatasetError(f"expected one row, found {len(rm)}", file=rm_path, line=3)
    meta = rm.iloc[0].to_dict()
    if int(meta["id"]) != int(recording):
        raise DatasetError(f"recording id {int(meta['id'])} does not match the file name's {int(recording)}",
                           file=rm_path, line=2, column="id")
    if not float(meta["frameRate"]) > 0:
        raise DatasetError("frameRate must be > 0", file=rm_path, line=2, column="frameRate")
    layout = LaneLayout(_markings(meta["upperLaneMarkings"], rm_path, "upperLaneMarkings"),
                        _markings(meta["lowerLaneMarkings"], rm_path, "lowerLaneMarkings"))
    if layout.lower_markings[0] <= layout.upper_markings[-1]:
        raise DatasetError("lower carriageway markings overlap the upper ones", file=rm_path, line=2,
                           column="lowerLaneMarkings")

    tm_path = files["tracksMeta"]
    tm = _read_csv(tm_path, TRACKS_META_COLUMNS,
                   numeric=tuple(c for c in TRACKS_META_COLUMNS if c != "class"))
    dup = tm["id"].duplicated().to_numpy()
    if dup.any():
        i = int(np.flatnonzero(dup)[0])
        raise DatasetError(f"duplicate id {int(tm['id'].iloc[i])}", file=tm_path, line=i + 2, column="id")
    bad_dir = ~tm["drivingDirection"].isin([1, 2]).to_numpy()
    if bad_dir.any():
        i = int(np.flatnonzero(bad_dir)[0])
        raise DatasetError(f"drivingDirection must be 1 or 2, got {tm['drivingDirection'].iloc[i]}",
                           file=tm_path, line=i + 2, column="drivingDirection")
    cls = tm["class"].astype(str).str.strip().str.lower()
    bad_cls = ~cls.isin(list(CLASS_OF)).to_numpy()
    if bad_cls.any():
        i = int(np.flatnonzero(bad_cls)[0])
        raise DatasetError(f"unknown class {tm['class'].iloc[i]!r} (Car or Truck)", file=tm_path,
                           line=i + 2, column="class")
    tm = tm.assign(**{"class": cls.map(CLASS_OF)})

    check_sizes(tm, tm_path)
    tr_path = files["tracks"]
    tr = _read_csv(tr_path, TRACKS_COLUMNS, numeric=TRACKS_COLUMNS)
    check_values(tr, tr_path)
    _check_frames(tr, tr_path)
    check_duration(tr, meta, tr_path, rm_path)
    known = tr["id"].isin(tm["id"]).to_numpy()
    if not known.all():
        i = int(np.flatnonzero(~known)[0])
        raise DatasetError(f"id {int(tr['id'].iloc[i])} has no row in {tm_path.name}", file=tr_path,
                           line=i + 2, column="id")
    lanes = layout.lanes()
    dir_of_id = dict(zip(tm["id"].tolist(), tm["drivingDirection"].map(DIRECTION_OF).tolist()))
    lane_dir = tr["laneId"].map({k: v[0] for k, v in lanes.items()})
    unknown = lane_dir.isna().to_numpy()
    if unknown.any():
        i = int(np.flatnonzero(unknown)[0])
        raise DatasetError(f"unknown lane id {int(tr['laneId'].iloc[i])} (lanes from the markings: "
                           f"{', '.join(map(str, sorted(lanes)))})", file=tr_path, line=i + 2, column="laneId")
    wrong = (lane_dir != tr["id"].map(dir_of_id)).to_numpy()
    if wrong.any():
        i = int(np.flatnonzero(wrong)[0])
        raise DatasetError(f"lane id {int(tr['laneId'].iloc[i])} is not on vehicle {int(tr['id'].iloc[i])}'s "
                           f"carriageway", file=tr_path, line=i + 2, column="laneId")
    check_plausible(tr, tm, float(meta["frameRate"]), tr_path, tm_path)
    synthetic, info = False, {}
    if files["synthetic"].is_file():
        synthetic = True
        try:
            info = json.loads(files["synthetic"].read_text())
        except ValueError:
            info = {}
        log.warning("recording %02d in %s is SYNTHETIC (marker %s)", recording, data_dir,
                    files["synthetic"].name)
    return HighDRecording(int(recording), tr, tm, meta, layout,
                          {k: v for k, v in files.items() if k != "synthetic" or synthetic},
                          synthetic, info)


#: |x|, |y| beyond this are not positions on a HighD image (the road is ~420 m long), m.
MAX_POSITION_M: float = 10_000.0
#: Plausible bounding-box extents: length (HighD ``width``) and width (``height``), m.
MAX_LENGTH_M: float = 40.0
MAX_WIDTH_M: float = 5.0
#: The frames' span (last frame / frameRate) may exceed the recording's ``duration`` by this
#: share plus 2 frames (no frame lies after the recording's end) ...
DURATION_TOLERANCE: float = 0.02
#: ... and fall short of it by at most this share (a motorway always has vehicles in view, so
#: the tracks fill the recording; 25 Hz frames read at 30 Hz fall short by 17 %).
DURATION_SHORTFALL_MAX: float = 0.10


def _first_bad(mask: np.ndarray) -> int | None:
    return int(np.flatnonzero(mask)[0]) if mask.any() else None


def check_values(tr: pd.DataFrame, path: Path) -> None:
    """Every number finite; positions within ``MAX_POSITION_M``; box sizes positive and
    plausible. Raises DatasetError at the first bad cell (instead of a netconvert failure, or
    the lane markings blamed, or a vehicle of negative length)."""
    for col in TRACKS_COLUMNS:
        v = tr[col].to_numpy()
        if v.dtype.kind == "f" and (i := _first_bad(~np.isfinite(v))) is not None:
            raise DatasetError(f"not a finite number: {float(v[i]):g}", file=path, line=i + 2, column=col)
    for col in ("x", "y"):
        v = tr[col].to_numpy()
        if (i := _first_bad(np.abs(v) > MAX_POSITION_M)) is not None:
            raise DatasetError(f"position {float(v[i]):g} m is outside the plausible range "
                               f"+-{MAX_POSITION_M:g} m", file=path, line=i + 2, column=col)
    check_sizes(tr, path)


def check_plausible(tr: pd.DataFrame, tm: pd.DataFrame, frame_rate_hz: float, tr_path: Path,
                    tm_path: Path) -> None:
    """Physical plausibility (``converters.plausibility``): ids >= 1 (HighD numbers its vehicles
    from 1), frame counts that agree with tracksMeta, no jump beyond the highest plausible speed,
    no driving backwards or a velocity sign against ``drivingDirection`` (1: upper lanes, to -x;
    2: lower lanes, to +x), no persistent overlap of two vehicles in one lane."""
    ids_m = tm["id"].to_numpy()
    if (i := _first_bad(ids_m <= 0)) is not None:
        raise DatasetError(f"vehicle id {int(ids_m[i])}: HighD ids are >= 1", file=tm_path, line=i + 2, column="id")
    ids, fr = tr["id"].to_numpy(), tr["frame"].to_numpy()
    lines = np.arange(len(tr)) + 2
    uniq, first, counts = np.unique(ids, return_index=True, return_counts=True)
    lo = pd.Series(fr).groupby(ids).min().reindex(uniq).to_numpy()
    hi = pd.Series(fr).groupby(ids).max().reindex(uniq).to_numpy()
    meta_of = tm.set_index("id")
    for col, got in (("numFrames", counts), ("initialFrame", lo), ("finalFrame", hi)):
        want = meta_of[col].reindex(uniq).to_numpy()
        if (k := _first_bad(want != got)) is not None:
            line = int(np.flatnonzero(ids_m == uniq[k])[0]) + 2
            raise DatasetError(f"vehicle {int(uniq[k])}: {col} {int(want[k])}, but {tr_path.name} has "
                               f"{int(got[k])}", file=tm_path, line=line, column=col)
    sign = np.where(tr["id"].map(dict(zip(ids_m, tm["drivingDirection"].to_numpy()))).to_numpy() == 2, 1.0, -1.0)
    x = tr["x"].to_numpy(dtype="float64")
    check_speed_sign(ids, sign * tr["xVelocity"].to_numpy(dtype="float64"), lines, tr_path, "xVelocity")
    check_motion(ids, fr, sign * x, 1.0 / frame_rate_hz, lines, tr_path, "x")
    check_overlaps(ids, fr, tr["laneId"].to_numpy(), x, x + tr["width"].to_numpy(dtype="float64"), lines,
                   tr_path, "x")


def check_sizes(df: pd.DataFrame, path: Path) -> None:
    """``width`` (the length, m) in (0, MAX_LENGTH_M] and ``height`` (the width) in (0, MAX_WIDTH_M]."""
    for col, hi in (("width", MAX_LENGTH_M), ("height", MAX_WIDTH_M)):
        v = df[col].to_numpy(dtype="float64")
        if (i := _first_bad(~(v > 0) | ~(v <= hi))) is not None:
            raise DatasetError(f"vehicle {'length' if col == 'width' else 'width'} {float(v[i]):g} m is not "
                               f"in (0, {hi:g}] m", file=path, line=i + 2, column=col)


def check_duration(tr: pd.DataFrame, meta: Mapping[str, Any], tr_path: Path, rm_path: Path) -> None:
    """The frames span the recording's ``duration`` at ``frameRate`` (a wrong frameRate, e.g. 30
    instead of HighD's 25, would give every time a wrong scale)."""
    rate, duration = float(meta["frameRate"]), float(meta["duration"])
    if not np.isfinite(duration) or duration <= 0:
        raise DatasetError(f"duration must be a positive number, got {duration!r}", file=rm_path,
                           line=2, column="duration")
    span = float(tr["frame"].max()) / rate
    if (span > duration * (1.0 + DURATION_TOLERANCE) + 2.0 / rate
            or span < duration * (1.0 - DURATION_SHORTFALL_MAX)):
        raise DatasetError(f"frameRate {rate:g} Hz makes the frames span {span:.2f} s, but duration is "
                           f"{duration:g} s (HighD records at 25 Hz)", file=rm_path, line=2,
                           column="frameRate")


def _check_frames(tr: pd.DataFrame, path: Path) -> None:
    """Per vehicle: frames strictly increasing by 1 in file order, no duplicates, >= 2 frames."""
    ids = tr["id"].to_numpy()
    fr = tr["frame"].to_numpy()
    if (fr < 0).any():
        i = int(np.flatnonzero(fr < 0)[0])
        raise DatasetError("negative frame", file=path, line=i + 2, column="frame")
    order = np.argsort(ids, kind="stable")
    ids_s, fr_s = ids[order], fr[order]
    same = ids_s[1:] == ids_s[:-1]
    d = fr_s[1:] - fr_s[:-1]
    for mask, what, col in ((same & (d == 0), "duplicate (id, frame)", "frame"),
                            (same & (d < 0), "frames out of order", "frame"),
                            (same & (d > 1), "missing frames (track has a gap)", "frame")):
        if mask.any():
            i = int(order[1:][mask].min())
            raise DatasetError(f"{what} for id {int(ids[i])} at frame {int(fr[i])}", file=path,
                               line=i + 2, column=col)
    uniq, first_idx, counts = np.unique(ids, return_index=True, return_counts=True)
    short = counts < 2
    if short.any():
        i = int(first_idx[short].min())
        raise DatasetError(f"vehicle {int(ids[i])} has fewer than 2 frames", file=path, line=i + 2,
                           column="id")


# --------------------------------------------------------------------------------------------
# normalisation to the SUMO frame

def normalise(rec: HighDRecording) -> pd.DataFrame:
    """The normalised track table (``TRACK_COLUMNS`` order), sorted by (frame, vehicle_id).

    Rows are put in order first and every column is computed once in that order, so the peak
    memory is the raw table plus the output (a full-size recording is ~2 M rows).
    """
    tr, tm = rec.tracks, rec.tracks_meta.set_index("id")
    ids = tr["id"].to_numpy(np.int64)
    uid, inv = np.unique(ids, return_inverse=True)
    names = np.array([f"h{rec.recording}_{i}" for i in uid.tolist()], dtype=object)
    rank = np.argsort(np.argsort(names, kind="stable"), kind="stable")   # lexicographic vehicle_id order
    frame_raw = tr["frame"].to_numpy(np.int64)
    order = np.lexsort((rank[inv], frame_raw))
    inv = inv[order]

    def col(name: str) -> np.ndarray:
        return tr[name].to_numpy(float)[order]

    dir_of_vehicle = tm.loc[uid, "drivingDirection"].map(DIRECTION_OF).to_numpy(object)
    class_of_vehicle = tm.loc[uid, "class"].to_numpy(object)
    l2r = (tm.loc[uid, "drivingDirection"].to_numpy() == 2)[inv]
    length, width = col("width"), col("height")
    cx = col("x") + 0.5 * length
    cy = -(col("y") + 0.5 * width)
    vx, vy = col("xVelocity"), -col("yVelocity")
    speed = np.hypot(vx, vy)
    nominal = np.where(l2r, 90.0, 270.0)
    yaw = (np.degrees(np.arctan2(vx, vy)) - nominal + 180.0) % 360.0 - 180.0
    yaw = np.where(speed >= HEADING_MIN_SPEED_MPS, np.clip(yaw, -MAX_YAW_DEG, MAX_YAW_DEG), 0.0)
    heading = (nominal + yaw) % 360.0
    del nominal, yaw
    del vx, vy
    hr = np.radians(heading)
    ux, uy = np.sin(hr), np.cos(hr)
    del hr
    accel = col("xAcceleration") * ux - col("yAcceleration") * uy
    frame = frame_raw[order] - int(frame_raw.min()) + 1
    front_x, front_y = cx + 0.5 * length * ux, cy + 0.5 * length * uy
    del ux, uy
    # SUMO puts a vehicle moved with moveToXY on the lane under its front bumper, so lane_index
    # is that lane (from the markings); dataset_lane keeps laneId (the box centre's lane). They
    # differ only in the few frames of a lane change when centre and front are in different lanes.
    lane_index = np.empty(len(frame), np.int64)
    lane_index[l2r] = rec.layout.sumo_lane_index("l2r", front_y[l2r])
    lane_index[~l2r] = rec.layout.sumo_lane_index("r2l", front_y[~l2r])
    direction = pd.array(dir_of_vehicle[inv], dtype="string")
    out = pd.DataFrame({
        "vehicle_id": pd.array(names[inv], dtype="string"),
        "source_id": ids[order],
        "frame": frame,
        "time_s": frame / rec.frame_rate_hz,
        "x_m": cx, "y_m": cy,
        "front_x_m": front_x, "front_y_m": front_y,
        "heading_deg": heading, "speed_mps": speed, "accel_mps2": accel,
        "length_m": length, "width_m": width,
        "vclass": pd.array(class_of_vehicle[inv], dtype="string"),
        "direction": direction, "edge_id": direction.copy(),
        "lane_index": lane_index,
        "dataset_lane": tr["laneId"].to_numpy(np.int64)[order],
    }, copy=False)
    return out.loc[:, list(TRACK_COLUMN_NAMES)]


def _lane_agreement(rec: HighDRecording, tracks: pd.DataFrame) -> dict[str, Any]:
    """How often lane_index (front bumper's lane) equals laneId mapped to SUMO (centre's lane)."""
    mapped = tracks["dataset_lane"].map({k: v[1] for k, v in rec.layout.lanes().items()})
    same = float((mapped.to_numpy() == tracks["lane_index"].to_numpy()).mean()) if len(tracks) else 1.0
    return {"definition": "lane_index = lane under the front bumper (SUMO's convention); "
                          "dataset_lane = HighD laneId", "agreement": round(same, 6)}


def network(rec: HighDRecording, tracks: pd.DataFrame, margin_m: float = EDGE_MARGIN_M) -> NetworkSpec:
    """One edge per carriageway (``l2r``, ``r2l``), lanes from the markings, covering the recorded
    x-range (rear to front bumpers) plus ``margin_m``."""
    x_lo = float(np.minimum(tracks["x_m"] - 0.5 * tracks["length_m"], tracks["front_x_m"]).min()) - margin_m
    x_hi = float(np.maximum(tracks["x_m"] + 0.5 * tracks["length_m"], tracks["front_x_m"]).max()) + margin_m
    nodes, edges = [], []
    speed = rec.speed_limit_mps
    for direction in ("l2r", "r2l"):
        y = rec.layout.carriageway_centre_y(direction)
        a, b = (x_lo, x_hi) if direction == "l2r" else (x_hi, x_lo)
        nodes += [NodeSpec(f"{direction}_start", a, y), NodeSpec(f"{direction}_end", b, y)]
        lanes = tuple(LaneSpec(w) for w in rec.layout.lane_widths(direction))
        edges.append(EdgeSpec(direction, f"{direction}_start", f"{direction}_end", lanes, speed))
    return NetworkSpec(tuple(nodes), tuple(edges))


def convert(data_dir: Path, recording: int, out: Path,
            validate: Callable[[ScenarioFiles], Mapping[str, Any]] | None = None,
            margin_m: float = EDGE_MARGIN_M, lane_tolerance_m: float | None = None) -> ScenarioFiles:
    """Read HighD recording ``recording`` from ``data_dir`` and write the scenario folder ``out``.

    Args:
        data_dir: the folder of ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv``.
        recording: the recording id NN (1-60).
        out: the scenario folder to (re)write atomically (``check_output`` says what is refused).
        validate: run on the finished folder before it is moved into place (e.g. the replay
            check); its figures go into meta.json (``write_scenario``).
        margin_m: road beyond the recorded x range at each end, m.
        lane_tolerance_m: the lane-centre check's bound, m (default ``LANE_CENTRE_TOLERANCE_M``).
    Bad data is a ``DatasetError`` naming file, line and field.
    """
    check_output(out, (Path(data_dir),))   # refuse a bad --out before any reading
    rec = read_recording(data_dir, recording)
    tracks = normalise(rec)
    frame_offset = int(rec.tracks["frame"].min()) - 1
    rec.tracks = pd.DataFrame(columns=list(TRACKS_COLUMNS))   # raw table no longer needed: free it
    net = network(rec, tracks, margin_m)
    rm = rec.recording_meta
    geometry = {}
    for direction in ("l2r", "r2l"):
        sub = tracks[tracks["direction"] == direction]
        geometry[direction] = {
            "direction": direction, "driving_direction_highd": 2 if direction == "l2r" else 1,
            "lane_ids_highd": sorted(k for k, v in rec.layout.lanes().items() if v[0] == direction),
            "recorded_x_range_m": [round(float(sub["x_m"].min()), 3), round(float(sub["x_m"].max()), 3)]
            if len(sub) else None,
        }
    meta = ScenarioMeta(
        dataset="highd", synthetic=rec.synthetic,
        sources=tuple(source_entry(p) for p in rec.files.values()),
        synthetic_generator=rec.synthetic_info or {}, recording=rec.recording,
        vehicles_read=int(rec.tracks_meta["id"].nunique()), vehicles_dropped=0, vehicles_dropped_by_reason={},
        geometry=geometry,
        extra={
            "data_dir": str(Path(data_dir).expanduser().resolve()),
            "recording_meta": {k: (v.item() if hasattr(v, "item") else v) for k, v in rm.items()},
            "speed_limit_mps": rec.speed_limit_mps,
            "speed_limit_source": "recordingMeta.speedLimit" if float(rm["speedLimit"]) > 0
            else f"default {DEFAULT_SPEED_LIMIT_MPS:.3f} m/s (130 km/h advisory; recording has no limit)",
            "frame_rate_hz": rec.frame_rate_hz,
            "frame_offset": frame_offset,
            "lane_index_vs_dataset_lane": _lane_agreement(rec, tracks),
        })
    return write_scenario(tracks, net, out, meta, step_length_s=1.0 / rec.frame_rate_hz,
                          validate=validate, source_file=rec.files["recordingMeta"],
                          inputs=(Path(data_dir), *rec.files.values()),
                          lane_tolerance_m=LANE_CENTRE_TOLERANCE_M if lane_tolerance_m is None
                          else lane_tolerance_m)
