"""Traffic statistics of a converted scenario, computed from its normalised track table.

The figures are those the highD and NGSIM papers publish, so a recording (real or synthetic) can
be read against them: flow per direction, per-lane speed, the share of slow vehicle-frames,
lane changes per vehicle, truck share, time headways at a cross-section and vehicles per frame.
Input is the table of ``sil_sumo.core.schema.TRACK_COLUMNS`` (SI units, SUMO frame); only numpy
and pandas are needed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from sil_sumo.core.params import KMH


@dataclass(frozen=True)
class StatsParams:
    """Thresholds of the statistics (units in the names)."""

    #: A vehicle-frame below this speed counts as slow (congested), km/h.
    slow_speed_kmh: float = 60.0
    #: Headways below this count as short (the usual "tailgating" bound), s.
    short_headway_s: float = 1.0
    #: Where flow and headways are measured: this fraction of the recorded x range, in the driving
    #: direction (0.5 = the middle of the observed road).
    section_fraction: float = 0.5


def _pct(v: np.ndarray, q: float) -> float | None:
    return round(float(np.percentile(v, q)), 3) if len(v) else None


def _mean(v: np.ndarray) -> float | None:
    return round(float(np.mean(v)), 3) if len(v) else None


#: The track-table columns the statistics read.
COLUMNS: tuple[str, ...] = ("vehicle_id", "frame", "time_s", "x_m", "speed_mps", "vclass", "direction",
                            "lane_index", "dataset_lane")

Columns = Mapping[str, np.ndarray]


def columns_of(tracks: Any) -> dict[str, np.ndarray]:
    """The ``COLUMNS`` of a track table (a DataFrame, a pyarrow Table or a mapping of arrays) as
    numpy arrays, sorted by vehicle then frame (stable)."""
    if hasattr(tracks, "column_names"):   # pyarrow Table: no pandas needed
        cols = {c: _arrow_to_numpy(tracks.column(c)) for c in COLUMNS}
    else:
        cols = {c: np.asarray(tracks[c]) for c in COLUMNS}
    order = np.lexsort((cols["frame"], cols["vehicle_id"].astype(str)))
    return {c: v[order] for c, v in cols.items()}


#: pyarrow types read through DLPack (zero copy) when the column has no nulls.
_DLPACK_TYPES = frozenset({"int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64", "float", "double"})


def _arrow_to_numpy(column: Any) -> np.ndarray:
    """A pyarrow column as numpy, the values ``to_numpy(zero_copy_only=False)`` gives, without
    pandas: pyarrow's ``to_numpy`` goes through its pandas conversion, which imports pandas (0.2-0.4 s
    the ``stats`` command would pay). Strings (ids, classes, directions) decode through their dictionary."""
    arr = column.combine_chunks()
    kind = str(arr.type)
    if arr.null_count == 0 and kind in _DLPACK_TYPES:
        return np.from_dlpack(arr)
    if arr.null_count == 0 and kind in ("string", "large_string"):
        codes = arr.dictionary_encode()
        return np.array(codes.dictionary.to_pylist(), dtype=object)[np.from_dlpack(codes.indices)]
    return arr.to_numpy(zero_copy_only=False)


def _groups(key: np.ndarray) -> list[tuple[Any, np.ndarray]]:
    """(value, row indices) per distinct value of ``key``, values sorted."""
    values, inverse = np.unique(key, return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    bounds = np.cumsum(np.bincount(inverse, minlength=len(values)))[:-1]
    return list(zip(values.tolist(), np.split(order, bounds)))


def section_crossings(t: Columns, x_section_m: float) -> dict[str, np.ndarray]:
    """Vehicles crossing ``x = x_section_m`` in their driving direction (``t`` as ``columns_of``
    gives it): per crossing the vehicle_id, direction, dataset_lane (of the row after the
    crossing) and time_s (linearly interpolated between the two frames around the crossing)."""
    sgn = np.where(t["direction"] == "l2r", 1.0, -1.0)
    s = t["x_m"].astype(float) * sgn
    s0 = x_section_m * sgn
    vid = t["vehicle_id"]
    same = np.r_[False, vid[1:] == vid[:-1]]
    prev_s = np.r_[np.nan, s[:-1]]
    hit = same & (prev_s < s0) & (s >= s0)
    idx = np.flatnonzero(hit)
    time = t["time_s"].astype(float)
    ds = s[idx] - prev_s[idx]
    frac = np.where(ds > 0, (s0[idx] - prev_s[idx]) / np.where(ds > 0, ds, 1.0), 1.0)
    tc = time[idx - 1] + frac * (time[idx] - time[idx - 1])
    return {"vehicle_id": vid[idx], "direction": t["direction"][idx],
            "dataset_lane": t["dataset_lane"][idx], "time_s": tc}


def _mode(values: np.ndarray) -> int:
    """The most frequent value (the smallest of ties)."""
    vals, counts = np.unique(values, return_counts=True)
    return int(vals[np.argmax(counts)])


def compute(tracks: Any, step_length_s: float, params: StatsParams | None = None) -> dict[str, Any]:
    """All statistics of one track table (``step_length_s``: the recording's frame period, s).

    ``tracks``: a DataFrame, a pyarrow Table or a mapping of column arrays (``COLUMNS``)."""
    p = params or StatsParams()
    t = columns_of(tracks)
    if len(t["frame"]) == 0:
        raise ValueError("empty track table")
    frame = t["frame"].astype(np.int64)
    n_frames = int(frame.max() - frame.min()) + 1
    duration_s = n_frames * step_length_s
    speed_kmh = t["speed_mps"].astype(float) / KMH
    vid = t["vehicle_id"]
    first = np.r_[True, vid[1:] != vid[:-1]]
    n_veh = int(first.sum())
    # lane changes: changes of the dataset's lane id along each track
    lane = t["dataset_lane"]
    changes = ~first & np.r_[False, lane[1:] != lane[:-1]]
    per_frame = np.bincount(frame - frame.min())
    truck = t["vclass"] == "truck"
    out: dict[str, Any] = {
        "duration_s": round(duration_s, 3),
        "vehicles": n_veh,
        "vehicle_frames": int(len(frame)),
        "truck_share": round(float(truck[first].mean()), 4),
        "lane_changes": int(changes.sum()),
        "lane_changes_per_vehicle": round(float(changes.sum()) / n_veh, 4),
        "speed_mean_kmh": _mean(speed_kmh),
        "slow_share": round(float((speed_kmh < p.slow_speed_kmh).mean()), 4),
        "slow_speed_kmh": p.slow_speed_kmh,
        # frames without any vehicle count as 0 (they are in the duration)
        "vehicles_per_frame": {"mean": round(float(per_frame.sum()) / n_frames, 3),
                               "max": int(per_frame.max())},
        "directions": {},
    }
    for d, rows in _groups(t["direction"]):
        sub = {c: v[rows] for c, v in t.items()}
        x = sub["x_m"].astype(float)
        lo, hi = float(x.min()), float(x.max())
        x_sec = lo + p.section_fraction * (hi - lo) if d == "l2r" else hi - p.section_fraction * (hi - lo)
        cr = section_crossings(sub, x_sec)
        heads = [np.diff(np.sort(cr["time_s"][r])) for _, r in _groups(cr["dataset_lane"])]
        h = np.concatenate(heads) if heads else np.zeros(0)
        lanes = {}
        for ln, r in _groups(sub["dataset_lane"]):
            v = sub["speed_mps"][r].astype(float) / KMH
            lanes[str(int(ln))] = {
                "lane_index": _mode(sub["lane_index"][r]),
                "vehicle_frames": int(len(r)),
                "speed_mean_kmh": _mean(v), "speed_p5_kmh": _pct(v, 5), "speed_p95_kmh": _pct(v, 95),
                "truck_share_of_frames": round(float((sub["vclass"][r] == "truck").mean()), 4)}
        sv = sub["speed_mps"].astype(float) / KMH
        out["directions"][str(d)] = {
            "vehicles": int(len(np.unique(sub["vehicle_id"]))),
            "section_x_m": round(x_sec, 2),
            "crossings": int(len(cr["time_s"])),
            "flow_vph": round(len(cr["time_s"]) / duration_s * 3600.0, 1),
            "speed_mean_kmh": _mean(sv),
            "slow_share": round(float((sv < p.slow_speed_kmh).mean()), 4),
            "headway_s": {"n": int(len(h)), "mean": _mean(h), "p5": _pct(h, 5), "p50": _pct(h, 50), "p95": _pct(h, 95),
                          "share_below": round(float((h < p.short_headway_s).mean()), 4) if len(h) else None,
                          "short_headway_s": p.short_headway_s},
            "lanes": lanes,
        }
    return out


def format_stats(stats: dict[str, Any], title: str = "") -> str:
    """A human-readable table of ``compute``'s result."""
    s = stats
    lines = [title] if title else []
    lines += [
        f"duration {s['duration_s']:.1f} s, {s['vehicles']} vehicles, {s['vehicle_frames']} vehicle-frames",
        f"vehicles per frame: mean {s['vehicles_per_frame']['mean']:.1f}, max {s['vehicles_per_frame']['max']}",
        f"truck share {100 * s['truck_share']:.1f} %, lane changes {s['lane_changes']} "
        f"({s['lane_changes_per_vehicle']:.3f} per vehicle)",
        f"mean speed {s['speed_mean_kmh']:.1f} km/h, vehicle-frames under {s['slow_speed_kmh']:.0f} km/h: "
        f"{100 * s['slow_share']:.1f} %",
    ]
    for d, ds in s["directions"].items():
        h = ds["headway_s"]
        hs = (f"time headway at x = {ds['section_x_m']:.0f} m (same lane, s): mean {h['mean']:.2f}, p5 {h['p5']:.2f}, "
              f"p50 {h['p50']:.2f}, p95 {h['p95']:.2f}, < {h['short_headway_s']:.0f} s: "
              f"{100 * h['share_below']:.1f} % (n = {h['n']})") if h["n"] else "time headway: no pairs"
        lines += ["", f"{d}: flow {ds['flow_vph']:.0f} veh/h ({ds['crossings']} vehicles crossing "
                      f"x = {ds['section_x_m']:.0f} m), mean speed {ds['speed_mean_kmh']:.1f} km/h, "
                      f"under {s['slow_speed_kmh']:.0f} km/h {100 * ds['slow_share']:.1f} %", f"  {hs}",
                  f"  {'lane':>5} {'index':>5} {'frames':>8} {'mean':>7} {'p5':>7} {'p95':>7} {'trucks':>7}"]
        for ln, L in ds["lanes"].items():
            lines.append(f"  {ln:>5} {L['lane_index']:>5} {L['vehicle_frames']:>8} {L['speed_mean_kmh']:>7.1f} "
                         f"{L['speed_p5_kmh']:>7.1f} {L['speed_p95_kmh']:>7.1f} "
                         f"{100 * L['truck_share_of_frames']:>6.1f}%")
    lines.append("(speeds in km/h; lane = the dataset's lane id, index = SUMO lane index, 0 = rightmost)")
    return "\n".join(lines)
