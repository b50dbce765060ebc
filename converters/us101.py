"""The US-101 road (NGSIM study area) as plain data, placed from the recording's own extents.

Five main lanes throughout; the auxiliary lane between the Ventura on-ramp merge and the
Cahuenga off-ramp diverge; the two ramps as one-lane edges merging into / diverging from the
auxiliary lane. SUMO frame: travel along +x (= NGSIM Local_Y), y up (= -Local_X), metres.
Edges: ``main_in`` (5 lanes) -> ``weave`` (6 lanes, lane 0 = auxiliary) -> ``main_out`` (5),
``on_ramp`` -> ``weave`` lane 0, ``weave`` lane 0 -> ``off_ramp``. Lane centres are the mean
recorded positions of the rows on each lane, per edge; widths follow from the centre spacing.
Junctions have radius 0 and lanes meet square, so a replayed vehicle is never on a junction.
A row's edge and lane are those under its front bumper (where SUMO's moveToXY places it).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from converters.netbuild import ConnectionSpec, EdgeSpec, LaneSpec, NetworkSpec, NodeSpec

MAIN_IN, WEAVE, MAIN_OUT, ON_RAMP, OFF_RAMP = "main_in", "weave", "main_out", "on_ramp", "off_ramp"
EDGES: tuple[str, ...] = (MAIN_IN, WEAVE, MAIN_OUT, ON_RAMP, OFF_RAMP)
N_MAIN = 5  #: main lanes (NGSIM Lane_ID 1 = leftmost .. 5)
AUX, ON, OFF = 6, 7, 8  #: NGSIM Lane_ID of the auxiliary lane and the ramps

#: Zero-radius junctions: lanes end exactly at the merge/diverge points (no junction area a
#: replayed vehicle could be mapped onto).
NETCONVERT_OPTIONS: tuple[str, ...] = ("--default.junctions.radius", "0")

MPH = 0.44704  #: mph -> m/s
FT = 0.3048  #: ft -> m


@dataclass(frozen=True)
class Us101Layout:
    """Where the US-101 lanes are, in the SUMO frame (m). Main lane tuples are indexed by
    Lane_ID - 1 (0 = leftmost); ramp shapes are lane centre lines ordered along travel."""

    x_start_m: float
    x_end_m: float
    main_centre_y_m: tuple[float, ...]
    main_width_m: tuple[float, ...]
    aux_centre_y_m: float
    aux_width_m: float
    merge_x_m: float  #: on-ramp end = auxiliary lane start
    diverge_x_m: float  #: auxiliary lane end = off-ramp start
    on_ramp_shape: tuple[tuple[float, float], ...]
    off_ramp_shape: tuple[tuple[float, float], ...]
    speed_limit_mps: float = 65.0 * MPH  #: posted limit on US-101 (65 mph)
    #: Main lanes before the merge / after the diverge when the recording places them apart
    #: from the weaving section's (None = the same as ``main_centre_y_m`` / ``main_width_m``).
    main_in_centre_y_m: tuple[float, ...] | None = None
    main_in_width_m: tuple[float, ...] | None = None
    main_out_centre_y_m: tuple[float, ...] | None = None
    main_out_width_m: tuple[float, ...] | None = None

    def centres(self, edge: str) -> tuple[float, ...]:
        """Main lane centres (Lane_ID 1..5) on ``edge`` (main_in, weave or main_out), m."""
        c = {MAIN_IN: self.main_in_centre_y_m, MAIN_OUT: self.main_out_centre_y_m}.get(edge)
        return c if c is not None else self.main_centre_y_m

    def widths(self, edge: str) -> tuple[float, ...]:
        """Main lane widths (Lane_ID 1..5) on ``edge``, m."""
        w = {MAIN_IN: self.main_in_width_m, MAIN_OUT: self.main_out_width_m}.get(edge)
        return w if w is not None else self.main_width_m

    def to_meta(self) -> dict[str, Any]:
        d = asdict(self)
        return {k: (None if v is None else np.round(np.asarray(v, dtype=float), 3).tolist()
                    if isinstance(v, tuple) else round(float(v), 3)) for k, v in d.items()}


def default_layout() -> Us101Layout:
    """The study area as documented by NGSIM (≈640 m, 12 ft lanes, Lane 1 centre 6 ft from the
    left edge), with the ramps' ends at our reading of the site map; used by the synthetic
    generator and where a recording does not show a lane."""
    lane_w = 12.0 * FT
    centres = tuple(-(6.0 + 12.0 * k) * FT for k in range(N_MAIN))
    aux_y = -(6.0 + 12.0 * N_MAIN) * FT
    ramp_y = aux_y - 1.2 * lane_w
    merge, diverge, end = 130.0, 420.0, 640.0
    return Us101Layout(
        x_start_m=0.0, x_end_m=end, main_centre_y_m=centres, main_width_m=(lane_w,) * N_MAIN,
        aux_centre_y_m=aux_y, aux_width_m=lane_w, merge_x_m=merge, diverge_x_m=diverge,
        on_ramp_shape=((0.0, ramp_y), (merge - 60.0, aux_y - 0.2 * lane_w), (merge, aux_y)),
        off_ramp_shape=((diverge, aux_y), (diverge + 60.0, aux_y - 0.2 * lane_w), (end, ramp_y)))


def extended(layout: Us101Layout, upstream_m: float, downstream_m: float) -> Us101Layout:
    """The same road lengthened at both ends (straight), so simulated traffic enters formed."""
    on = ((layout.on_ramp_shape[0][0] - upstream_m, layout.on_ramp_shape[0][1]), *layout.on_ramp_shape)
    off = (*layout.off_ramp_shape, (layout.off_ramp_shape[-1][0] + downstream_m,
                                    layout.off_ramp_shape[-1][1]))
    return replace(layout, x_start_m=layout.x_start_m - upstream_m,
                   x_end_m=layout.x_end_m + downstream_m, on_ramp_shape=on, off_ramp_shape=off)


def lane_widths_from_centres(centres: np.ndarray, fallback_m: float) -> np.ndarray:
    """Lane widths whose boundaries put every lane centre exactly at ``centres`` (ordered
    left to right): consecutive widths average to the centre spacing; the one free width is
    chosen to make the widths as equal as possible. Falls back to the mean spacing if that
    gives an implausible lane (< 2.5 m or > 5 m)."""
    s = np.abs(np.diff(centres))
    if len(s) == 0:
        return np.array([fallback_m])
    # w_{k+1} = 2 s_k - w_k  ->  w_k = a_k + (-1)^k w_0
    a = np.zeros(len(centres))
    for k in range(1, len(centres)):
        a[k] = 2.0 * s[k - 1] - a[k - 1]
    sign = np.array([(-1.0) ** k for k in range(len(centres))])
    # minimise variance of a + sign*w0 over w0
    w0 = -np.mean((a - a.mean()) * (sign - sign.mean())) / max(np.var(sign), 1e-12)
    w = a + sign * w0
    if np.all((w >= 2.5) & (w <= 5.0)):
        return w
    return np.full(len(centres), float(np.mean(s)))


def _ramp_shape(x: np.ndarray, y: np.ndarray, x_from: float, x_to: float, end_y: float,
                at_end: bool, bin_m: float = 20.0) -> tuple[tuple[float, float], ...]:
    """A ramp centre line from its rows: mean y per ``bin_m`` bin, joined to the auxiliary lane
    centre (``end_y``) at the merge (``at_end``) or diverge end."""
    edges = np.arange(x_from, x_to + bin_m, bin_m)
    pts: list[tuple[float, float]] = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (x >= lo) & (x < hi)
        if sel.sum() >= 5:
            pts.append((float(np.mean(x[sel])), float(np.mean(y[sel]))))
    if at_end:
        pts = [(x_from, pts[0][1] if pts else end_y)] + [p for p in pts if x_from < p[0] < x_to - 1.0]
        pts.append((x_to, end_y))
    else:
        pts = [(x_from, end_y)] + [p for p in pts if x_from + 1.0 < p[0] < x_to]
        pts.append((x_to, pts[-1][1] if len(pts) > 1 else end_y))
    return tuple(pts)


#: A lane's centre is re-estimated on an edge only from at least this many rows.
MIN_LANE_ROWS = 25


@dataclass(frozen=True)
class LayoutEvidence:
    """How much of the recording the auxiliary lane and each ramp must show before they are
    placed from the data: a real US-101 sample with 11 rows of one vehicle in
    Lane_ID 6 made a 15.9 m auxiliary lane. Below either minimum the documented default
    (``default_layout``: merge at 130 m, diverge at 420 m, aux lane one lane spacing right of
    Lane_ID 5, default ramp shapes) is used for that feature."""

    #: Rows (vehicle-frames at 10 Hz) of the Lane_ID at least (= 10 s of one vehicle's data).
    min_rows: int = 100
    #: Distinct vehicles on the Lane_ID at least (one vehicle's track is not a lane).
    min_vehicles: int = 3


LAYOUT_EVIDENCE = LayoutEvidence()
#: The features placed from data or by default, with their NGSIM Lane_ID.
LAYOUT_FEATURES: dict[str, int] = {"aux_lane": AUX, "on_ramp": ON, "off_ramp": OFF}


def layout_evidence(tracks: pd.DataFrame, evidence: LayoutEvidence = LAYOUT_EVIDENCE) -> dict[str, Any]:
    """Per feature (aux_lane, on_ramp, off_ramp): rows, vehicles and 'data' or 'default', plus
    the minimums (the record that goes into meta.json as ``us101_layout_source``)."""
    lane = tracks["dataset_lane"].to_numpy()
    vid = tracks["vehicle_id"].to_numpy()
    out: dict[str, Any] = {"min_rows": evidence.min_rows, "min_vehicles": evidence.min_vehicles}
    for name, k in LAYOUT_FEATURES.items():
        sel = lane == k
        rows, vehicles = int(sel.sum()), int(len(np.unique(vid[sel])))
        ok = rows >= evidence.min_rows and vehicles >= evidence.min_vehicles
        out[name] = {"lane_id": k, "rows": rows, "vehicles": vehicles, "source": "data" if ok else "default"}
    return out


def layout_from_tracks(tracks: pd.DataFrame, margin_m: float = 5.0,
                       refine_iterations: int = 4,
                       evidence: LayoutEvidence = LAYOUT_EVIDENCE) -> Us101Layout:
    """Place every lane from the recording: lane centres at the mean recorded centre y per
    Lane_ID, then refined per edge (before the merge, weaving section, after the diverge) so
    each centre is the mean of the rows that SUMO maps onto that lane (1-D Lloyd iterations: a
    lane change labelled early or late does not bias the lane; a slight drift of the lanes
    along the 640 m is followed piecewise);
    widths from the centre spacing; x extents and the ramps' ends from where their rows lie.
    The auxiliary lane and each ramp come from the data only with ``evidence`` enough rows
    and vehicles (``layout_evidence``), else from the default layout."""
    src = layout_evidence(tracks, evidence)
    observed = {LAYOUT_FEATURES[n]: src[n]["source"] == "data" for n in LAYOUT_FEATURES}
    layout = _layout_from_lane_ids(tracks, margin_m, observed)
    fx, fy = tracks["front_x_m"].to_numpy(), tracks["front_y_m"].to_numpy()
    y = tracks["y_m"].to_numpy()
    for _ in range(refine_iterations):
        edge, index = assign_lanes(fx, fy, layout)
        lane_id = lane_ids_of(edge, index)
        per_edge: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        aux_y = layout.aux_centre_y_m
        for e in (MAIN_IN, WEAVE, MAIN_OUT):
            centres = list(layout.centres(e))
            on_e = edge == e
            for k in range(1, N_MAIN + 1):
                sel = on_e & (lane_id == k)
                if sel.sum() >= MIN_LANE_ROWS:
                    centres[k - 1] = float(np.mean(y[sel]))
            if e == WEAVE:
                sel = lane_id == AUX
                if observed[AUX] and sel.sum() >= MIN_LANE_ROWS:
                    aux_y = float(np.mean(y[sel]))
                widths = lane_widths_from_centres(np.r_[centres, aux_y], layout.aux_width_m)
                aux_w = float(widths[N_MAIN])
            else:
                widths = lane_widths_from_centres(np.array(centres), float(np.mean(layout.widths(e))))
            per_edge[e] = (tuple(centres), tuple(float(w) for w in widths[:N_MAIN]))
        on = layout.on_ramp_shape[:-1] + ((layout.on_ramp_shape[-1][0], aux_y),)
        off = ((layout.off_ramp_shape[0][0], aux_y),) + layout.off_ramp_shape[1:]
        layout = replace(layout, main_centre_y_m=per_edge[WEAVE][0], main_width_m=per_edge[WEAVE][1],
                         main_in_centre_y_m=per_edge[MAIN_IN][0], main_in_width_m=per_edge[MAIN_IN][1],
                         main_out_centre_y_m=per_edge[MAIN_OUT][0],
                         main_out_width_m=per_edge[MAIN_OUT][1],
                         aux_centre_y_m=aux_y, aux_width_m=aux_w,
                         on_ramp_shape=on, off_ramp_shape=off)
    return layout


def _layout_from_lane_ids(tracks: pd.DataFrame, margin_m: float,
                          observed: dict[int, bool] | None = None) -> Us101Layout:
    """The first placement: lane centres at the mean centre y of each Lane_ID's rows; the
    auxiliary lane and ramps (Lane_ID 6-8) only where ``observed`` (enough evidence), else
    as if they had no rows (the default layout's positions)."""
    base = default_layout()
    lane = tracks["dataset_lane"].to_numpy().copy()
    for k, ok in (observed or {}).items():
        if not ok:
            lane[lane == k] = 0      # not evidence for the placement (the rows stay in the tracks)
    x, y = tracks["x_m"].to_numpy(), tracks["y_m"].to_numpy()
    fx = tracks["front_x_m"].to_numpy()

    def mean_y(k: int, default: float) -> float:
        sel = lane == k
        return float(np.mean(y[sel])) if sel.sum() else default

    centres = np.array([mean_y(k + 1, base.main_centre_y_m[k]) for k in range(N_MAIN)])
    aux_y = mean_y(AUX, centres[-1] - (base.main_centre_y_m[-2] - base.main_centre_y_m[-1]))
    widths = lane_widths_from_centres(np.r_[centres, aux_y], base.aux_width_m)
    x_start = float(min(x.min(), fx.min())) - margin_m
    x_end = float(max(x.max(), fx.max())) + margin_m

    def q(k: int, p: float) -> float | None:
        """Quantile of the front-bumper x of Lane_ID k's rows (edges are assigned by the front)."""
        sel = lane == k
        return float(np.quantile(fx[sel], p)) if sel.sum() else None

    # Where both sides of a boundary are observed it lies between them (robust to a few early
    # or late labels); where only the auxiliary lane is, it spans all of its rows.
    on_hi, off_lo = q(ON, 0.99), q(OFF, 0.01)
    aux_lo = q(AUX, 0.01 if on_hi is not None else 0.0)
    aux_hi = q(AUX, 0.99 if off_lo is not None else 1.0)
    merge = 0.5 * (on_hi + aux_lo) if on_hi is not None and aux_lo is not None else (
        on_hi if on_hi is not None else aux_lo - 0.1 if aux_lo is not None else base.merge_x_m)
    diverge = 0.5 * (aux_hi + off_lo) if aux_hi is not None and off_lo is not None else (
        off_lo if off_lo is not None else aux_hi + 0.1 if aux_hi is not None else base.diverge_x_m)
    merge = float(np.clip(merge, x_start + 1.0, x_end - 3.0))
    diverge = float(np.clip(diverge, merge + 1.0, x_end - 1.0))
    sel_on, sel_off = lane == ON, lane == OFF
    on_start = float(min(x[sel_on].min(), fx[sel_on].min()) - margin_m) if sel_on.any() else x_start
    off_end = float(max(x[sel_off].max(), fx[sel_off].max()) + margin_m) if sel_off.any() else x_end
    on_start, off_end = min(on_start, merge - 20.0), max(off_end, diverge + 20.0)
    ramp_default = aux_y - (base.aux_centre_y_m - base.on_ramp_shape[0][1])
    on_shape = _ramp_shape(x[sel_on], y[sel_on], on_start, merge, aux_y, at_end=True) if sel_on.any() \
        else ((on_start, ramp_default), (merge, aux_y))
    off_shape = _ramp_shape(x[sel_off], y[sel_off], diverge, off_end, aux_y, at_end=False) \
        if sel_off.any() else ((diverge, aux_y), (off_end, ramp_default))
    return Us101Layout(x_start_m=x_start, x_end_m=x_end,
                       main_centre_y_m=tuple(float(c) for c in centres),
                       main_width_m=tuple(float(w) for w in widths[:N_MAIN]),
                       aux_centre_y_m=float(aux_y), aux_width_m=float(widths[N_MAIN]),
                       merge_x_m=merge, diverge_x_m=diverge,
                       on_ramp_shape=on_shape, off_ramp_shape=off_shape,
                       speed_limit_mps=base.speed_limit_mps)


def _edge_centre_y(centres: list[float], widths: list[float]) -> float:
    """y of the middle of a carriageway whose lane centres/widths are listed left to right."""
    left = centres[0] + widths[0] / 2.0
    right = centres[-1] - widths[-1] / 2.0
    return 0.5 * (left + right)


#: Ramps meet the auxiliary lane with a short straight piece parallel to it, so netconvert cuts
#: every lane square at the merge/diverge point (an angled ramp end makes a slanted junction).
RAMP_LEAD_M = 5.0


def _with_lead(shape: tuple[tuple[float, float], ...], at_end: bool) -> tuple[tuple[float, float], ...]:
    pts = list(shape)
    if at_end:
        (xe, ye) = pts[-1]
        body = [p for p in pts[:-1] if p[0] < xe - RAMP_LEAD_M - 1.0]
        return tuple(body + [(xe - RAMP_LEAD_M, ye), (xe, ye)])
    (xs, ys) = pts[0]
    body = [p for p in pts[1:] if p[0] > xs + RAMP_LEAD_M + 1.0]
    return tuple([(xs, ys), (xs + RAMP_LEAD_M, ys)] + body)


def network_spec(layout: Us101Layout) -> NetworkSpec:
    """The plain-XML description of the road (nodes, edges with per-lane widths, connections)."""
    L = replace(layout, on_ramp_shape=_with_lead(layout.on_ramp_shape, at_end=True),
                off_ramp_shape=_with_lead(layout.off_ramp_shape, at_end=False))
    main_c, main_w = list(L.main_centre_y_m), list(L.main_width_m)
    y_in = _edge_centre_y(list(L.centres(MAIN_IN)), list(L.widths(MAIN_IN)))
    y_out = _edge_centre_y(list(L.centres(MAIN_OUT)), list(L.widths(MAIN_OUT)))
    y_weave = _edge_centre_y(main_c + [L.aux_centre_y_m], main_w + [L.aux_width_m])
    v = L.speed_limit_mps

    def lanes(edge: str) -> tuple[LaneSpec, ...]:
        return tuple(LaneSpec(w) for w in reversed(L.widths(edge)))  # index 0 = rightmost

    weave_lanes = (LaneSpec(L.aux_width_m), *lanes(WEAVE))
    ramp_lane = (LaneSpec(L.aux_width_m),)
    nodes = (
        NodeSpec("start", L.x_start_m, y_in, type="dead_end"),
        NodeSpec("merge", L.merge_x_m, y_weave),
        NodeSpec("diverge", L.diverge_x_m, y_weave),
        NodeSpec("end", L.x_end_m, y_out, type="dead_end"),
        NodeSpec("ramp_start", *L.on_ramp_shape[0], type="dead_end"),
        NodeSpec("ramp_end", *L.off_ramp_shape[-1], type="dead_end"),
    )
    edges = (
        EdgeSpec(MAIN_IN, "start", "merge", lanes(MAIN_IN), v,
                 shape=((L.x_start_m, y_in), (L.merge_x_m, y_in)), name="US-101"),
        EdgeSpec(WEAVE, "merge", "diverge", weave_lanes, v,
                 shape=((L.merge_x_m, y_weave), (L.diverge_x_m, y_weave)), name="US-101"),
        EdgeSpec(MAIN_OUT, "diverge", "end", lanes(MAIN_OUT), v,
                 shape=((L.diverge_x_m, y_out), (L.x_end_m, y_out)), name="US-101"),
        EdgeSpec(ON_RAMP, "ramp_start", "merge", ramp_lane, v, shape=L.on_ramp_shape,
                 name="Ventura Blvd on-ramp"),
        EdgeSpec(OFF_RAMP, "diverge", "ramp_end", ramp_lane, v, shape=L.off_ramp_shape,
                 name="Cahuenga Blvd off-ramp"),
    )
    cons = [ConnectionSpec(MAIN_IN, WEAVE, i, i + 1) for i in range(N_MAIN)]
    cons += [ConnectionSpec(WEAVE, MAIN_OUT, i + 1, i) for i in range(N_MAIN)]
    cons += [ConnectionSpec(ON_RAMP, WEAVE, 0, 0), ConnectionSpec(WEAVE, OFF_RAMP, 0, 0)]
    return NetworkSpec(nodes=nodes, edges=edges, connections=tuple(cons),
                       extra_options=NETCONVERT_OPTIONS)


def sumo_lane_of(edge: str, lane_id: int) -> int:
    """SUMO lane index on ``edge`` of NGSIM Lane_ID ``lane_id`` (0 = rightmost)."""
    if edge in (ON_RAMP, OFF_RAMP):
        return 0
    if edge == WEAVE:
        return 0 if lane_id == AUX else N_MAIN + 1 - lane_id
    return N_MAIN - lane_id


def lane_id_of(edge: str, index: int) -> int:
    """NGSIM Lane_ID of SUMO lane ``index`` on ``edge`` (inverse of :func:`sumo_lane_of`)."""
    if edge == ON_RAMP:
        return ON
    if edge == OFF_RAMP:
        return OFF
    if edge == WEAVE:
        return AUX if index == 0 else N_MAIN + 1 - index
    return N_MAIN - index


def lane_ids_of(edges: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Vectorised :func:`lane_id_of`."""
    edges = np.asarray(edges)
    index = np.asarray(index, dtype=np.int64)
    out = np.where(edges == WEAVE, np.where(index == 0, AUX, N_MAIN + 1 - index), N_MAIN - index)
    out = np.where(edges == ON_RAMP, ON, out)
    return np.where(edges == OFF_RAMP, OFF, out).astype(np.int64)


def lane_centre_y(layout: Us101Layout, lane_id: int, x_m: np.ndarray) -> np.ndarray:
    """Centre y (m) of NGSIM lane ``lane_id`` at each x of ``x_m`` in this layout."""
    x = np.asarray(x_m, dtype=float)
    if lane_id == AUX:
        return np.full(len(x), layout.aux_centre_y_m)
    if lane_id in (ON, OFF):
        return _ramp_y(layout.on_ramp_shape if lane_id == ON else layout.off_ramp_shape, x)
    k = lane_id - 1
    return np.where(x < layout.merge_x_m, layout.centres(MAIN_IN)[k],
                    np.where(x < layout.diverge_x_m, layout.centres(WEAVE)[k],
                             layout.centres(MAIN_OUT)[k]))


def _ramp_y(shape: tuple[tuple[float, float], ...], x: np.ndarray) -> np.ndarray:
    xs, ys = np.array([p[0] for p in shape]), np.array([p[1] for p in shape])
    return np.interp(x, xs, ys)


def assign_lanes(x_m: np.ndarray, y_m: np.ndarray, layout: Us101Layout) -> tuple[np.ndarray, np.ndarray]:
    """SUMO (edge id, lane index) of each point: the edge by x, the lane whose centre line is
    laterally nearest (as SUMO maps a position to a lane)."""
    L = layout
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    n = len(x)
    edge = np.empty(n, dtype=object)
    index = np.zeros(n, dtype=np.int64)
    up, mid = x < L.merge_x_m, (x >= L.merge_x_m) & (x < L.diverge_x_m)
    down = x >= L.diverge_x_m
    # weave: aux + main lanes (SUMO index order: rightmost first)
    weave_c = np.r_[L.aux_centre_y_m, np.array(L.centres(WEAVE))[::-1]]
    d = np.abs(y[mid, None] - weave_c[None, :])
    edge[mid] = WEAVE
    index[mid] = d.argmin(axis=1)
    for sel, ramp, ramp_shape, main_edge in ((up, ON_RAMP, L.on_ramp_shape, MAIN_IN),
                                             (down, OFF_RAMP, L.off_ramp_shape, MAIN_OUT)):
        main_c = np.array(L.centres(main_edge))[::-1]
        dm = np.abs(y[sel, None] - main_c[None, :])
        k = dm.argmin(axis=1)
        xs = x[sel]
        on_ramp_x = (xs >= ramp_shape[0][0]) & (xs <= ramp_shape[-1][0])
        dr = np.where(on_ramp_x, np.abs(y[sel] - _ramp_y(ramp_shape, xs)), np.inf)
        is_ramp = dr < dm[np.arange(len(k)), k]
        edge[sel] = np.where(is_ramp, ramp, main_edge)
        index[sel] = np.where(is_ramp, 0, k)
    return edge.astype(str), index


#: A row whose front-bumper centre lies farther than this outside every lane (beyond the lane's
#: edge, laterally) has drifted off the road: its vehicle is dropped, not the conversion, m.
DRIFT_MARGIN_M = 0.5


def off_every_lane(x_m: np.ndarray, y_m: np.ndarray, layout: Us101Layout,
                   margin_m: float = DRIFT_MARGIN_M) -> np.ndarray:
    """True for each point whose nearest lane (``assign_lanes``) is still more than half its
    width + ``margin_m`` away laterally: a position off every lane (NGSIM Local_X drift)."""
    x, y = np.asarray(x_m, float), np.asarray(y_m, float)
    edge, index = assign_lanes(x, y, layout)
    lane_id = lane_ids_of(edge, index)
    off = np.zeros(len(x), dtype=bool)
    for k in np.unique(lane_id):
        sel = lane_id == k
        centre = lane_centre_y(layout, int(k), x[sel])
        if k in (AUX, ON, OFF):
            half = np.full(int(sel.sum()), layout.aux_width_m / 2.0)
        else:
            xs = x[sel]
            w = [layout.widths(e)[int(k) - 1] for e in (MAIN_IN, WEAVE, MAIN_OUT)]
            half = np.where(xs < layout.merge_x_m, w[0], np.where(xs < layout.diverge_x_m, w[1], w[2])) / 2.0
        off[sel] = np.abs(y[sel] - centre) > half + margin_m
    return off
