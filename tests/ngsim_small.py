"""Small hand-made NGSIM US-101 files in the real formats (helpers for the NGSIM converter and fault tests).

Vehicles drive straight at constant speed along their lane, so unit conversion, front -> centre
and smoothing can be checked against closed-form values.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from converters.ngsim import COMBINED_COLUMNS, RAW_COLUMNS

#: Global_Time (ms) of 07:50:00 / 08:05:00 PDT on 2005-06-15.
T0750_MS = 1118847000000
T0805_MS = T0750_MS + 15 * 60 * 1000
#: Lane_ID -> Local_X of the lane centre, ft (12 ft lanes, lane 1 centre 6 ft from the left).
LANE_X_FT = {k: 6.0 + 12.0 * (k - 1) for k in range(1, 7)}


def vehicle_rows(vid: int, lane: int, frames: int, f0: int = 1, speed_ftps: float = 30.0,
                 y0_ft: float = 100.0, length_ft: float = 15.0, width_ft: float = 6.0,
                 v_class: int = 2, t0_ms: int = T0750_MS, noise_ft: float = 0.0,
                 seed: int = 0) -> list[dict]:
    """One straight track: Local_Y = y0 + speed * t, Local_X = lane centre (+ optional noise)."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(frames):
        t = k / 10.0
        rows.append({
            "Vehicle_ID": vid, "Frame_ID": f0 + k, "Total_Frames": frames,
            "Global_Time": t0_ms + (f0 + k) * 100,
            "Local_X": LANE_X_FT[lane] + (rng.normal(0, noise_ft) if noise_ft else 0.0),
            "Local_Y": y0_ft + speed_ftps * t + (rng.normal(0, noise_ft) if noise_ft else 0.0),
            "Global_X": 6451000.0 + k, "Global_Y": 1873000.0 - k, "v_Length": length_ft,
            "v_Width": width_ft, "v_Class": v_class, "v_Vel": speed_ftps, "v_Acc": 0.0,
            "Lane_ID": lane, "Preceding": 0, "Following": 0, "Space_Headway": 0.0,
            "Time_Headway": 0.0})
    return rows


def small_rows() -> list[dict]:
    """Four vehicles on lanes 1, 3, 5 and 2 (one truck), 30 frames each."""
    return (vehicle_rows(1, 1, 30) + vehicle_rows(2, 3, 30, f0=3, speed_ftps=40.0)
            + vehicle_rows(3, 5, 30, f0=5, length_ft=40.0, width_ft=8.5, v_class=3)
            + vehicle_rows(4, 2, 30, f0=2, y0_ft=300.0))


def write_raw(path: Path, rows: list[dict]) -> Path:
    """The raw 18-column whitespace text format (no header)."""
    df = pd.DataFrame(rows)[list(RAW_COLUMNS)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join("   ".join(str(v) for v in r) for r in df.itertuples(index=False)) + "\n")
    return path


def write_combined(path: Path, rows: list[dict], location: str = "us-101",
                   rename: dict[str, str] | None = None, extra_other_location: bool = True) -> Path:
    """The 25-column combined CSV (``rename`` maps canonical -> file spelling)."""
    df = pd.DataFrame(rows)
    for c in ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction", "Movement"):
        df[c] = ""
    df["Location"] = location
    df = df[list(COMBINED_COLUMNS)]
    if extra_other_location:
        other = df.head(3).copy()
        other["Location"] = "i-80"
        other["Lane_ID"] = 11  # not a US-101 lane: must be filtered out, not rejected
        df = pd.concat([other, df], ignore_index=True)
    if rename:
        df = df.rename(columns=rename)
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, index=False)
    return path
