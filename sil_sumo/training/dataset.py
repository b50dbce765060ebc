"""State–action pairs of every recorded vehicle, per frame (the neural baselines' training data).

Each recorded vehicle in each frame is treated as the AV: its surrounding vehicles (same
carriageway, same frame) go through the simulation's own ``perceive`` and
``Perception.features`` (one implementation for training and driving), and its lanes come from
its lateral position with ``sil_sumo.sim.road`` (as the simulation decides the AV's lane).

Action label (paper §5.1: "comparing the initial and final lane indices"): with H =
``horizon_s`` (default 1 s = 25 HighD frames), the action at frame t is LLC when the vehicle's
lane at t+H is left of its lane at t (SUMO lane index grows leftwards), RLC when it is right of
it, else LK. Frames with no row at t+H (the vehicle leaves the recording) or off every lane
are dropped. The stored table is keyed by the sha256 of ``tracks.parquet`` and the parameters.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from converters.scenario_files import read_step_length, read_tracks
from sil_sumo.core.decision import LANE_ACTIONS, LK, LLC, RLC
from sil_sumo.core.params import PerceptionParams
from sil_sumo.core.paths import models_root
from sil_sumo.core.perception import FEATURE_NAMES, FEATURE_NAMES_WITH_SPEEDS, Ego, FeatureScale, Neighbours, perceive
from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.sim.road import Carriageway, read_carriageways

#: Integer code of each lane action in datasets and model outputs (LANE_ACTIONS order).
ACTION_INDEX: dict[str, int] = {a: i for i, a in enumerate(LANE_ACTIONS)}
DATASET_VERSION = 3   # 3: vehicles on a lane line are perceived in both lanes
#: Neighbours considered per frame: within this longitudinal distance, m (> radar range + lengths).
NEIGHBOUR_REACH_M = 150.0


@dataclass(frozen=True)
class ExtractionParams:
    """How the pairs are labelled and which vehicles are used."""

    #: H: the lane at t + H is compared with the lane at t to label the action at t, s.
    horizon_s: float = 1.0
    #: Driving directions whose vehicles are used (the paper trains on L2R only).
    directions: tuple[str, ...] = ("l2r",)
    #: Use every k-th frame (1 = every frame).
    frame_stride: int = 1


def file_sha256(path: Path) -> str:
    """sha256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def road_lanes(road: Carriageway, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lane index (-1 off every lane) and lane count at each (x, y) centre, as the simulation does."""
    lanes = np.full(len(x), -1, dtype=np.int64)
    n_lanes = np.zeros(len(x), dtype=np.int64)
    segs = road.segments
    # Segment of each point: the one containing x, else the nearest end (Carriageway.segment_at).
    s = x * road.sign
    which = np.zeros(len(x), dtype=np.int64)
    for k, seg in enumerate(segs):
        which[s >= seg.x_start_m * road.sign] = k
    for k, seg in enumerate(segs):
        m = which == k
        if m.any():
            lanes[m] = seg.lanes_of(y[m])
            n_lanes[m] = seg.n_lanes
    return lanes, n_lanes


def label_actions(vehicle: np.ndarray, frame: np.ndarray, lane: np.ndarray,
                  horizon_frames: int) -> np.ndarray:
    """Action code per row (rows sorted by vehicle, frame); -1 where no row exists at t + H.

    LLC (lane at t+H > lane at t), RLC (<), LK (=); rows off every lane at t or t+H get -1."""
    n = len(frame)
    out = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return out
    span = int(frame.max()) - int(frame.min()) + horizon_frames + 1
    key = vehicle.astype(np.int64) * span + (frame - frame.min())
    j = np.searchsorted(key, key + horizon_frames)
    jc = np.minimum(j, n - 1)
    ok = (key[jc] == key + horizon_frames) & (lane >= 0) & (lane[jc] >= 0)
    d = lane[jc] - lane
    code = np.where(d > 0, ACTION_INDEX[LLC], np.where(d < 0, ACTION_INDEX[RLC], ACTION_INDEX[LK]))
    out[ok] = code[ok]
    return out


def extract_pairs(tracks: pd.DataFrame, roads: dict[str, Carriageway], step_length_s: float,
                  params: ExtractionParams = ExtractionParams(),
                  perception: PerceptionParams = PerceptionParams(),
                  scale: FeatureScale = FeatureScale(),
                  progress: Callable[[int], None] | None = None) -> pd.DataFrame:
    """One row per (vehicle, frame): ``FEATURE_NAMES_WITH_SPEEDS`` columns, ``action`` code, keys.

    ``tracks`` is the normalised track table (sil_sumo.core.schema.TRACK_COLUMNS); ``progress`` is
    called with the number of frames done since the last call."""
    horizon = max(1, int(round(params.horizon_s / step_length_s)))
    parts = []
    for direction in params.directions:
        if direction not in roads:
            raise ValueError(f"no carriageway {direction!r} in the network (have {sorted(roads)})")
        road = roads[direction]
        t = tracks[tracks["direction"] == direction]
        if t.empty:
            continue
        vid = t["vehicle_id"].to_numpy(dtype=object)
        codes, uniq = pd.factorize(vid)
        frame = t["frame"].to_numpy(np.int64)
        x = t["x_m"].to_numpy(np.float64)
        y = t["y_m"].to_numpy(np.float64)
        lane, n_lanes = road_lanes(road, x, y)
        # The lanes the body edges reach into (a vehicle on a lane line is perceived in both).
        reach = np.maximum(0.5 * t["width_m"].to_numpy(np.float64) - perception.body_overlap_m, 0.0)
        body_lo = road_lanes(road, x, y - reach)[0]
        body_hi = road_lanes(road, x, y + reach)[0]
        order = np.lexsort((frame, codes))
        action = np.empty(len(t), dtype=np.int64)
        action[order] = label_actions(codes[order], frame[order], lane[order], horizon)
        parts.append(_features_by_frame(
            direction, road.sign, codes, uniq, frame, x, y, lane, body_lo, body_hi, n_lanes, action,
            t["speed_mps"].to_numpy(np.float64), t["length_m"].to_numpy(np.float64),
            t["width_m"].to_numpy(np.float64), params.frame_stride, perception, scale, progress))
    if not parts:
        raise ValueError(f"no recorded vehicle drives in {', '.join(params.directions)}")
    return pd.concat(parts, ignore_index=True)


def _features_by_frame(direction: str, sign: float, codes: np.ndarray, uniq: Any, frame: np.ndarray,
                       x: np.ndarray, y: np.ndarray, lane: np.ndarray, body_lo: np.ndarray,
                       body_hi: np.ndarray, n_lanes: np.ndarray,
                       action: np.ndarray, speed: np.ndarray, length: np.ndarray, width: np.ndarray,
                       stride: int, perception: PerceptionParams, scale: FeatureScale,
                       progress: Callable[[int], None] | None) -> pd.DataFrame:
    """Features of every labelled row: per frame one n x m offset matrix, then ``perceive`` per row.

    The m columns are every vehicle in its centre's lane, then one more column per other lane a
    body reaches into (``body_lo``/``body_hi``: lane of each body edge), as the simulation does."""
    by_frame = np.argsort(frame, kind="stable")
    f_sorted = frame[by_frame]
    bounds = np.flatnonzero(np.diff(f_sorted)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [len(f_sorted)]])
    n_feat = len(FEATURE_NAMES_WITH_SPEEDS)
    feats = np.empty((len(frame), n_feat), dtype=np.float32)
    keep = np.zeros(len(frame), dtype=bool)
    done = 0
    for a, b in zip(starts, ends):
        rows = by_frame[a:b]
        done += 1
        if progress is not None and done % 500 == 0:
            progress(500)
        if stride > 1 and int(f_sorted[a]) % stride:
            continue
        want = action[rows] >= 0
        if want.any():
            fx, fy, fl = x[rows], y[rows], lane[rows]
            flo, fhi = body_lo[rows], body_hi[rows]
            lo_x = np.flatnonzero((flo != fl) & (flo >= 0))
            hi_x = np.flatnonzero((fhi != fl) & (fhi >= 0))
            cols = np.concatenate([np.arange(len(rows)), lo_x, hi_x])
            col_lane = np.concatenate([fl, flo[lo_x], fhi[hi_x]])
            ds_all = (fx[cols][None, :] - fx[:, None]) * sign
            dy_all = (fy[cols][None, :] - fy[:, None]) * sign
            rel_all = np.where(col_lane[None, :] >= 0, col_lane[None, :] - fl[:, None], 99)
            rel_all[cols[None, :] == np.arange(len(rows))[:, None]] = 99  # perceive ignores the vehicle itself
            sp, ln, wd = speed[rows][cols], length[rows][cols], width[rows][cols]
            for i in np.flatnonzero(want):
                r = rows[i]
                near = np.abs(ds_all[i]) <= NEIGHBOUR_REACH_M
                nb = Neighbours(ds_all[i][near], dy_all[i][near], rel_all[i][near], sp[near],
                                ln[near], wd[near])
                ego = Ego(speed_mps=float(sp[i]), length_m=float(ln[i]), width_m=float(wd[i]),
                          left_valid=bool(fl[i] + 1 < n_lanes[r]), right_valid=bool(fl[i] > 0))
                feats[r] = perceive(ego, nb, perception).features(scale, with_speeds=True)
                keep[r] = True
    if progress is not None:
        progress(done % 500)
    idx = np.flatnonzero(keep)
    df = pd.DataFrame(feats[idx], columns=list(FEATURE_NAMES_WITH_SPEEDS))
    df["action"] = action[idx].astype(np.int8)
    df["vehicle_id"] = pd.array(np.asarray(uniq, dtype=object)[codes[idx]], dtype="string")
    df["frame"] = frame[idx]
    df["lane_index"] = lane[idx].astype(np.int16)
    df["direction"] = pd.array([direction] * len(idx), dtype="string")
    return df.sort_values(["frame", "vehicle_id"], kind="stable").reset_index(drop=True)


@dataclass
class PairDataset:
    """Extracted pairs with where they came from."""

    table: pd.DataFrame
    path: Path
    data_hash: str
    source_sha256: str
    params: ExtractionParams

    @property
    def states(self) -> np.ndarray:
        """The DNNIL state (float32, n x 17, ``FEATURE_NAMES``)."""
        return self.table[list(FEATURE_NAMES)].to_numpy(np.float32, copy=True)

    @property
    def actions(self) -> np.ndarray:
        return self.table["action"].to_numpy(np.int64, copy=True)

    def class_balance(self) -> dict[str, int]:
        """Pairs per lane action (LANE_ACTIONS order)."""
        counts = np.bincount(self.actions, minlength=len(LANE_ACTIONS))
        return {a: int(c) for a, c in zip(LANE_ACTIONS, counts)}


def dataset_hash(source_sha256: str, params: ExtractionParams, perception: PerceptionParams,
                 scale: FeatureScale) -> str:
    """Identity of an extracted dataset: source bytes + every parameter that shapes it."""
    key = json.dumps({"v": DATASET_VERSION, "src": source_sha256, "params": asdict(params),
                      "perception": asdict(perception), "scale": asdict(scale)}, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()


def load_or_extract(files: ScenarioFiles, perception: PerceptionParams,
                    params: ExtractionParams = ExtractionParams(), scale: FeatureScale = FeatureScale(),
                    out_dir: Path | None = None, quiet: bool = True) -> PairDataset:
    """The scenario's pairs from ``out_dir`` (default models/data/) if extracted before, else extract.

    Stored as parquet with the source hash and parameters in its metadata (written to a
    temporary file, then renamed)."""
    src = file_sha256(files.tracks)
    h = dataset_hash(src, params, perception, scale)
    out_dir = Path(out_dir) if out_dir is not None else models_root() / "data"
    path = out_dir / f"{files.name}_{'-'.join(params.directions)}_{h[:12]}.parquet"
    if path.is_file():
        return PairDataset(pq.read_table(path).to_pandas(), path, h, src, params)
    step = read_step_length(files.sumocfg)
    cols = ["vehicle_id", "frame", "x_m", "y_m", "speed_mps", "length_m", "width_m", "direction"]
    tracks = read_tracks(files.tracks, columns=cols)
    roads = read_carriageways(files.net)
    bar = None
    if not quiet:
        n_frames = int(tracks["frame"].nunique())
        bar = tqdm(total=n_frames * len(params.directions), unit="frame", desc="extract pairs")
    try:
        table = extract_pairs(tracks, roads, step, params, perception, scale,
                              progress=bar.update if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    out_dir.mkdir(parents=True, exist_ok=True)
    arrow = pa.Table.from_pandas(table, preserve_index=False)
    info = {"data_hash": h, "source": str(files.tracks), "source_sha256": src,
            "params": asdict(params), "step_length_s": step, "version": DATASET_VERSION}
    arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}),
                                           b"sil_sumo": json.dumps(info).encode()})
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(arrow, tmp)
    os.replace(tmp, path)
    return PairDataset(table, path, h, src, params)


__all__ = ["ACTION_INDEX", "ExtractionParams", "PairDataset", "extract_pairs", "label_actions",
           "load_or_extract", "road_lanes", "file_sha256", "dataset_hash"]
