"""NGSIM US-101 readers: the raw 18-column text files and the 25-column combined CSV.

Both are read into one table of the dataset's own columns (feet, ft/s, front-centre positions),
checked row by row (bad input -> ``DatasetError`` naming file, line and column), then turned
into the normalised track table of ``sil_sumo.core.schema``: metres, SUMO frame (travel along +x,
y up), centre and front-bumper positions smoothed with a Savitzky-Golay filter, speed and
acceleration re-derived from the smoothed positions, vehicle ids unique per period.
"""
from __future__ import annotations

import json
import logging
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from converters import us101
from converters.errors import DatasetError
from converters.plausibility import check_int64, check_motion
from converters.scenario_files import LANE_CENTRE_TOLERANCE_M, check_output, source_entry, write_scenario
from converters.synth_ngsim_params import PERIODS
from sil_sumo.core.schema import TRACK_COLUMN_NAMES, ScenarioFiles, ScenarioMeta

log = logging.getLogger(__name__)

#: The raw US-101 text files' 18 columns, in order (no header line).
RAW_COLUMNS: tuple[str, ...] = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y",
    "Global_X", "Global_Y", "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID",
    "Preceding", "Following", "Space_Headway", "Time_Headway")

#: The combined CSV's 25 columns, in the order the published file has them.
COMBINED_COLUMNS: tuple[str, ...] = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y",
    "Global_X", "Global_Y", "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID",
    "O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement", "Preceding",
    "Following", "Space_Headway", "Time_Headway", "Location")

#: Columns that must hold whole numbers.
INTEGER_COLUMNS: tuple[str, ...] = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "v_Class", "Lane_ID",
    "Preceding", "Following")

#: Columns kept after the checks (the rest are checked, then not needed by the conversion).
KEPT_COLUMNS: tuple[str, ...] = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y", "v_Length",
    "v_Width", "v_Class", "v_Acc", "Lane_ID")

#: The ``Location`` value of US-101 rows in the combined CSV (compared case-insensitively).
US101_LOCATION = "us-101"

FT_TO_M = 0.3048  #: international foot, m
RAW_CHUNK_ROWS = 250_000  #: rows parsed at a time (bounds the reader's transient memory)
STEP_LENGTH_S = 0.1  #: NGSIM records at 10 Hz
FRAME_MS = 100  #: Global_Time step between frames, ms

#: Lane_ID values on US-101: 1 (leftmost) .. 5 main, 6 auxiliary, 7 on-ramp, 8 off-ramp.
MAIN_LANES: tuple[int, ...] = (1, 2, 3, 4, 5)
AUX_LANE = 6
ON_RAMP_LANE = 7
OFF_RAMP_LANE = 8
LANE_IDS: tuple[int, ...] = (*MAIN_LANES, AUX_LANE, ON_RAMP_LANE, OFF_RAMP_LANE)

#: v_Class -> the schema's vehicle class.
VCLASSES: dict[int, str] = {1: "motorcycle", 2: "car", 3: "truck"}

#: The three US-101 periods (``PERIODS``: name -> start time of day) are in ``converters.synth_ngsim_params``.
PERIOD_LENGTH_S = 15 * 60
#: Global_Time is ms since the Unix epoch; US-101 was filmed on 2005-06-15 under Pacific
#: Daylight Time (UTC-7), so local time of day = UTC time of day - 7 h.
LOCAL_UTC_OFFSET_S = -7 * 3600
#: A vehicle counts to the period its first frame falls in; tracks may start this early.
PERIOD_LEAD_S = 10 * 60


@dataclass(frozen=True)
class SmoothingParams:
    """How noisy NGSIM positions become replayable tracks (docs/architecture.md)."""

    #: Savitzky-Golay window over the front-centre positions, frames (1.5 s at 10 Hz).
    window_frames: int = 15
    #: Polynomial order of the Savitzky-Golay fit.
    polyorder: int = 3
    #: A front-centre jump above this between two frames is a broken track (~180 km/h), m.
    max_step_m: float = 5.0
    #: Below this smoothed speed the heading is held from the last moving frame, m/s.
    heading_hold_speed_mps: float = 0.5


@dataclass
class NgsimRecording:
    """The rows of one US-101 period in the dataset's own columns and units (feet, ft/s)."""

    rows: pd.DataFrame  #: RAW_COLUMNS plus ``line`` (1-based line of the row in ``file``)
    file: Path
    fmt: str  #: 'raw' or 'combined'
    period: str  #: one of PERIODS


@dataclass
class NgsimTracks:
    """Smoothed tracks of one period (schema columns, edge/lane still to assign) + drop counts."""

    tracks: pd.DataFrame
    period: str
    vehicles_read: int
    dropped: dict[str, int] = field(default_factory=dict)
    #: How much the smoothing moved the kept positions / calmed the accelerations.
    noise: dict[str, float] = field(default_factory=dict)

    @property
    def dropped_total(self) -> int:
        return int(sum(self.dropped.values()))


def period_tag(period: str) -> str:
    """'0750am-0805am' -> '0750' (the prefix of vehicle ids 'n0750_<id>')."""
    return period[:4]


def _normalise_name(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", str(name).lower())


def _detect_format(path: Path) -> str:
    """'combined' when the first line is a CSV header naming Vehicle_ID, else 'raw'."""
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        first = fh.readline()
    if not first.strip():
        raise DatasetError("empty file: no rows", path, 1)
    head = first.split(",")
    if len(head) > 1 and any(_normalise_name(h) == "vehicleid" for h in head):
        return "combined"
    return "raw"


def _check_numeric(df: pd.DataFrame, columns: tuple[str, ...], path: Path,
                   line_of: np.ndarray) -> pd.DataFrame:
    """Parse ``columns`` as numbers; a non-numeric cell, NaN or fraction in an integer column
    raises DatasetError at its line."""
    out = {}
    for col in columns:
        raw = df[col]
        if not pd.api.types.is_numeric_dtype(raw):
            num = pd.to_numeric(raw.astype(object), errors="coerce")
            missing_words = raw.astype(str).str.strip().str.lower().isin(["nan", "na", "null", ""])
            bad = num.isna().to_numpy() & raw.notna().to_numpy() & ~missing_words.to_numpy()
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise DatasetError(f"non-numeric value {raw.iloc[i]!r}", path, int(line_of[i]), col)
        else:
            num = raw.astype("float64")
        values = num.to_numpy(dtype="float64")
        nan = np.isnan(values)
        if nan.any():
            i = int(np.flatnonzero(nan)[0])
            raise DatasetError("missing value (NaN)", path, int(line_of[i]), col)
        if col in INTEGER_COLUMNS:
            frac = values != np.round(values)
            if frac.any():
                i = int(np.flatnonzero(frac)[0])
                raise DatasetError(f"expected a whole number, got {values[i]!r}", path,
                                   int(line_of[i]), col)
            check_int64(values, line_of, path, col)
            values = values.astype("int64")
        if col in KEPT_COLUMNS:
            out[col] = values
    return pd.DataFrame(out)


def _period_of_time_ms(global_time_ms: np.ndarray) -> np.ndarray:
    """Index into PERIODS of each Global_Time (ms since epoch), -1 if in none."""
    tod = ((global_time_ms // 1000) + LOCAL_UTC_OFFSET_S) % 86400
    starts = np.array(list(PERIODS.values()))
    idx = np.full(len(tod), -1, dtype=np.int64)
    for k, s in enumerate(starts):
        lo = s - (PERIOD_LEAD_S if k == 0 else 0)
        hi = s + PERIOD_LENGTH_S + (PERIOD_LEAD_S if k == len(starts) - 1 else 0)
        idx[(tod >= lo) & (tod < hi)] = k
    return idx


def _check_rows(df: pd.DataFrame, path: Path, check_order: bool = True) -> None:
    """Per-row domain checks, duplicates, then per-vehicle frame order (rows in file order;
    ``check_order`` False for the combined CSV, a database export without a row order)."""
    line = df["line"].to_numpy()
    lanes = df["Lane_ID"].to_numpy()
    bad = ~np.isin(lanes, LANE_IDS)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DatasetError(f"unknown lane id {int(lanes[i])} (US-101 has {list(LANE_IDS)})",
                           path, int(line[i]), "Lane_ID")
    cls = df["v_Class"].to_numpy()
    bad = ~np.isin(cls, list(VCLASSES))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DatasetError(f"unknown vehicle class {int(cls[i])} (1 motorcycle, 2 auto, 3 truck)",
                           path, int(line[i]), "v_Class")
    for col in ("v_Length", "v_Width"):
        v = df[col].to_numpy()
        bad = v <= 0
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DatasetError(f"vehicle size must be positive, got {v[i]!r}", path,
                               int(line[i]), col)
    key = df[["Vehicle_ID", "Frame_ID"]]
    dup = key.duplicated().to_numpy()
    if dup.any():
        i = int(np.flatnonzero(dup)[0])
        raise DatasetError(f"duplicate row for vehicle {int(df['Vehicle_ID'].iloc[i])} "
                           f"frame {int(df['Frame_ID'].iloc[i])}", path, int(line[i]), "Frame_ID")
    order = np.argsort(df["Vehicle_ID"].to_numpy(), kind="stable")
    vid = df["Vehicle_ID"].to_numpy()[order]
    frame = df["Frame_ID"].to_numpy()[order]
    same = vid[1:] == vid[:-1]
    back = same & (frame[1:] < frame[:-1])
    if check_order and back.any():
        j = int(np.flatnonzero(back)[0]) + 1
        raise DatasetError(f"frames out of order for vehicle {int(vid[j])}: frame {int(frame[j])} "
                           f"after frame {int(frame[j - 1])}", path, int(line[order][j]), "Frame_ID")
    counts = pd.Series(vid).value_counts()
    short = counts[counts < 2]
    if len(short):
        v = int(short.index.min())
        i = int(np.flatnonzero(df["Vehicle_ID"].to_numpy() == v)[0])
        raise DatasetError(f"vehicle {v} has fewer than 2 frames", path, int(line[i]), "Vehicle_ID")
    check_plausible(df, path, complete_tracks=check_order)


def check_plausible(df: pd.DataFrame, path: Path, complete_tracks: bool = True) -> None:
    """Physical plausibility (``converters.plausibility``): Vehicle_ID >= 1; in a raw file (whole
    tracks) Total_Frames equal to the vehicle's rows and Global_Time advancing FRAME_MS per
    Frame_ID; no driving backwards (Local_Y grows
    along US-101's direction). Tracks with frame gaps or jumps are dropped and counted by
    ``smooth_tracks``; overlaps are not refused here (NGSIM's published trajectories are known to
    hold overlapping vehicles: Coifman & Li 2017)."""
    line = df["line"].to_numpy()
    vid = df["Vehicle_ID"].to_numpy()
    if (bad := vid <= 0).any():
        i = int(np.flatnonzero(bad)[0])
        raise DatasetError(f"vehicle id {int(vid[i])}: NGSIM ids are >= 1", path, int(line[i]), "Vehicle_ID")
    frame = df["Frame_ID"].to_numpy()
    if complete_tracks:
        n = pd.Series(vid).map(pd.Series(vid).value_counts()).to_numpy()
        g = pd.Series(frame).groupby(vid)
        span = (g.transform("max") - g.transform("min") + 1).to_numpy()
        total = df["Total_Frames"].to_numpy()
        # a track with a gap (span > rows) is dropped and counted later (smooth_tracks)
        if (bad := (total != n) & (span == n)).any():
            i = int(np.flatnonzero(bad)[0])
            raise DatasetError(f"vehicle {int(vid[i])}: Total_Frames {int(total[i])}, but the file has {int(n[i])} "
                               f"rows of it", path, int(line[i]), "Total_Frames")
        offset = df["Global_Time"].to_numpy() - frame * FRAME_MS
        first = pd.Series(offset).groupby(vid).transform("first").to_numpy()
        if (bad := np.abs(offset - first) > 1).any():
            i = int(np.flatnonzero(bad)[0])
            raise DatasetError(f"vehicle {int(vid[i])}: Global_Time does not advance {FRAME_MS} ms per Frame_ID",
                               path, int(line[i]), "Global_Time")
    y = df["Local_Y"].to_numpy(dtype="float64") * FT_TO_M
    check_motion(vid, frame, y, STEP_LENGTH_S, line, path, "Local_Y", jumps=False)   # jumps: dropped, counted


def _file_period(df: pd.DataFrame, path: Path, period: str | None) -> str:
    """The period of a raw file (one file = one period): from its name if it has one
    (``trajectories-0805am-0820am.txt``), else the period most of its vehicles start in. All its
    rows are kept (a vehicle may start seconds before the period's nominal start)."""
    if period is not None and period not in PERIODS:
        raise DatasetError(f"period {period!r} does not exist; US-101 periods are "
                           f"{', '.join(PERIODS)}", path, None, "Global_Time")
    named = [p for p in PERIODS if p in path.name]
    if named:
        found = named[0]
    else:
        first_time = df.groupby("Vehicle_ID", sort=False)["Global_Time"].min().to_numpy()
        pidx = _period_of_time_ms(first_time)
        if (pidx < 0).all():
            i = int(np.argmin(df["Global_Time"].to_numpy()))
            raise DatasetError(f"Global_Time {int(df['Global_Time'].iloc[i])} ms is in none of the "
                               f"US-101 periods ({', '.join(PERIODS)})", path,
                               int(df["line"].iloc[i]), "Global_Time")
        found = list(PERIODS)[int(np.bincount(pidx[pidx >= 0]).argmax())]
    if period is not None and period != found:
        raise DatasetError(f"period {period!r} is not in this file (it holds {found})", path, None,
                           "Global_Time")
    return found


def read_raw(path: Path, period: str | None = None) -> NgsimRecording:
    """Read one raw 18-column US-101 text file (whitespace-separated, no header, one period)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError("file not found", path)
    if path.stat().st_size == 0:
        raise DatasetError("empty file: no rows", path, 1)
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        first = fh.readline()
    header = 1 if "vehicleid" in [_normalise_name(c) for c in first.split()] else 0
    parts: list[pd.DataFrame] = []
    next_line = 1 + header
    try:
        # numbers parse directly (fast); a column with a bad cell comes back as text and is
        # located by _check_numeric. Blank lines are kept so line numbers stay exact. Read in
        # chunks so only the kept columns of the whole file are in memory at once.
        reader = pd.read_csv(path, sep=r"\s+", header=None, skiprows=header, engine="c",
                             skip_blank_lines=False, chunksize=RAW_CHUNK_ROWS)
        for df in reader:
            if df.shape[1] != len(RAW_COLUMNS):
                raise DatasetError(f"expected {len(RAW_COLUMNS)} whitespace-separated columns "
                                   f"({', '.join(RAW_COLUMNS)}), found {df.shape[1]}", path,
                                   next_line)
            df.columns = list(RAW_COLUMNS)
            lines = np.arange(next_line, next_line + len(df))
            next_line += len(df)
            blank = df.isna().all(axis=1).to_numpy()
            if blank.any():
                df, lines = df[~blank].reset_index(drop=True), lines[~blank]
            if df.empty:
                continue
            part = _check_numeric(df, RAW_COLUMNS, path, lines)
            part["line"] = lines
            parts.append(part)
    except pd.errors.EmptyDataError:
        raise DatasetError("empty file: no rows", path, 1) from None
    except pd.errors.ParserError as exc:
        m = re.search(r"line (\d+), saw (\d+)", str(exc))
        line = int(m.group(1)) + header if m else None
        raise DatasetError(f"expected {len(RAW_COLUMNS)} columns"
                           + (f", found {m.group(2)}" if m else f": {exc}"), path, line) from None
    if not parts:
        raise DatasetError("empty file: no rows", path, 1)
    num = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    del parts
    _check_rows(num, path)
    name = _file_period(num, path, period)
    return NgsimRecording(rows=num, file=path, fmt="raw", period=name)


def _combined_column_map(header: list[str], path: Path) -> dict[str, str]:
    """File column -> canonical name; any known spelling (case, '_', ' ') is accepted."""
    by_norm = {_normalise_name(c): c for c in COMBINED_COLUMNS}
    aliases = {"globaltimems": "Global_Time", "vlen": "v_Length", "vlength": "v_Length",
               "vwidth": "v_Width", "vclass": "v_Class", "vvel": "v_Vel", "vacc": "v_Acc",
               "laneid": "Lane_ID", "spaceheadway": "Space_Headway",
               "timeheadway": "Time_Headway", "ozone": "O_Zone", "dzone": "D_Zone",
               "intid": "Int_ID", "sectionid": "Section_ID"}
    mapping: dict[str, str] = {}
    for col in header:
        n = _normalise_name(col)
        canon = by_norm.get(n) or aliases.get(n)
        if canon is not None and canon not in mapping.values():
            mapping[col] = canon
    missing = [c for c in COMBINED_COLUMNS if c not in mapping.values()]
    if missing:
        raise DatasetError(f"missing column(s) {', '.join(missing)} (combined NGSIM CSV has "
                           f"{', '.join(COMBINED_COLUMNS)})", path, 1, missing[0])
    return mapping


def read_combined(path: Path, period: str | None = None, chunk_rows: int = 1_000_000
                  ) -> NgsimRecording:
    """Read the 25-column combined NGSIM CSV, keeping ``Location`` == us-101 and one period."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError("file not found", path)
    if path.stat().st_size == 0:
        raise DatasetError("empty file: no rows", path, 1)
    try:
        header = pd.read_csv(path, nrows=0).columns.tolist()
    except pd.errors.EmptyDataError:
        raise DatasetError("empty file: no rows", path, 1) from None
    mapping = _combined_column_map(header, path)
    inverse = {v: k for k, v in mapping.items()}
    usecols = [inverse[c] for c in (*RAW_COLUMNS, "Location")]
    parts: list[pd.DataFrame] = []
    first_line = 2
    total = 0
    try:
        # numbers parse directly; a column with a bad cell comes back as text (_check_numeric)
        reader = pd.read_csv(path, usecols=usecols, dtype={inverse["Location"]: str},
                             chunksize=chunk_rows, skip_blank_lines=False)
        for chunk in reader:
            lines = np.arange(first_line, first_line + len(chunk))
            first_line += len(chunk)
            total += len(chunk)
            chunk = chunk.rename(columns=mapping)
            loc = chunk["Location"].astype(str).str.strip().str.lower()
            keep = (loc == US101_LOCATION).to_numpy()
            if not keep.any():
                continue
            chunk, lines = chunk[keep].reset_index(drop=True), lines[keep]
            num = _check_numeric(chunk, RAW_COLUMNS, path, lines)
            num["line"] = lines
            parts.append(num)
    except pd.errors.ParserError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise DatasetError(f"malformed CSV row: {exc}", path, int(m.group(1)) if m else None) from None
    if total == 0:
        raise DatasetError("empty file: no rows", path, 2)
    if not parts:
        raise DatasetError(f"no rows with Location {US101_LOCATION!r}", path, None, "Location")
    df = pd.concat(parts, ignore_index=True)
    pidx = _period_of_time_ms(df["Global_Time"].to_numpy())
    if (pidx < 0).any():
        i = int(np.flatnonzero(pidx < 0)[0])
        raise DatasetError(f"Global_Time {int(df['Global_Time'].iloc[i])} ms is in none of the "
                           f"US-101 periods ({', '.join(PERIODS)})", path, int(df["line"].iloc[i]),
                           "Global_Time")
    # A vehicle belongs to the period of its earliest row within one continuous track; ids
    # are reused across periods, so tracks of one id more than a period apart are different.
    df = df.assign(_p=pidx).sort_values(["Vehicle_ID", "Global_Time", "line"], kind="stable")
    vid = df["Vehicle_ID"].to_numpy()
    gt = df["Global_Time"].to_numpy()
    new_track = np.ones(len(df), dtype=bool)
    new_track[1:] = (vid[1:] != vid[:-1]) | (gt[1:] - gt[:-1] > PERIOD_LENGTH_S * 1000 // 3)
    track_no = np.cumsum(new_track)
    first_p = df["_p"].to_numpy()[new_track][track_no - 1]
    names = list(PERIODS)
    if period is not None and period not in PERIODS:
        raise DatasetError(f"period {period!r} does not exist; US-101 periods are "
                           f"{', '.join(PERIODS)}", path, None, "Global_Time")
    present = sorted(set(first_p.tolist()))
    k = present[0] if period is None else names.index(period)
    if k not in present:
        raise DatasetError(f"period {period!r} is not in this file (it has "
                           f"{', '.join(names[p] for p in present)})", path, None, "Global_Time")
    rows = df[first_p == k].drop(columns="_p").sort_values("line", kind="stable")
    rows = rows.reset_index(drop=True)
    _check_rows(rows, path, check_order=False)
    return NgsimRecording(rows=rows, file=path, fmt="combined", period=names[k])


def read_us101(path: Path, period: str | None = None) -> NgsimRecording:
    """Read a US-101 file in either format (detected from its first line)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError("file not found", path)
    if path.stat().st_size == 0:
        raise DatasetError("empty file: no rows", path, 1)
    fmt = _detect_format(path)
    rec = read_combined(path, period) if fmt == "combined" else read_raw(path, period)
    check_recording(rec)
    return rec


# --------------------------------------------------------------------------------------------
# plausibility of a whole recording: values, units, one period per file

#: |Local_X|, |Local_Y| beyond this are not US-101 positions (the study area is ~2100 ft), ft.
MAX_LOCAL_FT = 100_000.0
#: Median car (v_Class 2) length below this means the file is not in feet (cars are ~15 ft,
#: i.e. ~4.6 m), ft.
MIN_MEDIAN_CAR_LENGTH_FT = 8.0
#: Median spacing of the main lanes' centres below this means the file is not in feet (US-101
#: lanes are ~12 ft, i.e. ~3.7 m), ft.
MIN_LANE_SPACING_FT = 7.0
#: A second period counts when at least this share of the vehicles start in it (a few tracks
#: of one period may begin just past its nominal end).
SECOND_PERIOD_MIN_SHARE = 0.05


def check_recording(rec: NgsimRecording) -> None:
    """Checks of a whole recording beyond single cells: finite and plausible values, feet, and
    one period per raw file. Raises ``DatasetError`` naming the file, line and column."""
    check_finite(rec.rows, rec.file)
    check_feet(rec.rows, rec.file)
    if rec.fmt == "raw":
        check_single_period(rec.rows, rec.file)


def check_finite(df: pd.DataFrame, path: Path) -> None:
    """No inf and no implausibly large position or size (e.g. 1e300)."""
    line = df["line"].to_numpy()
    for col, bound in (("Local_X", MAX_LOCAL_FT), ("Local_Y", MAX_LOCAL_FT), ("v_Length", 1000.0),
                       ("v_Width", 100.0), ("v_Acc", 1000.0)):
        v = df[col].to_numpy(dtype="float64")
        bad = ~np.isfinite(v) | (np.abs(v) > bound)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DatasetError(f"implausible value {float(v[i]):g} (|value| must be finite and <= {bound:g})",
                               path, int(line[i]), col)


def check_feet(df: pd.DataFrame, path: Path) -> None:
    """NGSIM is in feet: a file in metres (cars ~4.5 long, lanes ~3.7 apart) is refused, since
    it would give 1.1 m lanes that still replay exactly."""
    first = df.drop_duplicates("Vehicle_ID")
    cars = first.loc[first["v_Class"] == 2, "v_Length"].to_numpy()
    car_len = float(np.median(cars)) if len(cars) else None
    main = df[df["Lane_ID"].isin(MAIN_LANES)]
    centres = main.groupby("Lane_ID")["Local_X"].median()
    spacing = None
    if len(centres) >= 2:
        spacing = float((centres.iloc[-1] - centres.iloc[0]) / (centres.index[-1] - centres.index[0]))
    small_car = car_len is not None and car_len < MIN_MEDIAN_CAR_LENGTH_FT
    narrow = spacing is not None and abs(spacing) < MIN_LANE_SPACING_FT
    if small_car or narrow:
        what = []
        if car_len is not None:
            what.append(f"median car length {car_len:.2f}")
        if spacing is not None:
            what.append(f"lane spacing {abs(spacing):.2f}")
        col = "v_Length" if small_car else "Local_X"
        i = int(np.flatnonzero(df[col].notna().to_numpy())[0])
        raise DatasetError(f"the values look like metres, not feet ({', '.join(what)}; NGSIM cars are "
                           f"~15 ft and lanes ~12 ft): use the original file in feet",
                           path, int(df["line"].iloc[i]), col)


def check_single_period(df: pd.DataFrame, path: Path) -> None:
    """A raw file holds one period: vehicles starting in two periods (two files concatenated)
    would make one scenario spanning both."""
    first = df.groupby("Vehicle_ID", sort=False).agg(t=("Global_Time", "min"), line=("line", "min"))
    pidx = _period_of_time_ms(first["t"].to_numpy())
    counts = np.bincount(pidx[pidx >= 0], minlength=len(PERIODS))
    n = max(int(counts.sum()), 1)
    present = [k for k, c in enumerate(counts) if c / n >= SECOND_PERIOD_MIN_SHARE and c >= 2]
    if len(present) > 1:
        names = list(PERIODS)
        second = present[1]
        line = int(first["line"].to_numpy()[pidx == second].min())
        raise DatasetError(f"vehicles of {len(present)} US-101 periods in one raw file ("
                           + ", ".join(f"{names[k]}: {int(counts[k])}" for k in present)
                           + " vehicles); a raw file holds one period: split it", path, line, "Global_Time")


def _heading_deg(vx: np.ndarray, vy: np.ndarray, hold_speed_mps: float) -> np.ndarray:
    """SUMO navigational heading (0 = north, 90 = +x) from velocity; held while slow or
    reversing (smoothing noise), +x before the first moving frame."""
    moving = (np.hypot(vx, vy) >= hold_speed_mps) & (vx > 0)
    ang = np.degrees(np.arctan2(vx, vy))
    idx = np.where(moving, np.arange(len(vx)), -1)
    idx = np.maximum.accumulate(idx)
    out = np.where(idx >= 0, ang[np.maximum(idx, 0)], 90.0)
    return out


def smooth_tracks(rec: NgsimRecording, params: SmoothingParams = SmoothingParams()) -> NgsimTracks:
    """Metres, SUMO frame, smoothed front/centre, re-derived speed/acceleration; broken tracks
    (frame gaps, shorter than the filter window, jumps) are dropped and counted by reason."""
    from scipy.signal import savgol_filter  # lazy: scipy (0.4-2 s): only this step uses it
    df = rec.rows
    v, t = df["Vehicle_ID"].to_numpy(), df["Global_Time"].to_numpy()
    if not bool(np.all((v[1:] > v[:-1]) | ((v[1:] == v[:-1]) & (t[1:] > t[:-1])))):
        df = df.sort_values(["Vehicle_ID", "Global_Time"], kind="stable").reset_index(drop=True)
    # The replay frame counts from the period's first Global_Time (Frame_ID counters differ
    # between the periods mixed in the combined CSV); frame 0 = the state before SUMO's step 1.
    time0 = int(df["Global_Time"].min())
    tag = period_tag(rec.period)
    dropped = {"frame_gap": 0, "too_short": 0, "jump": 0}
    vids = df["Vehicle_ID"].to_numpy()
    bounds = np.flatnonzero(np.r_[True, vids[1:] != vids[:-1], True])
    fx_all = df["Local_Y"].to_numpy() * FT_TO_M  # along travel -> +x
    fy_all = -df["Local_X"].to_numpy() * FT_TO_M  # Local_X grows to the right -> -y
    frames_all = np.rint((df["Global_Time"].to_numpy() - time0) / FRAME_MS).astype(np.int64) + 1
    lengths_all, widths_all = df["v_Length"].to_numpy(), df["v_Width"].to_numpy()
    classes_all, lanes_all = df["v_Class"].to_numpy(), df["Lane_ID"].to_numpy()
    w = params.window_frames
    names = ("vehicle_id", "source_id", "frame", "x_m", "y_m", "front_x_m", "front_y_m",
             "heading_deg", "speed_mps", "accel_mps2", "length_m", "width_m", "vclass",
             "dataset_lane")
    cols: dict[str, list[np.ndarray]] = {c: [] for c in names}
    sq = [0.0, 0.0, 0]  # sum of squared longitudinal / lateral corrections, rows
    for a, b in zip(bounds[:-1], bounds[1:]):
        frames = frames_all[a:b]
        n = b - a
        if np.any(np.diff(frames) != 1):
            dropped["frame_gap"] += 1
            continue
        if n < w:
            dropped["too_short"] += 1
            continue
        fx, fy = fx_all[a:b], fy_all[a:b]
        if np.max(np.hypot(np.diff(fx), np.diff(fy))) > params.max_step_m:
            dropped["jump"] += 1
            continue
        xy = np.vstack([fx, fy])
        sx, sy = savgol_filter(xy, w, params.polyorder, axis=-1)
        sq[0] += float(np.sum((sx - fx) ** 2))
        sq[1] += float(np.sum((sy - fy) ** 2))
        sq[2] += n
        vx, vy = savgol_filter(xy, w, params.polyorder, deriv=1, delta=STEP_LENGTH_S, axis=-1)
        ax, ay = savgol_filter(xy, w, params.polyorder, deriv=2, delta=STEP_LENGTH_S, axis=-1)
        heading = _heading_deg(vx, vy, params.heading_hold_speed_mps)
        hr = np.radians(heading)
        ux, uy = np.sin(hr), np.cos(hr)
        length = float(np.median(lengths_all[a:b])) * FT_TO_M
        width = float(np.median(widths_all[a:b])) * FT_TO_M
        source = int(vids[a])
        cols["vehicle_id"].append(np.full(n, f"n{tag}_{source}", dtype=object))
        cols["source_id"].append(np.full(n, source, dtype=np.int64))
        cols["frame"].append(frames)
        cols["x_m"].append(sx - 0.5 * length * ux)
        cols["y_m"].append(sy - 0.5 * length * uy)
        cols["front_x_m"].append(sx)
        cols["front_y_m"].append(sy)
        cols["heading_deg"].append(heading)
        cols["speed_mps"].append(np.maximum(vx * ux + vy * uy, 0.0))
        cols["accel_mps2"].append(ax * ux + ay * uy)
        cols["length_m"].append(np.full(n, length))
        cols["width_m"].append(np.full(n, width))
        cols["vclass"].append(np.full(n, VCLASSES[int(np.bincount(classes_all[a:b]).argmax())],
                                      dtype=object))
        cols["dataset_lane"].append(lanes_all[a:b].astype(np.int64))
    n_read = len(bounds) - 1
    if cols["frame"]:
        data = {c: np.concatenate(v) for c, v in cols.items()}
        del cols
        tracks = pd.DataFrame(data)
        del data
        tracks["time_s"] = tracks["frame"] * STEP_LENGTH_S
        tracks["direction"] = "l2r"
        tracks["edge_id"] = ""
        tracks["lane_index"] = np.int64(-1)
    else:
        tracks = pd.DataFrame({c: pd.Series(dtype="float64") for c in TRACK_COLUMN_NAMES})
    tracks = tracks[list(TRACK_COLUMN_NAMES)]
    tracks = tracks.astype({"vehicle_id": "string", "vclass": "string", "direction": "string",
                            "edge_id": "string"})
    # in (frame, vehicle_id) order, as tracks.parquet stores it (the writer then copies nothing)
    tracks = tracks.sort_values(["frame", "vehicle_id"], kind="stable").reset_index(drop=True)
    noise: dict[str, float] = {}
    if sq[2]:
        raw_acc = np.abs(df["v_Acc"].to_numpy() * FT_TO_M)
        noise = {
            "rms_longitudinal_correction_m": round(float(np.sqrt(sq[0] / sq[2])), 4),
            "rms_lateral_correction_m": round(float(np.sqrt(sq[1] / sq[2])), 4),
            "share_abs_accel_over_3mps2_recorded": round(float(np.mean(raw_acc > 3.0)), 4),
            "share_abs_accel_over_3mps2_smoothed": round(
                float(np.mean(np.abs(tracks["accel_mps2"].to_numpy()) > 3.0)), 4)}
    return NgsimTracks(tracks=tracks, period=rec.period, vehicles_read=n_read, dropped=dropped,
                       noise=noise)


#: Raw US-101 file names as NGSIM publishes them, per period.
RAW_FILE_PATTERN = "trajectories-{period}.txt"
#: Sidecar written next to a synthetic recording; its presence marks the data "synthetic".
SYNTHETIC_MARKER_SUFFIX = ".synthetic.json"

def find_source(source: Path, period: str | None) -> Path:
    """The US-101 file to read: ``source`` itself, or in a folder the raw file of ``period``
    (``trajectories-0750am-0805am.txt`` ...), else the one raw file, else a combined ``*.csv``."""
    source = Path(source).expanduser()
    if source.is_file():
        return source
    if not source.exists():
        raise DatasetError("file not found", source)
    if period is not None and period not in PERIODS:
        raise DatasetError(f"period {period!r} does not exist; US-101 periods are "
                           f"{', '.join(PERIODS)}", source, None, "Global_Time")
    raws = sorted(p for p in source.glob("*.txt") if not p.name.endswith(SYNTHETIC_MARKER_SUFFIX))
    wanted = [p for p in raws if period is not None and period in p.name]
    if wanted:
        return wanted[0]
    if period is None and raws:
        return raws[0]
    csvs = sorted(source.glob("*.csv"))
    if csvs:
        return csvs[0]
    raise DatasetError("no US-101 file found (expected "
                       f"{RAW_FILE_PATTERN.format(period=period or '<period>')} or a combined *.csv)",
                       source)


def synthetic_marker(path: Path) -> Path:
    """Where the synthetic generator records that ``path`` is synthetic."""
    return path.with_name(path.name + SYNTHETIC_MARKER_SUFFIX)


def vehicle_routes(tracks: pd.DataFrame) -> dict[str, tuple[str, ...]]:
    """Vehicle id -> the edges it drives in order (first appearance), cut where the sequence is
    not a connection of the network (e.g. noise at a boundary of a standing vehicle)."""
    succ = {us101.MAIN_IN: {us101.WEAVE}, us101.ON_RAMP: {us101.WEAVE},
            us101.WEAVE: {us101.MAIN_OUT, us101.OFF_RAMP}}
    out: dict[str, tuple[str, ...]] = {}
    t = tracks.sort_values(["vehicle_id", "frame"], kind="stable")
    for vid, edges in t.groupby("vehicle_id", sort=False)["edge_id"]:
        seq = list(dict.fromkeys(edges.tolist()))
        route = [seq[0]]
        for e in seq[1:]:
            if e not in succ.get(route[-1], set()):
                break
            route.append(e)
        out[str(vid)] = tuple(route)
    return out


def place_layout(tracks: pd.DataFrame, evidence: "us101.LayoutEvidence" = us101.LAYOUT_EVIDENCE,
                 margin_m: float = us101.DRIFT_MARGIN_M
                 ) -> tuple[pd.DataFrame, "us101.Us101Layout", dict[str, Any], dict[str, Any]]:
    """The US-101 layout from the tracks (``us101.layout_from_tracks``: auxiliary lane and ramps
    from the data only with enough evidence), after dropping every vehicle with a row whose
    Local_X lies more than ``margin_m`` outside every lane (drift), placed again without them.
    Returns (kept tracks, layout, layout-source record, drift record {vehicles, rows, ids})."""
    layout = us101.layout_from_tracks(tracks, evidence=evidence)
    off = us101.off_every_lane(tracks["front_x_m"].to_numpy(), tracks["front_y_m"].to_numpy(),
                               layout, margin_m)
    ids = sorted(int(v) if str(v).isdigit() else str(v)
                 for v in pd.unique(tracks["vehicle_id"].to_numpy()[off]))
    drift = {"vehicles": len(ids), "rows": int(off.sum()), "margin_m": margin_m, "vehicle_ids": ids[:50]}
    if ids:
        bad = tracks["vehicle_id"].isin(pd.unique(tracks["vehicle_id"].to_numpy()[off]))
        tracks = tracks.loc[~bad].reset_index(drop=True)
        if not tracks.empty:
            layout = us101.layout_from_tracks(tracks, evidence=evidence)
    source = us101.layout_evidence(tracks, evidence) if not tracks.empty else {}
    return tracks, layout, source, drift


def lane_check_message(bad: dict[str, Any], tolerance_m: float) -> str:
    """The lane-centre check's error in NGSIM's terms (Lane_ID, Local_X in feet)."""
    lane_id = us101.lane_id_of(str(bad["edge"]), int(bad["lane_index"]))
    off = abs(float(bad["mean_offset_m"]))
    return (f"Lane_ID {lane_id} (SUMO lane {bad['lane_index']} of edge {bad['edge']}): the mean "
            f"Local_X of its {bad['vehicle_frames']} rows is {off:.2f} m ({off / us101.FT:.1f} ft) "
            f"from the lane centre placed from the data (tolerance {tolerance_m} m); the Lane_ID "
            "labels and Local_X positions disagree (relax the bound with --lane-tolerance-m)")


def convert(source: Path, out: Path, period: str | None = None,
            validate: Callable[[ScenarioFiles], dict] | None = None,
            params: SmoothingParams = SmoothingParams(),
            lane_tolerance_m: float | None = None) -> ScenarioFiles:
    """Convert one US-101 period (raw text file, combined CSV, or a folder holding them) into the
    scenario folder ``out`` (network, demand, tracks.parquet, .sumocfg, meta.json), atomically.

    ``period`` None = the file's (first) period. ``validate`` (e.g. the replay check) runs on
    the finished folder before it is moved into place; its figures go into meta.json.
    ``lane_tolerance_m``: the lane-centre check's bound, m (default ``LANE_CENTRE_TOLERANCE_M``);
    ``params``: the smoothing (Savitzky-Golay window, frames, and order; the broken-track jump, m).
    Bad data is a ``DatasetError`` naming file, line and field.
    Vehicles drifting off every lane are dropped and counted (``place_layout``).
    """
    check_output(out, (Path(source),))   # refuse a bad --out before any reading
    path = find_source(Path(source), period)
    marker = synthetic_marker(path)
    synthetic = marker.is_file()
    tag = "SYNTHETIC " if synthetic else ""
    log.info("reading %sNGSIM US-101 %s", tag, path)
    rec = read_us101(path, period)
    sm = smooth_tracks(rec, params)
    fmt, period_name = rec.fmt, rec.period
    del rec  # the raw rows are not needed any more (memory: a period has ~1-2 M rows)
    if sm.tracks.empty:
        raise DatasetError(f"no vehicle of period {period_name} has an unbroken track "
                           f"(dropped: {sm.dropped})", path)
    tracks, layout, layout_source, drift = place_layout(sm.tracks)
    dropped = dict(sm.dropped, off_every_lane=drift["vehicles"])
    if drift["vehicles"]:
        log.warning("%sUS-101 %s: dropped %d vehicle(s) whose Local_X drifts off every lane "
                    "(%d rows more than %.1f m outside the nearest lane)", tag, period_name,
                    drift["vehicles"], drift["rows"], drift["margin_m"])
        if tracks.empty:
            raise DatasetError(f"every vehicle of period {period_name} drifts off every lane "
                               "(Local_X far outside the lanes placed from Lane_ID)", path, None, "Local_X")
    for name, feat in layout_source.items():
        if isinstance(feat, dict):
            log.warning("%sUS-101 %s: %s (Lane_ID %d) placed from %s (%d rows, %d vehicles; "
                        "data needs >= %d rows and >= %d vehicles)", tag, period_name,
                        name.replace("_", " "), feat["lane_id"],
                        "the data" if feat["source"] == "data" else "the default layout",
                        feat["rows"], feat["vehicles"], layout_source["min_rows"],
                        layout_source["min_vehicles"])
    # SUMO places a vehicle by its front bumper (moveToXY), so edge and lane are those of the
    # front-bumper centre: the replay then reports exactly the recorded edge and lane.
    edge, lane = us101.assign_lanes(tracks["front_x_m"].to_numpy(), tracks["front_y_m"].to_numpy(),
                                    layout)
    tracks = tracks.assign(edge_id=pd.array(edge, dtype="string"), lane_index=lane)
    lane_means = {}
    for k, grp in tracks.groupby("dataset_lane"):
        centre = us101.lane_centre_y(layout, int(k), grp["x_m"].to_numpy())
        lane_means[str(int(k))] = {"vehicle_frames": int(len(grp)),
                                   "mean_recorded_y_m": round(float(grp["y_m"].mean()), 4),
                                   "lane_centre_y_m": round(float(np.mean(centre)), 4)}
    for n, c in sm.dropped.items():   # (off_every_lane is reported above)
        if c:
            log.warning("%sUS-101 %s: dropped %d vehicle(s) with broken tracks (%s)", tag,
                        period_name, c, n.replace("_", " "))
    meta = ScenarioMeta(
        dataset="ngsim", synthetic=synthetic, sources=(source_entry(path, fmt),),
        synthetic_generator=json.loads(marker.read_text()) if synthetic else {},
        vehicles_read=sm.vehicles_read, vehicles_dropped=sm.dropped_total + drift["vehicles"],
        vehicles_dropped_by_reason=dropped,
        extra={
            "location": US101_LOCATION,
            "period": period_name,
            "data_origin": ("SYNTHETIC recording in NGSIM US-101 format (not real data)" if synthetic
                            else "NGSIM US-101 recording"),
            "rows_dropped_off_every_lane": drift["rows"],
            "smoothing": {**asdict(params), "method": "Savitzky-Golay on front-centre positions",
                          **sm.noise},
            "us101_layout": layout.to_meta(),
            "us101_layout_source": layout_source,
            "us101_lane_centres_by_lane_id": lane_means,
        })
    files = write_scenario(tracks, us101.network_spec(layout), Path(out), meta, STEP_LENGTH_S,
                           validate=validate, routes=vehicle_routes(tracks), source_file=path,
                           lane_tolerance_m=LANE_CENTRE_TOLERANCE_M if lane_tolerance_m is None
                           else lane_tolerance_m, lane_check_message=lane_check_message,
                           inputs=(Path(source), path))
    log.info("%sUS-101 %s -> %s: %d vehicles kept, %d dropped", tag, period_name, files.root,
             tracks["vehicle_id"].nunique(), sm.dropped_total + drift["vehicles"])
    return files
