"""The three traffic modes around the AV: ``replay``, ``reactive`` and ``hybrid``.

- ``replay`` (the paper's, non-reactive, ``ReplayTraffic``): every recorded vehicle follows its
  track exactly (moved by ``sil_sumo.sim.replay.ReplayEngine``); nobody reacts to the AV.
- ``reactive`` (``ReactiveTraffic``): every vehicle enters at its recorded state (position, lane, speed) and is then
  driven by SUMO's IDM car-following and LC2013 lane-change models. Its desired speed is its own
  mean recorded speed (the route file's per-vehicle ``speedFactor`` = mean speed / speed limit),
  its lane is the recorded departure lane; LC2013 then changes lanes as its own strategy says.
- ``hybrid`` (``HybridTraffic``): replay until a vehicle would interfere with the AV — the AV is its leader (same
  lane, or the lane the AV is changing into) at a gap below the vehicle's IDM desired gap
  s* = s0 + max(0, v T + v (v - v_AV) / (2 sqrt(a b))) — then SUMO's models drive it for the rest
  of its life (the pattern of NGSIM-env and SMARTS bubbles). Handovers are counted.

``nearby`` returns the vehicles around a point as arrays (centre x, y in the SUMO frame,
heading, speed, lateral speed, size, whether replayed). For replayed vehicles these come from the
replay schedule, which is what SUMO holds for them (replay is exact, see ``check_replay``); for
SUMO-driven vehicles they are read from SUMO.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from converters.scenario_files import read_step_length, read_tracks
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import AV_ID, TRAFFIC_MODES
from sil_sumo.core.schema import ScenarioFiles
from sil_sumo.sim.replay import ReplayEngine, ReplaySchedule
from sil_sumo.sim.session import SumoConnection

#: SUMO's IDM defaults (SUMO 1.28 vType defaults for passenger cars): used for s* in hybrid mode.
IDM_MIN_GAP_M = 2.5
IDM_TAU_S = 1.0
IDM_ACCEL_MPS2 = 2.6
IDM_DECEL_MPS2 = 4.5
#: Lateral half-width of the band around the AV in which vehicles are gathered, m.
NEARBY_LATERAL_M = 20.0


@dataclass
class VehiclesAround:
    """The vehicles SUMO has around a point, in SUMO's frame (m, m/s): one array entry per vehicle.

    Not to be confused with ``core.perception.Neighbours`` (the same vehicles in the AV's frame,
    with their lanes relative to the AV's, what perception reads) or the plug-in's
    ``Surroundings`` (one controlled vehicle's whole sensor reading in a SUMO study)."""

    ids: Sequence[str]
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    lateral_speed: np.ndarray   #: + = towards +y in the SUMO frame
    length: np.ndarray
    width: np.ndarray
    replayed: np.ndarray

    @staticmethod
    def empty() -> "VehiclesAround":
        z = np.empty(0)
        return VehiclesAround((), z, z, z, z, z, z, z, np.empty(0, bool))


@dataclass
class TrafficData:
    """The recorded traffic of a scenario, loaded once per worker process."""

    schedule: ReplaySchedule
    step_length_s: float
    duration_s: float
    length_m: np.ndarray        #: per vehicle (schedule.vehicle_ids order)
    width_m: np.ndarray
    index: dict[str, int]
    #: direction -> (x where vehicles appear, x where they vanish): the recorded window's ends
    #: (medians of the front-bumper x at first/last frames of vehicles crossing them), m.
    window_x_m: dict[str, tuple[float, float]]
    #: Per vehicle, the desired speed once SUMO's models drive it (``desired_speeds``), m/s.
    desired_speed_mps: np.ndarray

    @property
    def row_table(self) -> np.ndarray:
        """Per replay row: centre x, y, heading, speed, lateral (y) speed, length, width — one
        row-major table built once, so a step's neighbours are gathered with a single take()."""
        t = getattr(self, "_row_table", None)
        if t is None:
            s = self.schedule
            vy = s.speed_mps * np.cos(np.radians(s.heading_deg))
            t = np.column_stack([s.x_m, s.y_m, s.heading_deg, s.speed_mps, vy,
                                 self.length_m[s.row_vehicle], self.width_m[s.row_vehicle]])
            self._row_table = t
        return t

    @property
    def offsets_list(self) -> list[int]:
        """``schedule.offsets`` as a list of ints (built once)."""
        o = getattr(self, "_offsets_list", None)
        if o is None:
            o = self._offsets_list = self.schedule.offsets.tolist()
        return o

    @classmethod
    def load(cls, files: ScenarioFiles) -> "TrafficData":
        dt = read_step_length(files.sumocfg)
        tracks = read_tracks(files.tracks)
        sched = ReplaySchedule.from_tracks(tracks, dt, files.routes)
        first = tracks.drop_duplicates("vehicle_id").set_index("vehicle_id")
        length = first.loc[sched.vehicle_ids, "length_m"].to_numpy(float)
        width = first.loc[sched.vehicle_ids, "width_m"].to_numpy(float)
        return cls(schedule=sched, step_length_s=dt, duration_s=sched.last_step * dt,
                   length_m=length, width_m=width,
                   index={v: i for i, v in enumerate(sched.vehicle_ids)},
                   window_x_m=recorded_window(tracks),
                   desired_speed_mps=desired_speeds(tracks, sched.vehicle_ids))


def recorded_window(tracks: Any) -> dict[str, tuple[float, float]]:
    """Per direction, where recorded vehicles appear and vanish (front-bumper x, SUMO frame).

    Vehicles already there at the recording's first frame, or still there at its last, do not
    mark the window's ends and are left out.
    """
    out = {}
    f0, f1 = int(tracks["frame"].min()), int(tracks["frame"].max())
    g = tracks.groupby("vehicle_id", sort=False)
    firsts, lasts = g.head(1), g.tail(1)
    for direction in sorted(tracks["direction"].unique()):
        a = firsts[(firsts["direction"] == direction) & (firsts["frame"] > f0)]["front_x_m"]
        b = lasts[(lasts["direction"] == direction) & (lasts["frame"] < f1)]["front_x_m"]
        if len(a) and len(b):
            out[str(direction)] = (float(a.median()), float(b.median()))
    return out


def desired_speeds(tracks: Any, vehicle_ids: list[str], quantile: float = 0.95) -> np.ndarray:
    """Per vehicle, the desired speed SUMO's models use once it drives itself, m/s.

    Its own ``quantile`` recorded speed, but at least the median of that figure over vehicles
    of its class: a vehicle recorded only in a jam shows nothing of the speed it wants.
    """
    g = tracks.groupby("vehicle_id", sort=False)
    q = g["speed_mps"].quantile(quantile)
    cls = g["vclass"].first()
    floor = q.groupby(cls).median()
    want = np.maximum(q.to_numpy(), floor.reindex(cls.to_numpy()).to_numpy())
    return pd_series(want, q.index).reindex(vehicle_ids).to_numpy(float)


def pd_series(values: np.ndarray, index: Any) -> Any:
    return pd.Series(values, index=index)


class Traffic:
    """The recorded traffic in one SUMO run, the base of the three modes: its replay engine (every
    recorded vehicle enters, and is moved on its track while it is replayed), the neighbours of
    a point, the hand-over of a vehicle to SUMO's models (``release``) and the per-step hooks a
    mode overrides (``advance``, ``observe``, ``nearby``)."""

    #: The traffic mode (``core.names.TRAFFIC_MODES``) a subclass implements.
    mode = ""

    def __init__(self, data: TrafficData, conn: SumoConnection, dropped: frozenset[str] = frozenset()) -> None:
        self.data = data
        self.conn = conn
        self.replay = ReplayEngine(conn, data.schedule)
        #: Recorded vehicles left off the road altogether (scenario [traffic] vehicle_fraction).
        self.dropped = dropped
        if dropped:
            self.replay.stop_replaying(dropped)
        self.frame = 0
        self.handovers = 0
        self._subscribed = False
        s = data.schedule
        self._row_cx = s.x_m
        self._row_cy = s.y_m
        self._rows = data.row_table
        self._offsets = data.offsets_list   # plain ints: per-step slicing without numpy scalars
        self._n_frames = s.n_frames
        self._last_step = s.last_step
        self._ones = np.ones(len(s.vehicle_ids) + 1, bool)   # 'replayed' flags (read-only views)
        # Centre y of the vehicles seen near the AV at frame _lat_frame, and at the frame before
        # (for the lateral speed of SUMO-driven ones, ``_lateral_speed``).
        self._lat_frame = -1
        self._lat_now: dict[str, float] = {}
        self._lat_prev: dict[str, float] = {}

    # --- time ---------------------------------------------------------------------------
    def begin(self, conn: SumoConnection, t0_s: float) -> int:
        """Start at recording time t0 (SUMO started with ``--begin t0`` and no vehicles); returns
        its frame. The vehicles already on the road at t0 are entered now; the replay's next
        ``advance`` puts them at their recorded place."""
        s = self.data.schedule
        k0 = int(round(t0_s / self.data.step_length_s))
        self.frame = k0
        r = s.rows(k0 + 1)
        for vid, speed in zip(s.row_id[r], s.speed_mps[r].tolist()):
            if s.first_frame[self.data.index[vid]] <= k0 and vid not in self.dropped:
                self.replay.enter(vid, speed)     # at its recorded speed, not from rest
        return k0

    def has_frame(self, frame: int) -> bool:
        return frame <= self._last_step

    def advance(self, conn: SumoConnection, step: int) -> None:
        """Before the simulation step ``step -> step + 1``."""
        self.replay.advance(step)
        self.frame = step + 1

    def after_first_step(self, conn: SumoConnection) -> None:
        """Called once, after the step that put the traffic of the start frame into SUMO."""

    def release(self, conn: SumoConnection, vehicle_id: str) -> None:
        """Hand a recorded vehicle to SUMO's IDM + LC2013 with its desired speed."""
        self.replay.release(vehicle_id)
        i = self.data.index.get(vehicle_id)
        if i is None:
            return
        try:
            lane_speed = conn.lane.getMaxSpeed(conn.vehicle.getLaneID(vehicle_id))
            conn.vehicle.setSpeedFactor(vehicle_id, float(self.data.desired_speed_mps[i]) / max(lane_speed, 1.0))
        except Exception:  # noqa: BLE001 - not in the simulation (yet / any more)
            pass

    def observe(self, conn: SumoConnection, av: Any, road: Any, nearby: VehiclesAround, av_length_m: float) -> None:
        """Per-step hook after the AV's surroundings were read (hybrid handovers)."""

    # --- neighbours ---------------------------------------------------------------------
    def nearby(self, conn: SumoConnection, x: float, y: float, radius_m: float, road: Any = None,
               around_av: bool = True) -> VehiclesAround:
        """Vehicles within radius_m (longitudinally) of (x, y); ``around_av=False`` when (x, y) is
        not where the AV is (the context subscription only covers the AV's surroundings)."""
        rep = self._nearby_replayed(x, y, radius_m)
        if not self.replay.released:
            if self.mode != "replay":
                self._lateral_speed(rep)   # remember where they were: SUMO may take one over next
            return rep
        return self._lateral_speed(_concat(rep, self._nearby_sumo(conn, x, y, radius_m, self.replay.released,
                                                                  around_av)))

    def _nearby_replayed(self, x: float, y: float, radius_m: float) -> VehiclesAround:
        s = self.data.schedule
        f = self.frame
        if not 0 <= f < self._n_frames:
            return VehiclesAround.empty()
        a, b = self._offsets[f], self._offsets[f + 1]
        if a == b:
            return VehiclesAround.empty()
        m = np.abs(self._row_cx[a:b] - x) <= radius_m
        m &= np.abs(self._row_cy[a:b] - y) <= NEARBY_LATERAL_M
        idx = m.nonzero()[0]
        idx += a
        if self.replay.masked:
            idx = idx[~self.replay.skip_mask[s.row_vehicle[idx]]]
        if len(idx) == 0:
            return VehiclesAround.empty()
        row_id = s.row_id
        t = self._rows.take(idx, axis=0).T
        return VehiclesAround(ids=[row_id[i] for i in idx.tolist()], x=t[0], y=t[1], heading=t[2], speed=t[3],
                      lateral_speed=t[4], length=t[5], width=t[6], replayed=self._ones[:idx.shape[0]])

    def _nearby_sumo(self, conn: SumoConnection, x: float, y: float, radius_m: float,
                     among: set[str] | None = None, around_av: bool = True) -> VehiclesAround:
        """SUMO-driven vehicles near (x, y), read from SUMO (context subscription on the AV)."""
        v = conn.vehicle
        results: dict[str, dict[int, Any]] | None = None
        if self._subscribed and around_av:
            try:
                results = v.getContextSubscriptionResults(AV_ID)
            except Exception:  # noqa: BLE001 - AV not in the simulation (yet)
                results = None
        ids, xs, ys, hs, sp = [], [], [], [], []
        if results is not None:
            from traci import constants as tc  # lazy: traci: only sumo-gui / --traci runs use it

            for vid, d in results.items():
                if vid == AV_ID or (among is not None and vid not in among):
                    continue
                px, py = d[tc.VAR_POSITION]
                ids.append(vid); xs.append(px); ys.append(py); hs.append(d[tc.VAR_ANGLE]); sp.append(d[tc.VAR_SPEED])
        else:
            pool = among if among is not None else v.getIDList()
            for vid in pool:
                if vid == AV_ID:
                    continue
                try:
                    px, py = v.getPosition(vid)
                except Exception:  # noqa: BLE001 - left the simulation
                    continue
                if abs(px - x) > radius_m + 10 or abs(py - y) > NEARBY_LATERAL_M:
                    continue
                ids.append(vid); xs.append(px); ys.append(py); hs.append(v.getAngle(vid)); sp.append(v.getSpeed(vid))
        if not ids:
            return VehiclesAround.empty()
        idx = self.data.index
        L = np.array([self.data.length_m[idx[i]] if i in idx else v.getLength(i) for i in ids])
        W = np.array([self.data.width_m[idx[i]] if i in idx else v.getWidth(i) for i in ids])
        h = np.radians(np.asarray(hs, float))
        fx, fy = np.asarray(xs, float), np.asarray(ys, float)
        cx, cy = fx - 0.5 * L * np.sin(h), fy - 0.5 * L * np.cos(h)
        spd = np.asarray(sp, float)
        m = (np.abs(cx - x) <= radius_m) & (np.abs(cy - y) <= NEARBY_LATERAL_M)
        sel = np.flatnonzero(m)
        return VehiclesAround(ids=tuple(ids[i] for i in sel.tolist()), x=cx[sel], y=cy[sel], heading=np.degrees(h[sel]),
                      speed=spd[sel], lateral_speed=(spd * np.cos(h))[sel], length=L[sel], width=W[sel],
                      replayed=np.zeros(len(sel), bool))

    def _lateral_speed(self, nb: VehiclesAround) -> VehiclesAround:
        """``nb`` with the lateral speed (+y, m/s) of its SUMO-driven vehicles measured from their
        centre's move over the last step where they were seen then (else kept: from the heading).

        SUMO's lane changes (without ``--lanechange.duration``) and its take-over of a released
        vehicle move a car sideways in one step with an unchanged heading: the move is its
        lateral speed. Every vehicle's centre is remembered, replayed ones too (SUMO may take one
        over before the next step)."""
        f = self.frame
        if f != self._lat_frame:
            self._lat_prev = self._lat_now if self._lat_frame == f - 1 else {}
            self._lat_now = {}
            self._lat_frame = f
        ids = nb.ids
        ys = nb.y.tolist()
        self._lat_now.update(zip(ids, ys))
        prev = self._lat_prev
        if prev:
            inv_dt = 1.0 / self.data.step_length_s
            lat = nb.lateral_speed
            for k in np.flatnonzero(~nb.replayed).tolist():
                p = prev.get(ids[k])
                if p is not None:
                    lat[k] = (ys[k] - p) * inv_dt
        return nb

    @property
    def subscribed(self) -> bool:
        return self._subscribed

    def unsubscribed(self) -> None:
        """The AV left SUMO (re-inserted): its context subscription is gone."""
        self._subscribed = False

    def subscribe(self, conn: SumoConnection, radius_m: float) -> None:
        """Context subscription around the AV for reading SUMO-driven neighbours cheaply."""
        from traci import constants as tc  # lazy: traci: only sumo-gui / --traci runs use it

        conn.vehicle.subscribeContext(AV_ID, tc.CMD_GET_VEHICLE_VARIABLE, radius_m,
                                      [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_SPEED])
        self._subscribed = True


class ReplayTraffic(Traffic):
    """The replay mode (the paper's): every recorded vehicle on its track; nobody reacts to the AV."""

    mode = "replay"


class ReactiveTraffic(Traffic):
    """Every vehicle enters at its recorded state; SUMO's IDM + LC2013 drive it from then on."""

    mode = "reactive"

    def begin(self, conn: SumoConnection, t0_s: float) -> int:
        self._placed: list[str] = []
        self._k0 = super().begin(conn, t0_s)
        return self._k0

    def advance(self, conn: SumoConnection, step: int) -> None:
        # Vehicles placed at their recorded entry state by the previous step now drive themselves.
        for vid in self._placed:
            self.release(conn, vid)
        s = self.data.schedule
        r = s.rows(step + 1)
        first = s.first_frame
        self._placed = [vid for vid, vi in zip(s.row_id[r], s.row_vehicle[r].tolist())
                        if vid not in self.replay._skip and (first[vi] == step + 1 or step == self._k0)]
        self.replay.advance(step)
        self.frame = step + 1

    def nearby(self, conn: SumoConnection, x: float, y: float, radius_m: float, road: Any = None,
               around_av: bool = True) -> VehiclesAround:
        return self._lateral_speed(self._nearby_sumo(conn, x, y, radius_m, None, around_av))


class HybridTraffic(Traffic):
    """Replay until a vehicle would interfere with the AV, then SUMO's models drive it.

    A replayed vehicle is handed over when (a) the AV is its leader — it is in the AV's lane or
    the lane the AV is changing into, behind the AV, at a gap below its IDM desired gap s* — or
    (b) its recording takes it into one of those lanes within ``LOOKAHEAD_S`` while it is within
    s* behind the AV or alongside/just ahead of it (it would change lanes into the AV).
    """

    mode = "hybrid"
    #: How far ahead the recorded trajectories are read for lane changes into the AV, s.
    LOOKAHEAD_S = 3.0
    #: A vehicle ahead of the AV closer than this whose recording moves it into the AV's lane is
    #: handed over too (it would cut in right in front of the AV), m.
    AHEAD_M = 10.0

    def observe(self, conn: SumoConnection, av: Any, road: Any, nearby: VehiclesAround, av_length_m: float) -> None:
        if not len(nearby.x):
            return
        sign = road.sign
        seg = road.segment_at(av.x)
        lanes = seg.lanes_of(nearby.y)
        av_lanes = [av.lane, av.target_lane]
        s_av = av.x * sign
        s_other = nearby.x * sign
        gap_behind = (s_av - av_length_m / 2) - (s_other + nearby.length / 2)
        gap_ahead = (s_other - nearby.length / 2) - (s_av + av_length_m / 2)
        v = nearby.speed
        dv = v - av.speed
        s_star = IDM_MIN_GAP_M + np.maximum(0.0, v * IDM_TAU_S + v * dv / (2 * math.sqrt(IDM_ACCEL_MPS2 * IDM_DECEL_MPS2)))
        in_av_lanes = np.isin(lanes, av_lanes)
        close = (gap_behind < s_star) & (gap_ahead < self.AHEAD_M)
        follower = in_av_lanes & (s_other < s_av) & (gap_behind < s_star)
        release = follower & nearby.replayed
        # (b) neighbours whose recording takes them into the AV's lane(s) soon.
        cand = np.flatnonzero(nearby.replayed & ~in_av_lanes & close & (np.abs(lanes - av.lane) <= 2))
        if len(cand):
            future_y = self._future_y([nearby.ids[i] for i in cand.tolist()])
            ok = ~np.isnan(future_y)
            if ok.any():
                fl = np.full(len(cand), -1)
                fl[ok] = seg.lanes_of(future_y[ok])
                release[cand[np.isin(fl, av_lanes)]] = True
        for i in np.flatnonzero(release).tolist():
            self.release(conn, nearby.ids[i])
            self.handovers += 1

    def _future_y(self, ids: list[str]) -> np.ndarray:
        """Recorded centre y of each vehicle LOOKAHEAD_S from now (NaN when its track ends)."""
        s = self.data.schedule
        f = self.frame + int(round(self.LOOKAHEAD_S / self.data.step_length_s))
        r = s.rows(f)
        out = np.full(len(ids), np.nan)
        if r.start == r.stop:
            return out
        codes = s.row_vehicle[r]          # sorted within a frame (rows are sorted by vehicle id)
        want = np.array([self.data.index[v] for v in ids])
        pos = np.searchsorted(codes, want)
        pos_c = np.minimum(pos, len(codes) - 1)
        hit = codes[pos_c] == want
        out[hit] = self._row_cy[r.start + pos_c[hit]]
        return out


def _concat(a: VehiclesAround, b: VehiclesAround) -> VehiclesAround:
    if not len(b.x):
        return a
    if not len(a.x):
        return b
    return VehiclesAround(ids=[*a.ids, *b.ids], x=np.concatenate([a.x, b.x]), y=np.concatenate([a.y, b.y]),
                  heading=np.concatenate([a.heading, b.heading]), speed=np.concatenate([a.speed, b.speed]),
                  lateral_speed=np.concatenate([a.lateral_speed, b.lateral_speed]),
                  length=np.concatenate([a.length, b.length]), width=np.concatenate([a.width, b.width]),
                  replayed=np.concatenate([a.replayed, b.replayed]))


#: The traffic class of each mode (``sil_sumo.core.names.TRAFFIC_MODES``).
MODES: dict[str, type[Traffic]] = {"replay": ReplayTraffic, "reactive": ReactiveTraffic, "hybrid": HybridTraffic}
assert tuple(MODES) == TRAFFIC_MODES


def thinned(data: TrafficData, fraction: float, seed: int) -> frozenset[str]:
    """The recorded vehicles to leave out so that ``fraction`` of them remain (seeded)."""
    if fraction >= 1.0:
        return frozenset()
    ids = data.schedule.vehicle_ids
    rng = np.random.default_rng(seed)
    keep = rng.random(len(ids)) < fraction
    return frozenset(v for v, k in zip(ids, keep) if not k)


def make_traffic(mode: str, data: TrafficData, conn: SumoConnection, dropped: frozenset[str] = frozenset()) -> Traffic:
    """The traffic of ``mode`` on ``data`` in the SUMO run of ``conn``, without the ``dropped`` vehicles."""
    if mode not in MODES:
        raise SilSumoError(f"unknown traffic mode {mode!r} (known: {', '.join(TRAFFIC_MODES)})")
    return MODES[mode](data, conn, dropped)
