"""The road as the AV sees it: carriageways of straight, parallel lanes read from the ``.net.xml``.

A carriageway is one driving direction ('l2r' along +x, 'r2l' along -x) made of longitudinal
segments (one per SUMO edge of the main line); each segment has lanes with a centre y and a
width. Lanes are numbered 0 = rightmost in the driving direction, as SUMO does, so the AV's lane
and its neighbours' lanes come from their lateral position — the same rule for every vehicle,
whichever edge SUMO has it on. Edges that are not parallel to x (ramps while they curve in) are
not part of a carriageway.

Curved roads (``read_carriageways(..., curved=True)``, the suite's imported OpenDRIVE roads): a
curved edge is a carriageway in its own Frenet frame (:class:`Frenet`). Its reference line is
the centre line of the edge's lanes (the point-wise mean of the SUMO lane shapes); the
carriageway's x is the station s along it (times the direction's sign), its y the lateral offset
d from it, + to the left of the driving direction (times the sign). So the AV, its perception,
the collision monitor and the scripted actors work in (s, d) exactly as on a straight road along
x, and only what goes to or comes from SUMO is mapped (``Carriageway.to_world`` /
``from_world``). On a straight road there is no frame: x and y are SUMO's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import sumolib

from sil_sumo.sim.session import KEEP_ROUTE_FREE, KEEP_ROUTE_ON_ROUTE

#: An edge belongs to a carriageway when its shape deviates from the x axis by less than this.
MAX_SLOPE = 0.05


@dataclass(frozen=True)
class Frenet:
    """Station / offset frame along a reference polyline (SUMO frame, m): s along it from its
    first vertex, d + to its left. Between vertices the tangent angle is interpolated, so the
    mapping is continuous (the lane shapes of netconvert have vertices every 2 m or so)."""

    xy: np.ndarray        #: reference vertices (n, 2), m
    s: np.ndarray         #: station of each vertex, m
    seg_theta: np.ndarray  #: direction of each piece (n-1), rad, counter-clockwise from +x
    theta: np.ndarray     #: tangent at each vertex (the mean of its pieces' directions), rad

    @classmethod
    def of_polyline(cls, xy: np.ndarray) -> "Frenet":
        """The frame of a polyline (n >= 2 distinct vertices, m)."""
        xy = np.asarray(xy, dtype=float)
        d = np.diff(xy, axis=0)
        seg_theta = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        theta = np.concatenate([[seg_theta[0]], 0.5 * (seg_theta[:-1] + seg_theta[1:]), [seg_theta[-1]]])
        return cls(xy, np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))]), seg_theta, theta)

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    def tangent(self, s: float) -> float:
        """Tangent angle at station ``s`` (rad, counter-clockwise from +x)."""
        return float(np.interp(s, self.s, self.theta))

    def to_xy(self, s: float, d: float) -> tuple[float, float, float]:
        """SUMO-frame point (m) of station ``s``, offset ``d``, and the tangent there (rad);
        beyond either end the line goes on straight."""
        i = int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2))
        u = s - float(self.s[i])
        th = self.tangent(s)
        px = float(self.xy[i, 0]) + u * math.cos(float(self.seg_theta[i]))
        py = float(self.xy[i, 1]) + u * math.sin(float(self.seg_theta[i]))
        return px - d * math.sin(th), py + d * math.cos(th), th

    def of_xy(self, x: float, y: float) -> tuple[float, float]:
        """(s, d) of a SUMO-frame point: its projection on the nearest piece of the line, m."""
        a = self.xy[:-1]
        ab = self.xy[1:] - a
        L2 = (ab * ab).sum(axis=1)
        u = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / L2, 0.0, 1.0)
        px, py = a[:, 0] + u * ab[:, 0], a[:, 1] + u * ab[:, 1]
        i = int(np.argmin((x - px) ** 2 + (y - py) ** 2))
        L = math.sqrt(float(L2[i]))
        along = (x - float(a[i, 0])) * float(ab[i, 0]) + (y - float(a[i, 1])) * float(ab[i, 1])
        across = (y - float(a[i, 1])) * float(ab[i, 0]) - (x - float(a[i, 0])) * float(ab[i, 1])
        # Along the piece, clipped to it except beyond the line's two ends (it goes on straight).
        lo = -math.inf if i == 0 else 0.0
        hi = math.inf if i == len(L2) - 1 else L
        t = min(max(along / L, lo), hi)
        return float(self.s[i]) + t, across / L


@dataclass(frozen=True)
class Segment:
    """One edge of a carriageway: x range and its lanes (rightmost first)."""

    edge_id: str
    x_start_m: float          #: where the AV enters the segment (upstream end), m
    x_end_m: float            #: downstream end, m
    lane_centre_y_m: np.ndarray   #: centre y of lane i (SUMO lane index i), m
    lane_width_m: np.ndarray
    lane_ids: tuple[str, ...]
    # Lookup tables derived in __post_init__ (not arguments; not compared).
    _order: np.ndarray = field(init=False, repr=False, compare=False)
    _lo: np.ndarray = field(init=False, repr=False, compare=False)
    _hi: np.ndarray = field(init=False, repr=False, compare=False)
    _bounds: list[tuple[float, float, int]] = field(init=False, repr=False, compare=False)
    _edges: np.ndarray = field(init=False, repr=False, compare=False)
    _slot_lane: np.ndarray = field(init=False, repr=False, compare=False)
    _rel_tables: dict[int, np.ndarray] = field(init=False, repr=False, compare=False)
    _x_lo: float = field(init=False, repr=False, compare=False)
    _x_hi: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        order = np.argsort(self.lane_centre_y_m)
        lo = (self.lane_centre_y_m - self.lane_width_m / 2.0)[order]
        hi = (self.lane_centre_y_m + self.lane_width_m / 2.0)[order]
        object.__setattr__(self, "_order", order)
        object.__setattr__(self, "_lo", lo)
        object.__setattr__(self, "_hi", hi)
        object.__setattr__(self, "_bounds", [(float(a), float(b), int(i)) for a, b, i in zip(lo, hi, order)])
        # Borders lo_0 < lo_1 < ... < lo_n-1 < hi_n-1; slot k of searchsorted(right) is lane
        # order[k-1] for 1 <= k <= n, outside otherwise (gaps between lanes count as the lane below).
        object.__setattr__(self, "_edges", np.append(lo, hi[-1]))
        object.__setattr__(self, "_slot_lane", np.concatenate([[-1], order, [-1]]).astype(np.intp))
        object.__setattr__(self, "_rel_tables", {})
        object.__setattr__(self, "_x_lo", min(self.x_start_m, self.x_end_m))
        object.__setattr__(self, "_x_hi", max(self.x_start_m, self.x_end_m))

    @property
    def n_lanes(self) -> int:
        return len(self.lane_ids)

    def contains(self, x: float) -> bool:
        return self._x_lo <= x <= self._x_hi

    def lane_at(self, y: float) -> int:
        """Lane index of one lateral position y (-1 outside every lane)."""
        for lo, hi, i in self._bounds:
            if lo <= y < hi:
                return i
        return -1

    def lanes_of(self, y: np.ndarray) -> np.ndarray:
        """Lane index of each lateral position (-1 outside every lane), vectorised."""
        # Lanes are contiguous: one sorted list of borders; the lookup table maps slot -> lane.
        return self._slot_lane[np.searchsorted(self._edges, y, side="right")]

    def relative_lanes(self, lane: int, y: np.ndarray) -> np.ndarray:
        """Lane of each lateral position relative to ``lane`` (``lanes_of(y) - lane``, + = a
        higher index; 99 outside every lane), through one lookup table per lane (hot loop)."""
        table = self._rel_tables.get(lane)
        if table is None:
            table = self._rel_tables[lane] = np.where(self._slot_lane >= 0, self._slot_lane - lane, 99)
        return table.take(self._edges.searchsorted(y, "right"))

    def body_lanes(self, lane: int, y: np.ndarray, width_m: np.ndarray,
                   overlap_m: float) -> tuple[np.ndarray | None, np.ndarray]:
        """Every lane each body reaches into by more than ``overlap_m``, relative to ``lane``.

        Returns ``(rows, rel)``: ``rel[k]`` is a lane (as ``relative_lanes``) that vehicle
        ``rows[k]`` occupies; the first ``len(y)`` entries are each centre's lane, then one
        entry per other lane a body edge reaches into (a car on a lane line is in both lanes).
        ``rows`` is None when no body reaches beyond its centre's lane (the common case)."""
        # One border lookup for the centres and both body edges, shrunk by overlap_m (hot loop).
        n = y.shape[0]
        reach = np.maximum(0.5 * width_m - overlap_m, 0.0)
        slots = self._edges.searchsorted(np.concatenate((y, y - reach, y + reach)), "right")
        if (slots[n:2 * n] == slots[2 * n:]).all():   # slots rise with y: all within one lane
            return None, self.relative_lanes(lane, y)
        rel, lo, hi = self.relative_lanes(lane, np.concatenate((y, y - reach, y + reach))).reshape(3, n)
        extra_lo = np.flatnonzero((lo != rel) & (lo != 99))
        extra_hi = np.flatnonzero((hi != rel) & (hi != 99))
        rows = np.concatenate([np.arange(n), extra_lo, extra_hi])
        return rows, np.concatenate([rel, lo.take(extra_lo), hi.take(extra_hi)])


@dataclass(frozen=True)
class Carriageway:
    """The main line of one driving direction."""

    direction: str
    sign: float                #: +1 for 'l2r' (driving +x), -1 for 'r2l'
    segments: tuple[Segment, ...]   #: in driving order
    #: The Frenet frame of a curved carriageway (module docstring); None: x, y are SUMO's.
    frame: Frenet | None = field(default=None, compare=False)
    #: x where each lane of each segment ends, by edge id (derived in __post_init__).
    _lane_end_x: dict[str, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Where each lane of each segment ends (x of the last segment that still has a lane at
        # its centre's lateral place), +inf for a lane that runs to the end of the road.
        ends: dict[str, np.ndarray] = {}
        for i, seg in enumerate(self.segments):
            out = np.full(seg.n_lanes, np.inf)
            for lane in range(seg.n_lanes):
                y = float(seg.lane_centre_y_m[lane])
                last = seg
                for nxt in self.segments[i + 1:]:
                    if nxt.lane_at(y) < 0:
                        out[lane] = last.x_end_m
                        break
                    last = nxt
            ends[seg.edge_id] = out
        object.__setattr__(self, "_lane_end_x", ends)

    def lane_remaining_m(self, seg: Segment, lane: int, x: float) -> float:
        """Length of lane ``lane`` of ``seg`` still ahead of position x (m, along the driving
        direction); +inf when the lane runs to the end of the road or does not exist."""
        if not 0 <= lane < seg.n_lanes:
            return float("inf")
        end = float(self._lane_end_x[seg.edge_id][lane])
        return end if end == float("inf") else (end - x) * self.sign

    @property
    def x_start_m(self) -> float:
        return self.segments[0].x_start_m

    @property
    def x_end_m(self) -> float:
        return self.segments[-1].x_end_m

    @property
    def length_m(self) -> float:
        return abs(self.x_end_m - self.x_start_m)

    def segment_at(self, x: float) -> Segment:
        """The segment containing x (the nearest one when x lies just outside)."""
        for seg in self.segments:
            if seg.contains(x):
                return seg
        return self.segments[0] if (x - self.x_start_m) * self.sign < 0 else self.segments[-1]

    def lane_of(self, seg: Segment, y: np.ndarray | float) -> np.ndarray:
        """Lane index of lateral position(s) y in segment ``seg``; -1 when outside every lane."""
        return seg.lanes_of(np.atleast_1d(np.asarray(y, dtype=float)))

    def lateral(self, y: float) -> float:
        """Lateral coordinate, + to the left of the driving direction (y for l2r, -y for r2l)."""
        return self.sign * y

    @property
    def keep_route(self) -> int:
        """moveToXY's keepRoute mode on this carriageway: free on a straight road; on a curved
        one (its one edge is every vehicle's route) matched on the route, the same placement cheaper."""
        return KEEP_ROUTE_FREE if self.frame is None else KEEP_ROUTE_ON_ROUTE

    def to_world(self, x: float, y: float, heading_deg: float) -> tuple[float, float, float]:
        """SUMO-frame centre (m) and navigational heading (degrees) of a body at carriageway
        coordinates (x, y) heading ``heading_deg`` in them; the same values without a frame."""
        fr = self.frame
        if fr is None:
            return x, y, heading_deg
        s = self.sign * x
        wx, wy, th = fr.to_xy(s, self.sign * y)
        # The carriageway's driving direction (+x or -x) turns into the line's tangent.
        turn = th - (0.0 if self.sign > 0 else math.pi)
        return wx, wy, (heading_deg - math.degrees(turn)) % 360.0

    def from_world(self, wx: float, wy: float, heading_deg: float) -> tuple[float, float, float]:
        """Carriageway coordinates (m) and heading (degrees) of a body whose SUMO-frame centre is
        (wx, wy), heading ``heading_deg``: the inverse of ``to_world``."""
        fr = self.frame
        if fr is None:
            return wx, wy, heading_deg
        s, d = fr.of_xy(wx, wy)
        turn = fr.tangent(s) - (0.0 if self.sign > 0 else math.pi)
        return self.sign * s, self.sign * d, (heading_deg + math.degrees(turn)) % 360.0


def read_carriageways(net_file: str | Path, curved: bool = False) -> dict[str, Carriageway]:
    """The carriageways ('l2r', 'r2l') of a converted scenario's network; ``curved``: a
    direction without a straight carriageway may be one curved edge (``curved_carriageway``)."""
    net = sumolib.net.readNet(str(net_file), withInternal=False)
    by_dir: dict[str, list[Segment]] = {}
    bent: list[Any] = []
    for edge in net.getEdges():
        if edge.getFunction() == "internal":
            continue
        lanes = edge.getLanes()
        shape = np.asarray(lanes[0].getShape(), dtype=float)
        dx = shape[-1, 0] - shape[0, 0]
        dy = np.abs(np.diff(shape[:, 1])).sum()
        if abs(dx) < 1e-6 or dy / abs(dx) > MAX_SLOPE:
            bent.append(edge)
            continue
        direction = "l2r" if dx > 0 else "r2l"
        centres = np.array([np.mean(np.asarray(ln.getShape())[:, 1]) for ln in lanes])
        widths = np.array([ln.getWidth() for ln in lanes])
        by_dir.setdefault(direction, []).append(Segment(
            edge_id=edge.getID(), x_start_m=float(shape[0, 0]), x_end_m=float(shape[-1, 0]),
            lane_centre_y_m=centres, lane_width_m=widths, lane_ids=tuple(ln.getID() for ln in lanes)))
    out = {}
    for direction, segs in by_dir.items():
        sign = 1.0 if direction == "l2r" else -1.0
        segs.sort(key=lambda s: s.x_start_m * sign)
        # Keep the main line: a chain of segments with the most lanes where several overlap.
        chain: list[Segment] = []
        for s in segs:
            if chain and (s.x_start_m - chain[-1].x_end_m) * sign < -1.0:
                if len(s.lane_ids) > len(chain[-1].lane_ids):
                    chain[-1] = s
                continue
            chain.append(s)
        out[direction] = Carriageway(direction, sign, tuple(chain))
    if curved:
        for edge in bent:
            cw = curved_carriageway(edge)
            if cw is not None and cw.direction not in out:
                out[cw.direction] = cw
    return out


def curved_carriageway(edge: Any) -> Carriageway | None:
    """One curved sumolib edge as a carriageway in its Frenet frame (module docstring): the
    reference line is the point-wise mean of its lane shapes (the middle lane's centre when the
    lanes lie symmetrically; None when the shapes have different vertex counts). Its direction
    is where the edge starts to head: 'l2r' (x = s) when along +x, else 'r2l' (x = -s)."""
    lanes = edge.getLanes()
    shapes = [np.asarray(ln.getShape(), dtype=float) for ln in lanes]
    if len({len(sh) for sh in shapes}) != 1 or len(shapes[0]) < 2:
        return None
    ref = np.mean(shapes, axis=0)
    keep = np.concatenate([[True], np.hypot(*np.diff(ref, axis=0).T) > 1e-9])
    frame = Frenet.of_polyline(ref[keep])
    sign = 1.0 if math.cos(float(frame.theta[0])) >= 0.0 else -1.0
    # Each lane's centre: the mean offset of its vertices from the reference vertices they were
    # averaged into, across the tangent there (x sign, + left).
    th = frame.theta
    centres = np.array([sign * float(np.mean(-(sh[keep, 0] - frame.xy[:, 0]) * np.sin(th)
                                             + (sh[keep, 1] - frame.xy[:, 1]) * np.cos(th))) for sh in shapes])
    seg = Segment(edge_id=edge.getID(), x_start_m=0.0, x_end_m=sign * frame.length_m, lane_centre_y_m=centres,
                  lane_width_m=np.array([ln.getWidth() for ln in lanes]), lane_ids=tuple(ln.getID() for ln in lanes))
    return Carriageway("l2r" if sign > 0 else "r2l", sign, (seg,), frame)
