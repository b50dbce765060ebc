"""Oriented-box overlap against an exact polygon-clipping reference, and collision classes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sil_sumo.sim.collision import (
    CUT_IN,
    INTO_LEADER,
    KINDS,
    OTHER,
    OTHER_CUT_IN,
    REAR_ENDED,
    SIDE_SWIPE_AV_LC,
    SIDE_SWIPE_OTHER_LC,
    Box,
    CollisionParams,
    classify,
    overlaps,
)


def clip_area(p: np.ndarray, q: np.ndarray) -> float:
    """Area of the intersection of two convex CCW polygons (Sutherland-Hodgman)."""
    out = [tuple(v) for v in p]
    for i in range(len(q)):
        a, b = q[i], q[(i + 1) % len(q)]
        inp, out = out, []
        if not inp:
            break
        def inside(v) -> bool:
            return (b[0] - a[0]) * (v[1] - a[1]) - (b[1] - a[1]) * (v[0] - a[0]) >= 0
        def cut(v, w):
            x1, y1, x2, y2 = a[0], a[1], b[0], b[1]
            x3, y3, x4, y4 = v[0], v[1], w[0], w[1]
            den = (x1 - x2) * (y3 - y4) - (y1 - y2) * (x3 - x4)
            t = ((x1 - x3) * (y3 - y4) - (y1 - y3) * (x3 - x4)) / den
            return (x1 + t * (x2 - x1), y1 + t * (y2 - y1))
        for j in range(len(inp)):
            cur, prev = inp[j], inp[j - 1]
            if inside(cur):
                if not inside(prev):
                    out.append(cut(prev, cur))
                out.append(cur)
            elif inside(prev):
                out.append(cut(prev, cur))
    if len(out) < 3:
        return 0.0
    xs, ys = np.array(out).T
    return 0.5 * abs(float(np.dot(xs, np.roll(ys, -1)) - np.dot(ys, np.roll(xs, -1))))


def test_corners_are_ccw_and_sized() -> None:
    b = Box([10.0], [5.0], [90.0], [4.0], [2.0])
    c = b.corners()[0]
    assert np.allclose(c, [[12, 6], [8, 6], [8, 4], [12, 4]])  # heading +x: front-left is +y


def test_overlaps_matches_polygon_clipping_on_rotated_boxes() -> None:
    rng = np.random.default_rng(7)
    n = 4000
    others = Box(rng.uniform(-8, 8, n), rng.uniform(-5, 5, n), rng.uniform(0, 360, n),
                 rng.uniform(2, 14, n), rng.uniform(1.2, 2.8, n))
    checked = 0
    for eh in (90.0, 270.0, 17.0):
        ego = Box([0.3], [-0.2], [eh], [4.5], [1.9])
        got = overlaps(ego, others)
        ce = ego.corners()[0]
        co = others.corners()
        for i in range(n):
            area = clip_area(ce, co[i])
            if 0.0 < area < 1e-6:
                continue  # grazing contact: either answer is within rounding
            assert got[i] == (area > 0.0), (eh, i, area)
            checked += 1
        # One at a time (the scalar path for few pre-filter survivors) gives the same answers.
        single = [overlaps(ego, Box(*(a[i:i + 1] for a in (others.x_m, others.y_m,
                                                          others.heading_deg, others.length_m,
                                                          others.width_m))))[0]
                  for i in range(400)]
        assert single == got[:400].tolist()
    assert checked > 0.99 * 3 * n
    assert 0.1 * n < got.sum() < 0.9 * n  # the sample exercises both answers


def test_touching_boxes_do_not_overlap() -> None:
    ego = (0.0, 0.0, 90.0, 4.0, 2.0)
    # Edge to edge behind, beside, corner to corner, and a 45-degree box whose corner touches.
    d45 = 2.0 + math.sqrt(2.0)  # half length 2 + corner of a 2x2 box rotated 45 deg
    touching = Box([-4.0, 0.0, 4.0, d45], [0.0, 2.0, 2.0, 0.0], [90.0, 90.0, 90.0, 45.0],
                   [4.0, 4.0, 4.0, 2.0], [2.0, 2.0, 2.0, 2.0])
    assert not overlaps(ego, touching).any()
    nudged = Box(touching.x_m * 0.999, touching.y_m * 0.999, touching.heading_deg,
                 touching.length_m, touching.width_m)
    assert overlaps(ego, nudged).all()
    # North-south headings (0/180) with cos/sin rounding, edges touching exactly.
    assert not overlaps((0.0, 0.0, 0.0, 4.0, 2.0), Box([0.0], [4.0], [180.0], [4.0], [2.0])).any()


def test_prefilter_and_empty() -> None:
    assert overlaps((0, 0, 90, 4.5, 1.9), Box([], [], [], [], [])).shape == (0,)
    far = Box([100.0, -50.0], [0.0, 3.0], [90.0, 90.0], [4.5, 4.5], [1.9, 1.9])
    assert not overlaps((0, 0, 90, 4.5, 1.9), far).any()
    with pytest.raises(ValueError, match="y_m"):
        Box([0.0, 1.0], [0.0], [0.0, 0.0], [1.0, 1.0], [1.0, 1.0])


def test_from_front_matches_sumo_front_bumper() -> None:
    b = Box.from_front([10.0, 0.0], [0.0, -3.0], [90.0, 180.0], [4.0, 6.0], [2.0, 2.0])
    assert np.allclose(b.x_m, [8.0, 0.0]) and np.allclose(b.y_m, [0.0, 0.0])


# --- classification ---------------------------------------------------------------------------
# The AV at the origin; the scenes are built for heading 90 (east, +y left) and mirrored for 270
# (west, -y left): (ds, dy) in the AV frame -> SUMO (x, y).

def at(heading: float, ds: float, dy: float, length: float = 4.5, width: float = 1.9,
       other_heading_offset: float = 0.0) -> tuple[float, float, float, float, float]:
    h = math.radians(heading)
    ux, uy = math.sin(h), math.cos(h)
    return (ds * ux - dy * uy, ds * uy + dy * ux, heading + other_heading_offset, length, width)


CASES = {
    # name: (other ds, dy, v_av, v_other, lat_av, lat_other, av_changing, t_lc, replayed, kind, fault)
    "rear_ended": (-4.4, 0.2, 25.0, 30.0, 0.0, 0.0, False, None, True, REAR_ENDED, False),
    "into_leader": (4.4, -0.1, 30.0, 22.0, 0.0, 0.0, False, 20.0, True, INTO_LEADER, True),
    "av_lc_left": (1.0, 1.8, 30.0, 30.0, 0.8, 0.0, True, None, True, SIDE_SWIPE_AV_LC, True),
    "av_lc_right": (-1.5, -1.8, 30.0, 30.0, -0.8, 0.0, True, None, True, SIDE_SWIPE_AV_LC, True),
    "other_lc": (0.5, 1.8, 30.0, 30.0, 0.0, -0.9, False, None, True, SIDE_SWIPE_OTHER_LC, False),
    "other_lc_faster_than_av": (0.5, -1.8, 30.0, 30.0, -0.1, 0.9, True, None, True,
                                SIDE_SWIPE_OTHER_LC, False),
    "cut_in_after_lc": (-4.3, 0.3, 25.0, 33.0, 0.0, 0.0, False, 1.2, True, CUT_IN, True),
    "cut_in_mid_lc": (-4.3, 0.9, 25.0, 33.0, 0.7, 0.0, True, None, True, CUT_IN, True),
    "rear_ended_mid_lc_away": (-4.3, -0.9, 25.0, 33.0, 0.7, 0.0, True, None, True,
                               REAR_ENDED, False),
    "other_cut_in_ahead": (4.3, 0.6, 30.0, 28.0, 0.0, -0.8, False, None, True, OTHER_CUT_IN, False),
    "other_side_no_motion": (0.0, 1.85, 30.0, 30.0, 0.0, 0.0, False, None, True, OTHER, False),
    "other_behind_slower": (-4.4, 0.0, 30.0, 20.0, 0.0, 0.0, False, None, True, OTHER, False),
}


@pytest.mark.parametrize("heading", [90.0, 270.0, 0.0, 123.0])
@pytest.mark.parametrize("name", list(CASES))
def test_each_collision_class(name: str, heading: float) -> None:
    ds, dy, ve, vo, late, lato, chg, tlc, rep, kind, fault = CASES[name]
    ego = (0.0, 0.0, heading, 4.5, 1.9)
    other = at(heading, ds, dy)
    assert overlaps(ego, Box(*[[v] for v in other]))[0], "the scene must be a collision"
    rec = classify(ego, ve, late, chg, tlc, other, vo, lato, rep, other_id="veh7", time_s=3.2)
    assert (rec.kind, rec.at_fault) == (kind, fault)
    assert rec.kind in KINDS
    assert rec.ds_m == pytest.approx(ds) and rec.dy_m == pytest.approx(dy)
    assert rec.contact == ("lateral" if kind in (SIDE_SWIPE_AV_LC, SIDE_SWIPE_OTHER_LC)
                           or name == "other_side_no_motion" else "longitudinal")
    row = rec.as_dict()
    assert row["other_id"] == "veh7" and row["time_s"] == 3.2 and row["kind"] == kind


def test_cut_in_window_boundary_and_params() -> None:
    ego = (0.0, 0.0, 90.0, 4.5, 1.9)
    other = at(90.0, -4.4, 0.0)
    prm = CollisionParams(cut_in_window_s=2.0)
    assert classify(ego, 25, 0, False, 2.0, other, 30, 0, True, prm).kind == CUT_IN
    assert classify(ego, 25, 0, False, np.nextafter(2.0, 3.0), other, 30, 0, True, prm).kind \
        == REAR_ENDED
    assert classify(ego, 25, 0, False, math.inf, other, 30, 0, True, prm).kind == REAR_ENDED


def test_brake_check_of_a_reactive_follower_is_at_fault() -> None:
    ego = (0.0, 0.0, 90.0, 4.5, 1.9)
    other = at(90.0, -4.4, 0.0)
    hard = classify(ego, 20, 0, False, None, other, 28, 0, False, ego_accel_mps2=-7.0)
    assert (hard.kind, hard.at_fault) == (REAR_ENDED, True)
    replayed = classify(ego, 20, 0, False, None, other, 28, 0, True, ego_accel_mps2=-7.0)
    assert (replayed.kind, replayed.at_fault) == (REAR_ENDED, False)
    gentle = classify(ego, 20, 0, False, None, other, 28, 0, False, ego_accel_mps2=-2.0)
    assert not gentle.at_fault


def test_geometry_of_record() -> None:
    ego = (0.0, 0.0, 90.0, 4.5, 1.9)
    rec = classify(ego, 30, 0, False, None, at(90.0, 4.0, 0.5), 20, 0, True)
    assert rec.longitudinal_overlap_m == pytest.approx(0.5)
    assert rec.lateral_overlap_m == pytest.approx(1.4)
    assert rec.closing_speed_mps == pytest.approx(10.0)
    # A vehicle at 60 degrees to the AV contributes half its speed along the AV's heading.
    skew = classify(ego, 30, 0, False, None, at(90.0, 4.0, 0.0, other_heading_offset=60.0), 20,
                    0, True)
    assert skew.other_speed_mps == pytest.approx(10.0)


def test_array_form_equals_box_form() -> None:
    rng = np.random.default_rng(3)
    n = 200
    cols = (rng.uniform(-6, 6, n), rng.uniform(-3, 3, n), rng.uniform(0, 360, n),
            rng.uniform(3, 10, n), rng.uniform(1.5, 2.5, n))
    ego = (0.0, 0.0, 270.0, 4.5, 1.9)
    assert (overlaps(ego, *cols) == overlaps(ego, Box(*cols))).all()
    with pytest.raises(TypeError, match="five arrays"):
        overlaps(ego, cols[0])


def test_overlap_is_symmetric() -> None:
    rng = np.random.default_rng(11)
    n = 300
    a = Box(rng.uniform(-5, 5, n), rng.uniform(-3, 3, n), rng.uniform(0, 360, n),
            rng.uniform(3, 12, n), rng.uniform(1.5, 2.6, n))
    ego = (0.5, 0.1, 200.0, 4.5, 1.9)
    fwd = overlaps(ego, a)
    back = [overlaps((a.x_m[i], a.y_m[i], a.heading_deg[i], a.length_m[i], a.width_m[i]),
                     Box(*[[v] for v in ego]))[0] for i in range(n)]
    assert fwd.tolist() == back


def test_follower_in_the_origin_lane_of_an_escaping_av_is_a_rear_end():
    # The AV has just begun to move right (lane change), the follower is straight behind it in
    # the origin lane and hits its rear: a rear-end, not the AV's cut-in.
    from sil_sumo.sim.collision import REAR_ENDED, classify
    rec = classify(ego=(0.0, 0.0, 90.0, 4.5, 1.9), ego_speed_mps=20.0, ego_lateral_speed_mps=-0.4,
                   ego_changing_lanes=True, time_since_lane_change_s=None,
                   other=(-4.4, -0.05, 90.0, 4.5, 1.9), other_speed_mps=28.0, other_lateral_speed_mps=0.0,
                   other_replayed=True)
    assert rec.kind == REAR_ENDED and not rec.at_fault


@pytest.mark.parametrize("heading", [90.0, 270.0])
def test_a_car_that_jumped_past_the_av_centre_in_one_step_came_from_its_side(heading: float) -> None:
    """SUMO moved a car from 2.8 m left of the AV to 1.0 m right of it in one 0.1 s step (a lane
    change with its lateral offset kept; ngsim_us101 reactive s0/e32): it cut in, from the left."""
    ego = (0.0, 0.0, heading, 4.5, 1.9)
    other = at(heading, 4.6, -1.04, length=5.3, width=1.8)
    rec = classify(ego, 19.7, 0.0, False, None, other, 20.2, -38.3, False, step_s=0.1)
    assert (rec.kind, rec.at_fault) == (OTHER_CUT_IN, False)
    assert rec.other_lateral_toward_mps == pytest.approx(38.3)
    # Judged by where it is now, it would be moving away, and the contact the AV's fault.
    now = classify(ego, 19.7, 0.0, False, None, other, 20.2, -38.3, False)
    assert (now.kind, now.at_fault) == (INTO_LEADER, True)
