"""Replay of recorded traffic in SUMO: every recorded vehicle exactly at its recorded place.

Frame convention (``sil_sumo.core.schema``): frame ``f`` is the state after ``f`` simulation steps,
at simulation time ``f * step_length_s``. ``ReplayEngine.advance(k)`` is called right before the
``simulationStep()`` that takes the simulation from step ``k`` to ``k + 1``; after that step every
vehicle recorded at frame ``k + 1`` is at its recorded front-bumper position, angle, lane and speed.

Vehicles come from the scenario's ``.rou.xml`` (``depart`` one step before their first frame);
``moveToXY`` on a loaded, not-yet-departed vehicle inserts it at once (measured, SUMO 1.28), and a
vehicle SUMO does not know (e.g. skipped with ``--begin``) is added from its route-file entry.
Replayed vehicles get speedMode 0, laneChangeMode 0 and ``setSpeed`` every step (docs/architecture.md).
``release(id)`` hands a vehicle to SUMO's models (the hybrid mode's handover). Vehicles not in
the recording (the AV, ``av``) are never touched; vehicles someone else removed are skipped.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import pandas as pd
from lxml import etree

# The replay vTypes' maxSpeed caps an entering vehicle's departSpeed (above it is fatal in SUMO).
from converters.demand import REPLAY_MAX_SPEED_MPS
from converters.scenario_files import read_step_length, read_tracks
from sil_sumo.core.schema import ScenarioFiles, ScenarioMeta
from sil_sumo.sim.session import (
    DEFAULT_LANE_CHANGE_MODE,
    DEFAULT_SPEED_MODE,
    KEEP_ROUTE_FREE,
    NO_CHECKS_MODE,
    Session,
    SumoConnection,
    traci_errors,
)

#: Replay-fidelity bounds per dataset: max centre error (m); lane agreement fraction.
REPLAY_BOUNDS_M: dict[str, float] = {"highd": 0.05, "ngsim": 0.10}
LANE_AGREEMENT_MIN = 0.999

#: The track-table columns a schedule needs (read only these from tracks.parquet).
SCHEDULE_COLUMNS: tuple[str, ...] = ("vehicle_id", "frame", "edge_id", "lane_index", "front_x_m",
                                     "front_y_m", "heading_deg", "speed_mps", "x_m", "y_m")


@dataclass
class ReplaySchedule:
    """Per-frame replay arrays built once from a track table (no pandas in the step loop).

    Rows are sorted by (frame, vehicle); ``offsets[f]:offsets[f + 1]`` are the rows of frame f.
    """

    step_length_s: float
    vehicle_ids: list[str]
    first_frame: np.ndarray        #: per vehicle
    last_frame: np.ndarray         #: per vehicle
    offsets: np.ndarray            #: len n_frames + 1
    row_vehicle: np.ndarray        #: vehicle index per row
    row_id: list[str]              #: vehicle id per row (shared string objects)
    row_edge: list[str]            #: edge id per row
    front_x_m: np.ndarray
    front_y_m: np.ndarray
    heading_deg: np.ndarray
    speed_mps: np.ndarray
    lane_index: np.ndarray
    x_m: np.ndarray                #: recorded centre, for the fidelity check
    y_m: np.ndarray
    leave_offsets: np.ndarray      #: vehicles whose last frame is f: leave_order[leave_offsets[f]:...]
    leave_order: np.ndarray
    row_first: np.ndarray          #: True on each vehicle's first row
    routes: dict[str, tuple[str, str, dict[str, str]]] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Frames 0 .. n_frames - 1 exist in the schedule (frame 0 is always empty in SUMO)."""
        return len(self.offsets) - 1

    @property
    def last_step(self) -> int:
        return int(self.last_frame.max()) if len(self.last_frame) else 0

    def rows(self, frame: int) -> slice:
        if frame < 0 or frame >= self.n_frames:
            return slice(0, 0)
        return slice(int(self.offsets[frame]), int(self.offsets[frame + 1]))

    @property
    def index(self) -> dict[str, int]:
        """Vehicle id -> its index in ``vehicle_ids`` (built once)."""
        idx = self.__dict__.get("_index")
        if idx is None:
            idx = self.__dict__["_index"] = {v: i for i, v in enumerate(self.vehicle_ids)}
        return idx

    def ids_at(self, frame: int) -> list[str]:
        """Vehicle ids recorded at ``frame``."""
        return self.row_id[self.rows(frame)]

    @classmethod
    def from_tracks(cls, tracks: pd.DataFrame, step_length_s: float,
                    routes_file: Path | None = None) -> "ReplaySchedule":
        """Build from a normalised track table; ``routes_file`` (the scenario's .rou.xml) lets the
        engine add vehicles SUMO has not loaded."""
        frame = tracks["frame"].to_numpy(np.int64)
        t = tracks if not len(frame) or (np.diff(frame) >= 0).all() else \
            tracks.sort_values(["frame", "vehicle_id"], kind="stable")
        frame = t["frame"].to_numpy(np.int64)
        codes, uniq = pd.factorize(t["vehicle_id"], sort=True)
        vehicle_ids = [str(v) for v in uniq]
        ecodes, euniq = pd.factorize(t["edge_id"])
        edges = [str(e) for e in euniq]
        n_frames = int(frame.max()) + 2 if len(frame) else 1
        offsets = np.searchsorted(frame, np.arange(n_frames + 1), side="left")
        nveh = len(vehicle_ids)
        first = np.full(nveh, np.iinfo(np.int64).max, np.int64)
        last = np.full(nveh, -1, np.int64)
        np.minimum.at(first, codes, frame)
        np.maximum.at(last, codes, frame)
        leave_order = np.argsort(last, kind="stable")
        leave_offsets = np.searchsorted(last[leave_order], np.arange(n_frames + 1), side="left")
        routes = _read_routes(routes_file) if routes_file is not None else {}
        return cls(
            step_length_s=float(step_length_s), vehicle_ids=vehicle_ids, first_frame=first,
            last_frame=last, offsets=offsets, row_vehicle=codes.astype(np.int64),
            row_id=[vehicle_ids[c] for c in codes.tolist()], row_edge=[edges[c] for c in ecodes.tolist()],
            front_x_m=t["front_x_m"].to_numpy(float), front_y_m=t["front_y_m"].to_numpy(float),
            heading_deg=t["heading_deg"].to_numpy(float), speed_mps=t["speed_mps"].to_numpy(float),
            lane_index=t["lane_index"].to_numpy(np.int64),
            x_m=t["x_m"].to_numpy(float), y_m=t["y_m"].to_numpy(float),
            leave_offsets=leave_offsets, leave_order=leave_order,
            row_first=frame == first[codes], routes=routes)


def _read_routes(path: Path) -> dict[str, tuple[str, str, dict[str, str]]]:
    """Vehicle id -> (route id, type id, depart attributes) from a .rou.xml."""
    out = {}
    for _, el in etree.iterparse(str(path), tag="vehicle"):
        out[el.get("id")] = (el.get("route"), el.get("type"),
                             {k: el.get(k) for k in ("departLane", "departPos", "departSpeed", "speedFactor")})
        el.clear()
    return out


class ReplayEngine:
    """Moves the recorded vehicles each step; ``release`` hands one over to SUMO's models."""

    def __init__(self, conn: SumoConnection, schedule: ReplaySchedule) -> None:
        self.conn = conn
        self.schedule = schedule
        self.released: set[str] = set()
        self.gone: set[str] = set()          #: removed by someone else, or could not be placed
        self._skip: set[str] = set()         #: released | gone
        #: Per vehicle (schedule order): in ``_skip`` before its track ended (released, removed
        #: by someone else, never replayed), for the neighbour gather; ``masked`` counts them.
        self.skip_mask = np.zeros(len(schedule.vehicle_ids), bool)
        self.masked = 0
        self._index = schedule.index
        self._frame = 0
        self._last_step: int | None = None
        self._entered: set[str] = set()      #: vehicles whose SUMO models were switched off
        self._exc = traci_errors(conn)
        self._move, self._set_speed = vehicle_calls(conn, "moveToXY", "setSpeed")
        #: Called with a vType id before a vehicle of that type is added (types made on demand).
        self.type_maker: Callable[[str], None] | None = None

    def advance(self, step: int) -> None:
        """Prepare the step ``step -> step + 1``: remove ended tracks, place frame ``step + 1``.

        Call it before every step with increasing ``step``; speedMode / laneChangeMode 0 are set
        once when a vehicle enters and persist, its speed is set every step."""
        s = self.schedule
        v = self.conn.vehicle
        skip = self._skip
        exc = self._exc
        frame = step + 1
        self._frame = frame
        # tracks that ended at `step` (or at a step skipped since the previous call) leave now
        since = step if self._last_step is None or self._last_step >= step else self._last_step + 1
        self._last_step = step
        since, until = max(since, 0), min(step, s.n_frames - 1)
        if since <= until:
            lo, hi = int(s.leave_offsets[since]), int(s.leave_offsets[until + 1])
            for vi in s.leave_order[lo:hi].tolist():
                vid = s.vehicle_ids[vi]
                if vid in skip:
                    continue
                try:
                    v.remove(vid)
                except exc:
                    pass
                skip.add(vid)     # its track ended: it is in no later frame, so not masked
                self.gone.add(vid)
        r = s.rows(frame)
        if r.start == r.stop:
            return
        ids = s.row_id[r]
        edges = s.row_edge[r]
        lanes = s.lane_index[r].tolist()
        xs = s.front_x_m[r].tolist()
        ys = s.front_y_m[r].tolist()
        angs = s.heading_deg[r].tolist()
        spds = s.speed_mps[r].tolist()
        firsts = s.row_first[r].tolist()
        mv = self._move
        ss = self._set_speed
        for vid, e, ln, x, y, a, sp, fst in zip(ids, edges, lanes, xs, ys, angs, spds, firsts):
            if vid in skip:
                continue
            try:
                if fst:
                    self._enter(vid, sp)
                mv(vid, e, ln, x, y, a, KEEP_ROUTE_FREE)
                ss(vid, sp)
            except exc:
                if vid not in self._entered:      # first seen mid-track (a start mid-recording)
                    try:
                        self._enter(vid, sp)
                        mv(vid, e, ln, x, y, a, KEEP_ROUTE_FREE)
                        ss(vid, sp)
                        continue
                    except exc:
                        pass
                self._skip_add(vid)               # removed by someone else: leave it alone
                self.gone.add(vid)

    def _skip_add(self, vehicle_id: str) -> None:
        """Leave ``vehicle_id`` alone from now on (``_skip`` and ``skip_mask``)."""
        self._skip.add(vehicle_id)
        i = self._index.get(vehicle_id)
        if i is not None and not self.skip_mask[i]:
            self.skip_mask[i] = True
            self.masked += 1

    def enter(self, vehicle_id: str, speed_mps: float = 0.0) -> None:
        """Make sure SUMO knows ``vehicle_id`` and switch its own models off — for vehicles already
        on the road when a simulation starts mid-recording (``--begin``); ``advance`` does this
        itself at each vehicle's first frame. ``speed_mps``: its recorded speed there."""
        self._enter(vehicle_id, speed_mps)

    def stop_replaying(self, vehicle_ids: Iterable[str]) -> None:
        """Never touch these vehicles again (no moves, no removal) without changing their modes,
        e.g. vehicles SUMO inserts from the route file in reactive mode."""
        for vid in vehicle_ids:
            self._skip_add(vid)

    def _enter(self, vid: str, speed_mps: float = 0.0) -> None:
        """First frame of a vehicle: make sure SUMO knows it, switch its own models off."""
        v = self.conn.vehicle
        try:
            v.setSpeedMode(vid, NO_CHECKS_MODE)
        except self._exc:
            route = self.schedule.routes.get(vid)
            if route is None:
                raise
            # Added at its recorded speed (insertion checks are off, the vTypes' maxSpeed is far
            # above it), at the start of its route: the moveToXY that follows in the same step
            # puts it exactly at its recorded place, lane and heading. Added at rest instead, SUMO
            # inserts it at 0 m/s whatever setSpeed says in that step (measured, SUMO 1.28), and
            # a vehicle released to SUMO's models then starts from rest.
            depart = min(max(float(speed_mps), 0.0), REPLAY_MAX_SPEED_MPS)
            if self.type_maker is not None:
                self.type_maker(route[1])
            v.add(vid, route[0], typeID=route[1], depart="now", departLane="first", departPos="0",
                  departSpeed=f"{depart:.3f}")
            if route[2].get("speedFactor"):
                v.setSpeedFactor(vid, float(route[2]["speedFactor"]))
            v.setSpeedMode(vid, NO_CHECKS_MODE)
        v.setLaneChangeMode(vid, NO_CHECKS_MODE)
        self._entered.add(vid)

    def release(self, vehicle_id: str) -> None:
        """Stop replaying ``vehicle_id``; SUMO's car-following and lane-change models drive it on
        from its current speed (also its track end: it is no longer removed)."""
        if vehicle_id in self.released:
            return
        self.released.add(vehicle_id)
        self._skip_add(vehicle_id)
        if vehicle_id in self.gone:
            return
        v = self.conn.vehicle
        try:
            v.setSpeedMode(vehicle_id, DEFAULT_SPEED_MODE)
            v.setLaneChangeMode(vehicle_id, DEFAULT_LANE_CHANGE_MODE)
            v.setSpeed(vehicle_id, -1.0)
        except self._exc:
            pass  # not inserted yet: SUMO inserts it from the route file with its default modes

    def active_ids(self) -> list[str]:
        """Vehicles replayed at the current frame (recorded, not released, not gone)."""
        skip = self._skip
        return [vid for vid in self.schedule.ids_at(self._frame) if vid not in skip]


def vehicle_calls(conn: SumoConnection, *names: str) -> tuple[Callable[..., Any], ...]:
    """``conn.vehicle.<name>`` for each name; for libsumo the C functions behind them (its
    Python methods only forward their arguments, which costs ~0.2 µs per call, two calls per
    replayed vehicle per step), for a traci connection its own methods."""
    c = getattr(getattr(conn, "libsumo", None), "_libsumo", None)
    return tuple(getattr(c, f"vehicle_{n}", None) or getattr(conn.vehicle, n) for n in names)


def check_replay(scenario_dir: Path, position_bound_m: float | None = None,
                 max_frames: int | None = None) -> dict[str, Any]:
    """Replay a scenario folder with no AV in libsumo and measure its fidelity.

    Returns max / p95 / mean centre error (m), lane agreement and presence agreement (fraction of
    recorded vehicle-frames present, and count of extra vehicle-frames), and ``passed``.
    """
    files = ScenarioFiles(Path(scenario_dir))
    dataset = (ScenarioMeta.read(files).dataset.lower() or "highd") if files.meta.is_file() else "highd"
    bound = float(position_bound_m if position_bound_m is not None else REPLAY_BOUNDS_M.get(dataset, 0.05))
    step_length = read_step_length(files.sumocfg)
    tracks = read_tracks(files.tracks, columns=list(SCHEDULE_COLUMNS))
    sched = ReplaySchedule.from_tracks(tracks, step_length, files.routes)
    del tracks
    n_rows = len(sched.row_id)
    err = np.full(n_rows, np.nan)
    spd_err = np.full(n_rows, np.nan)
    lane_ok = np.zeros(n_rows, bool)
    present = np.zeros(n_rows, bool)
    extra = 0
    last = sched.last_step if max_frames is None else min(sched.last_step, int(max_frames))
    t0 = time.perf_counter()
    session = Session(files.sumocfg, step_length, seed=0)
    conn = session.conn
    try:
        traffic = ReplayEngine(conn, sched)
        v = conn.vehicle
        lengths: dict[str, float] = {}
        rad = math.pi / 180.0
        for step in range(last):
            traffic.advance(step)
            conn.simulationStep()
            frame = step + 1
            sim_ids = set(v.getIDList())
            r = sched.rows(frame)
            matched = 0
            for i, vid, ln in zip(range(r.start, r.stop), sched.row_id[r], sched.lane_index[r].tolist()):
                if vid not in sim_ids:
                    continue
                matched += 1
                present[i] = True
                L = lengths.get(vid)
                if L is None:
                    L = lengths[vid] = v.getLength(vid)
                px, py = v.getPosition(vid)
                a = v.getAngle(vid) * rad
                cx = px - 0.5 * L * math.sin(a)
                cy = py - 0.5 * L * math.cos(a)
                err[i] = math.hypot(cx - sched.x_m[i], cy - sched.y_m[i])
                spd_err[i] = abs(v.getSpeed(vid) - sched.speed_mps[i])
                lane_ok[i] = v.getLaneIndex(vid) == ln and v.getRoadID(vid) == sched.row_edge[i]
            extra += len(sim_ids) - matched
    finally:
        session.close()
    wall = time.perf_counter() - t0
    checked = slice(int(sched.offsets[1]), int(sched.offsets[last + 1]))
    n_checked = checked.stop - checked.start
    e = err[checked]
    e_present = e[~np.isnan(e)]
    presence = float(present[checked].mean()) if n_checked else 1.0
    lane = float(lane_ok[checked].mean()) if n_checked else 1.0
    max_err = float(e_present.max()) if len(e_present) else 0.0
    p95 = float(np.percentile(e_present, 95)) if len(e_present) else 0.0
    # Frame 0 (before the first step) is empty in SUMO by construction; tracks start at frame >= 1.
    frame0_rows = int(sched.offsets[1])
    passed = bool(max_err <= bound and lane >= LANE_AGREEMENT_MIN and presence == 1.0 and extra == 0
                  and frame0_rows == 0)
    return {
        "dataset": dataset, "passed": passed,
        "max_position_error_m": round(max_err, 6), "p95_position_error_m": round(p95, 6),
        "mean_position_error_m": round(float(e_present.mean()) if len(e_present) else 0.0, 6),
        "max_speed_error_mps": round(float(np.nanmax(spd_err[checked])) if len(e_present) else 0.0, 6),
        "lane_agreement": round(lane, 6), "presence_agreement": round(presence, 6),
        "extra_vehicle_frames": int(extra), "frame0_rows": frame0_rows,
        "vehicle_frames_checked": int(n_checked), "frames_checked": int(last),
        "vehicles": len(sched.vehicle_ids),
        "bounds": {"max_position_error_m": bound, "lane_agreement_min": LANE_AGREEMENT_MIN,
                   "presence_agreement": 1.0},
        "wall_time_s": round(wall, 3), "ms_per_step": round(1000.0 * wall / max(last, 1), 4),
    }


def format_figures(fig: dict[str, Any]) -> str:
    """The fidelity figures as a few readable lines (for the CLI and logs)."""
    b = fig["bounds"]
    return "\n".join([
        f"replay fidelity ({fig['dataset']}): {'PASSED' if fig['passed'] else 'FAILED'}",
        f"  centre error  max {fig['max_position_error_m']:.4f} m  p95 {fig['p95_position_error_m']:.4f} m"
        f"  mean {fig['mean_position_error_m']:.4f} m  (bound {b['max_position_error_m']} m)",
        f"  lane agreement {100 * fig['lane_agreement']:.3f} %  (bound {100 * b['lane_agreement_min']:.1f} %)"
        f"  max speed error {fig.get('max_speed_error_mps', float('nan')):.4f} m/s",
        f"  presence agreement {100 * fig['presence_agreement']:.3f} %  extra vehicle-frames "
        f"{fig['extra_vehicle_frames']}",
        f"  {fig['vehicles']} vehicles, {fig['vehicle_frames_checked']} vehicle-frames over "
        f"{fig['frames_checked']} steps in {fig['wall_time_s']:.2f} s ({fig['ms_per_step']:.3f} ms/step)",
    ])
