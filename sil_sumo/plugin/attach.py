"""Attach SIL to one vehicle of a running study: wait for it to depart, drive it with
``SILController`` until it is gone or a time limit, and measure the run (``AttachResult``).

Collisions of record: every entry of SUMO's collision list (``simulation.getCollisions``) that
involves the vehicle, plus our own oriented-box overlap check (``sil_sumo.sim.collision``) of
its body with the neighbours it perceives closer than ``OVERLAP_CHECK_GAP_M`` — SUMO without the
sublane model checks collisions per lane only and misses side overlaps.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from sil_sumo.core.errors import SilSumoError
from sil_sumo.plugin.controller import DRIVING, ControlStep, SILController
from sil_sumo.plugin.insertion import PHANTOM_PREFIX
from sil_sumo.sim.collision import Box, overlaps
from sil_sumo.sim.session import sumo_errors

__all__ = ["AttachResult", "wait_for_departure", "drive", "OVERLAP_CHECK_GAP_M"]

#: Neighbours whose perceived bumper gap is below this are checked for a body overlap, m.
OVERLAP_CHECK_GAP_M = 1.0


@dataclass
class AttachResult:
    """Metrics of one SIL-driven vehicle (units in the names), as written to metrics.json."""

    vehicle_id: str
    #: 'arrived', 'collided', 'teleported', 'left', 'until', or 'simulation_end' (the study's
    #: --end or nothing left to simulate).
    end_reason: str = ""
    depart_time_s: float = math.nan
    end_time_s: float = math.nan
    time_s: float = 0.0
    distance_m: float = 0.0
    mean_speed_mps: float = 0.0
    steps: int = 0
    lane_changes: int = 0
    route_lane_requests: int = 0  #: lane changes begun because the route needed them
    aborted_lane_changes: int = 0
    expired_lane_requests: int = 0
    #: Steps SIL braked beyond the vType's decel, each an emergency its explanation names.
    emergencies: int = 0
    min_gap_m: float = math.inf   #: smallest bumper gap to the front vehicle
    min_ttc_s: float = math.inf
    collisions: list[dict[str, Any]] = field(default_factory=list)   #: SUMO's list, this vehicle
    overlaps: list[dict[str, Any]] = field(default_factory=list)     #: our own box check

    @property
    def collided(self) -> bool:
        return bool(self.collisions or self.overlaps)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["collided"] = self.collided
        for k, val in d.items():
            if isinstance(val, float) and not math.isfinite(val):
                d[k] = None
        return d


def _step(conn: Any, vehicle_id: str) -> None:
    """One simulation step; SUMO's own refusal (e.g. a vehicle whose class may use no lane of
    its departure edge, such as a pedestrian-only one) becomes a one-line ``SilSumoError``."""
    try:
        conn.simulationStep()
    except sumo_errors(conn) as exc:
        raise SilSumoError(f"SUMO stopped the study while running vehicle {vehicle_id!r}: "
                           f"{str(exc).strip()}") from None


def wait_for_departure(conn: Any, vehicle_id: str, until_s: float | None) -> float:
    """Step the simulation until ``vehicle_id`` departs; its departure time, s.

    Raises ``SilSumoError`` naming the vehicle when it has not departed by ``until_s`` or the
    simulation has nothing more to run.
    """
    sim = conn.simulation
    if vehicle_id in conn.vehicle.getIDList():
        return float(sim.getTime())
    end = _end_time(conn)
    while True:
        t = float(sim.getTime())
        if until_s is not None and t >= until_s:
            raise SilSumoError(f"vehicle {vehicle_id!r} did not depart by t={until_s:g} s")
        if t >= end:
            raise SilSumoError(f"vehicle {vehicle_id!r} did not depart by the study's end "
                               f"(t={end:g} s)")
        if sim.getMinExpectedNumber() <= 0:
            raise SilSumoError(f"vehicle {vehicle_id!r} never departs: the simulation ended at "
                               f"t={t:g} s without it (unknown id?)")
        _step(conn, vehicle_id)
        if vehicle_id in sim.getDepartedIDList():
            return float(sim.getTime())


def _end_time(conn: Any) -> float:
    """The study's --end, s (inf when it has none): libsumo and traci step on past it."""
    try:
        end = float(conn.simulation.getEndTime())
    except Exception:  # noqa: BLE001 - older SUMO without getEndTime
        return math.inf
    return end if end >= 0 else math.inf


def _sumo_collisions(conn: Any, vid: str) -> list[dict[str, Any]]:
    out = []
    for c in conn.simulation.getCollisions():
        if vid in (c.collider, c.victim):
            out.append({"time_s": float(conn.simulation.getTime()), "collider": c.collider,
                        "victim": c.victim, "type": c.type, "lane": c.lane, "pos_m": float(c.pos),
                        "collider_speed_mps": float(c.colliderSpeed), "victim_speed_mps": float(c.victimSpeed)})
    return out


def _box(conn: Any, vid: str) -> Box:
    v = conn.vehicle
    x, y = v.getPosition(vid)
    return Box.from_front([x], [y], [v.getAngle(vid)], [v.getLength(vid)], [v.getWidth(vid)])


def _overlaps(conn: Any, vid: str, step: ControlStep) -> list[dict[str, Any]]:
    p = step.perception
    if p is None or not p.ids:
        return []
    gaps = [(i, g) for i, g, present in zip(p.index.tolist(), p.gap_m.tolist(), p.present.tolist())
            if present and g < OVERLAP_CHECK_GAP_M]
    if not gaps:
        return []
    # Only vehicles SUMO knows (not the insertion watch's virtual ones, ``PHANTOM_PREFIX``).
    ids = sorted({p.ids[i] for i, _ in gaps if p.ids[i] and not p.ids[i].startswith(PHANTOM_PREFIX)})
    if not ids:
        return []
    others = [_box(conn, o) for o in ids]
    boxes = Box(np.concatenate([b.x_m for b in others]), np.concatenate([b.y_m for b in others]),
                np.concatenate([b.heading_deg for b in others]), np.concatenate([b.length_m for b in others]),
                np.concatenate([b.width_m for b in others]))
    hit = overlaps(_box(conn, vid), boxes)
    return [{"time_s": step.time_s, "with": o, "lane": step.edge_id + f"_{step.lane_index}"}
            for o, h in zip(ids, hit.tolist()) if h]


def drive(conn: Any, vehicle_id: str, until_s: float | None = None, rules: Any = None,
          params: Any = None, on_step: Callable[[ControlStep], None] | None = None) -> AttachResult:
    """Wait for ``vehicle_id`` to depart, then let SIL drive it until it is gone, ``until_s``
    (simulation time, s) or the end of the simulation; ``on_step`` sees every ``ControlStep``."""
    res = AttachResult(vehicle_id)
    res.depart_time_s = wait_for_departure(conn, vehicle_id, until_s)
    ctl = SILController(conn, vehicle_id, rules=rules, params=params)
    odometer = float(conn.vehicle.getDistance(vehicle_id))
    start_odometer = odometer
    sim = conn.simulation
    end = _end_time(conn)
    step = ctl.step()                # act in the departure step already
    while True:
        if on_step is not None:
            on_step(step)
        if step.status != DRIVING:
            res.end_reason = step.status
            break
        res.steps += 1
        odometer = float(conn.vehicle.getDistance(vehicle_id))
        p = step.perception
        if p is not None and p.present[0]:
            gap = float(p.gap_m[0])
            res.min_gap_m = min(res.min_gap_m, gap)
            closing = -float(p.rel_speed_mps[0])
            if closing > 1e-6 and gap > 0:
                res.min_ttc_s = min(res.min_ttc_s, gap / closing)
        res.overlaps.extend(_overlaps(conn, vehicle_id, step))
        t = float(sim.getTime())
        if until_s is not None and t >= until_s - 1e-9:
            res.end_reason = "until"
            break
        if sim.getMinExpectedNumber() <= 0 or t >= end - 1e-9:
            res.end_reason = "simulation_end"
            break
        _step(conn, vehicle_id)
        res.collisions.extend(_sumo_collisions(conn, vehicle_id))
        step = ctl.step()
    res.end_time_s = float(sim.getTime())
    res.time_s = res.end_time_s - res.depart_time_s
    # Odometer at the last step the vehicle was seen (the step it vanished in is not counted).
    res.distance_m = odometer - start_odometer
    res.mean_speed_mps = res.distance_m / res.time_s if res.time_s > 0 else 0.0
    res.lane_changes = ctl.lane_changes
    res.route_lane_requests = ctl.route_changes
    res.aborted_lane_changes = ctl.aborts
    res.expired_lane_requests = ctl.expired
    res.emergencies = ctl.emergencies
    ctl.release()
    return res
