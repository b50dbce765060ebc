"""Replay demand: vehicle types and the ``.rou.xml`` with every recorded vehicle.

Timing (measured with SUMO 1.28): a vehicle with ``depart=t`` is inserted during the step that
starts at ``t`` and is first seen after it, at simulation time ``t + step``. A track's first frame
``f0`` is at ``time_s = f0 * step``, so the vehicle departs one step earlier, ``depart =
(f0 - 1) * step``, at the recorded front position, lane and speed of ``f0``: after ``f0`` steps it
is exactly where the recording has it, with or without the replay engine.

Reactive mode (SUMO's own IDM + LC2013 drive the vehicles): each vehicle gets
``speedFactor = mean recorded speed / edge speed limit`` so its desired speed is its own recorded
mean speed (raised to its departure speed where that is higher: SUMO rejects a departSpeed above
speedFactor x lane speed), and the vTypes have a high ``maxSpeed`` so no recorded speed is clipped
(a ``departSpeed`` above ``maxSpeed`` is fatal in SUMO).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd
from lxml import etree

from converters.netbuild import signed_lateral_offsets

#: vClass per track-table class.
SUMO_VCLASS: dict[str, str] = {"car": "passenger", "truck": "truck", "motorcycle": "motorcycle"}


@dataclass(frozen=True)
class DriverModel:
    """IDM + LC2013 parameters of one class (ours: typical highway values from the SUMO docs)."""

    accel_mps2: float
    decel_mps2: float
    emergency_decel_mps2: float
    tau_s: float
    min_gap_m: float
    lc_speed_gain: float = 1.0
    lc_keep_right: float = 1.0


#: Per class; trucks accelerate and brake less and keep longer headways.
DRIVER_MODELS: dict[str, DriverModel] = {
    "car": DriverModel(accel_mps2=2.0, decel_mps2=4.5, emergency_decel_mps2=9.0, tau_s=1.0, min_gap_m=2.0),
    "truck": DriverModel(accel_mps2=1.0, decel_mps2=3.5, emergency_decel_mps2=7.0, tau_s=1.5, min_gap_m=2.5,
                         lc_speed_gain=0.5),
    "motorcycle": DriverModel(accel_mps2=3.0, decel_mps2=6.0, emergency_decel_mps2=10.0, tau_s=1.0, min_gap_m=1.5),
}

#: vType maxSpeed: far above any recorded speed so departSpeed is never clipped, m/s.
REPLAY_MAX_SPEED_MPS: float = 70.0


def vtype_id(vclass: str, length_m: float, width_m: float) -> str:
    """The vType of one class and size at 1 cm resolution (the size must match for exact replay)."""
    return f"{vclass}_{length_m:.2f}x{width_m:.2f}"


def route_id(edges: tuple[str, ...]) -> str:
    return "route_" + "__".join(edges)


def _fmt(v: float, nd: int = 3) -> str:
    return f"{float(v):.{nd}f}"


def departures(tracks: pd.DataFrame, step_length_s: float, speed_limits_mps: Mapping[str, float],
               depart_pos_m: Mapping[str, float],
               routes: Mapping[str, tuple[str, ...]] | None = None) -> pd.DataFrame:
    """One row per vehicle (sorted by depart): type, route edges, depart, departLane, departPos,
    departSpeed, speedFactor. ``depart_pos_m`` maps vehicle id -> front position along its first
    edge at its first frame (computed by the caller from the network)."""
    t = tracks
    g = t.groupby("vehicle_id", sort=False)
    first = g.head(1).set_index("vehicle_id")
    mean_speed = g["speed_mps"].mean()
    rows = []
    for vid, r in first.iterrows():
        edges = tuple(routes[vid]) if routes and vid in routes else (str(r["edge_id"]),)
        limit = float(speed_limits_mps[edges[0]])
        rows.append({
            "vehicle_id": vid,
            "type": vtype_id(str(r["vclass"]), float(r["length_m"]), float(r["width_m"])),
            "vclass": str(r["vclass"]), "length_m": float(r["length_m"]), "width_m": float(r["width_m"]),
            "edges": edges,
            "depart_s": max(0.0, (int(r["frame"]) - 1) * step_length_s),
            "first_frame": int(r["frame"]),
            "depart_lane": int(r["lane_index"]),
            "depart_pos_m": float(depart_pos_m[vid]),
            "depart_speed_mps": float(r["speed_mps"]),
            # at least the departure speed / limit (+ rounding margin): SUMO rejects a departSpeed
            # above speedFactor * lane speed (congested NGSIM tracks start faster than their mean)
            "speed_factor": max(0.05, float(mean_speed[vid]) / limit,
                                float(r["speed_mps"]) / limit + 1e-3),
        })
    out = pd.DataFrame(rows)
    return out.sort_values(["depart_s", "vehicle_id"], kind="stable").reset_index(drop=True)


def write_routes(path: Path, deps: pd.DataFrame, comment: str = "") -> Path:
    """Write the vTypes, shared routes and one ``<vehicle>`` per row of :func:`departures`."""
    root = etree.Element("routes")
    if comment:
        root.append(etree.Comment(f" {comment} "))
    types = deps.drop_duplicates("type").sort_values("type")
    for _, r in types.iterrows():
        m = DRIVER_MODELS.get(r["vclass"], DRIVER_MODELS["car"])
        etree.SubElement(root, "vType", id=r["type"], vClass=SUMO_VCLASS.get(r["vclass"], "passenger"),
                         length=_fmt(r["length_m"], 2), width=_fmt(r["width_m"], 2),
                         maxSpeed=_fmt(REPLAY_MAX_SPEED_MPS, 1), speedDev="0",
                         accel=_fmt(m.accel_mps2, 2), decel=_fmt(m.decel_mps2, 2),
                         emergencyDecel=_fmt(m.emergency_decel_mps2, 2), tau=_fmt(m.tau_s, 2),
                         minGap=_fmt(m.min_gap_m, 2), carFollowModel="IDM", laneChangeModel="LC2013",
                         lcSpeedGain=_fmt(m.lc_speed_gain, 2), lcKeepRight=_fmt(m.lc_keep_right, 2))
    for edges in sorted(set(deps["edges"])):
        etree.SubElement(root, "route", id=route_id(edges), edges=" ".join(edges))
    for r in deps.itertuples(index=False):
        etree.SubElement(root, "vehicle", id=r.vehicle_id, type=r.type, route=route_id(r.edges),
                         depart=_fmt(r.depart_s, 2), departLane=str(r.depart_lane),
                         departPos=_fmt(r.depart_pos_m), departSpeed=_fmt(r.depart_speed_mps),
                         speedFactor=_fmt(r.speed_factor, 4), insertionChecks="none")
    etree.ElementTree(root).write(str(path), pretty_print=True, xml_declaration=True, encoding="UTF-8")
    return path


def front_positions_along(tracks: pd.DataFrame, lane_shapes: Mapping[str, list[np.ndarray]]) -> dict[str, float]:
    """Vehicle id -> front-bumper position (m) along its first-frame lane, clipped onto the lane."""
    first = tracks.groupby("vehicle_id", sort=False).head(1)
    out: dict[str, float] = {}
    for (edge, lane), grp in first.groupby(["edge_id", "lane_index"], sort=False):
        shape = lane_shapes[edge][int(lane)]
        _, along = signed_lateral_offsets(shape, grp[["front_x_m", "front_y_m"]].to_numpy())
        length = float(np.hypot(*np.diff(shape, axis=0).T).sum())
        along = np.clip(along, 0.1, length - 0.1)
        out.update(zip(grp["vehicle_id"].tolist(), along.tolist()))
    return out
