"""Small hand-made HighD recordings in the real file format (helpers for the converter, replay and fault tests).

Vehicles drive at constant speed with a small sinusoidal lateral wander, so coordinate
transforms, lane indices and exact lateral replay can be checked against closed-form values.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from converters.highd import RECORDING_META_COLUMNS, TRACKS_COLUMNS, TRACKS_META_COLUMNS

UPPER = (8.0, 11.9, 15.8, 19.7)
LOWER = (23.0, 26.9, 30.8, 34.7)
#: laneId -> lane centre y (HighD, y down).
LANE_Y = {2: 9.95, 3: 13.85, 4: 17.75, 6: 24.95, 7: 28.85, 8: 32.75}


def vehicles(n: int = 6) -> list[dict]:
    """Vehicle i: direction 1 if odd, lanes cycling, every 4th a truck; start frame 1 + 3 i."""
    out = []
    for i in range(1, n + 1):
        direction = 1 if i % 2 else 2
        lane = (2, 3, 4)[i % 3] if direction == 1 else (6, 7, 8)[i % 3]
        length, width = (4.5, 1.9) if i % 4 else (12.0, 2.5)
        out.append({"id": i, "direction": direction, "lane": lane, "length": length, "width": width,
                    "speed": 25.0 + i, "f0": 1 + 3 * i, "cls": "Car" if i % 4 else "Truck"})
    return out


def write_small(folder: Path, recording: int = 25, n: int = 6, frames: int = 100,
                wander_m: float = 0.2, speed_limit: float = -1.0) -> dict[str, Path]:
    """Write ``NN_tracks.csv``, ``NN_tracksMeta.csv``, ``NN_recordingMeta.csv``; return the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows, meta = [], []
    for veh in vehicles(n):
        L, W, v = veh["length"], veh["width"], veh["speed"]
        sign = 1.0 if veh["direction"] == 2 else -1.0
        t = np.arange(frames) / 25.0
        cx = (10.0 + v * t) if sign > 0 else (400.0 - v * t)
        cy = LANE_Y[veh["lane"]] + wander_m * np.sin(t)
        for k in range(frames):
            rows.append({
                "frame": veh["f0"] + k, "id": veh["id"], "x": round(cx[k] - L / 2, 4),
                "y": round(cy[k] - W / 2, 4), "width": L, "height": W, "xVelocity": sign * v,
                "yVelocity": round(wander_m * np.cos(t[k]), 4), "xAcceleration": 0.0,
                "yAcceleration": round(-wander_m * np.sin(t[k]), 4), "frontSightDistance": 100.0,
                "backSightDistance": 100.0, "dhw": 0.0, "thw": 0.0, "ttc": 0.0, "precedingXVelocity": 0.0,
                "precedingId": 0, "followingId": 0, "leftPrecedingId": 0, "leftAlongsideId": 0,
                "leftFollowingId": 0, "rightPrecedingId": 0, "rightAlongsideId": 0, "rightFollowingId": 0,
                "laneId": veh["lane"]})
        meta.append({"id": veh["id"], "width": L, "height": W, "initialFrame": veh["f0"],
                     "finalFrame": veh["f0"] + frames - 1, "numFrames": frames, "class": veh["cls"],
                     "drivingDirection": veh["direction"], "traveledDistance": v * (frames - 1) / 25.0,
                     "minXVelocity": v, "maxXVelocity": v, "meanXVelocity": v, "minDHW": -1, "minTHW": -1,
                     "minTTC": -1, "numLaneChanges": 0})
    nn = f"{recording:02d}"
    paths = {"tracks": folder / f"{nn}_tracks.csv", "tracksMeta": folder / f"{nn}_tracksMeta.csv",
             "recordingMeta": folder / f"{nn}_recordingMeta.csv"}
    pd.DataFrame(rows)[list(TRACKS_COLUMNS)].to_csv(paths["tracks"], index=False)
    pd.DataFrame(meta)[list(TRACKS_META_COLUMNS)].to_csv(paths["tracksMeta"], index=False)
    pd.DataFrame([{"id": recording, "frameRate": 25, "locationId": 1, "speedLimit": speed_limit,
                   "month": "09.2017", "weekDay": "Tue", "startTime": "08:00",
                   "duration": (max(v["f0"] for v in vehicles(n)) + frames - 1) / 25.0,
                   "totalDrivenDistance": 1.0, "totalDrivenTime": 1.0, "numVehicles": n, "numCars": n,
                   "numTrucks": 0, "upperLaneMarkings": ";".join(map(str, UPPER)),
                   "lowerLaneMarkings": ";".join(map(str, LOWER))}])[list(RECORDING_META_COLUMNS)].to_csv(
        paths["recordingMeta"], index=False)
    return paths
