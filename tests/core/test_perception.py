"""Perception on hand-built scenes: every sector, velocity class, threshold boundary, direction."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sil_sumo.core.params import KMH, PerceptionParams
from sil_sumo.core.perception import (
    FEATURE_NAMES,
    FEATURE_NAMES_WITH_SPEEDS,
    Ego,
    FeatureScale,
    Neighbours,
    front_to_centre,
    identical,
    neighbours_from_frame,
    perceive,
    perceive_fleet,
)
from sil_sumo.core.predicates import GAP, INDEX, PREDICATES, SECTORS

L_AV, W_AV = 4.5, 1.9
EGO = Ego(speed_mps=30.0, length_m=L_AV, width_m=W_AV, left_valid=True, right_valid=True)
# Exactly representable thresholds so the boundary tests compare exact values.
EXACT = PerceptionParams(velocity_threshold_mps=1.5, safe_distance_m=15.0, radar_range_m=100.0,
                         side_buffer_m=5.0, empty_distance_m=250.0)


def scene(rows: list[tuple[float, float, int, float, float]]) -> Neighbours:
    """Neighbours from (ds, dy, rel_lane, speed, length) rows; width 1.9 m."""
    if not rows:
        return Neighbours.empty()
    a = np.array(rows, dtype=float)
    return Neighbours(a[:, 0], a[:, 1], a[:, 2].astype(int), a[:, 3], a[:, 4],
                      np.full(len(rows), 1.9), ids=tuple(f"v{i}" for i in range(len(rows))))


def sector_of(p, i: int) -> list[str]:
    return [s for k, s in enumerate(SECTORS) if p.index[k] == i]


# One vehicle per sector (ds, dy, rel_lane), lengths 4.5 m.
ONE_PER_SECTOR = {
    "front": (30.0, 0.0, 0), "frontRight": (30.0, -3.5, -1), "right": (1.0, -3.5, -1),
    "backRight": (-30.0, -3.5, -1), "back": (-30.0, 0.0, 0), "backLeft": (-30.0, 3.5, 1),
    "left": (-2.0, 3.5, 1), "frontLeft": (30.0, 3.5, 1),
}


#: The adjacent-lane gap a vehicle alone in each sector makes unsafe (at 30 m/s, equal speeds:
#: the diagonal ones are 25.5 m away > 6 + 0.5 s * 30 m/s = 21 m needed; alongside overlaps).
UNSAFE_GAP = {"right": "frontRightGap_isSafe", "left": "backLeftGap_isSafe"}


@pytest.mark.parametrize("sector", SECTORS)
def test_each_sector_alone(sector: str) -> None:
    ds, dy, rl = ONE_PER_SECTOR[sector]
    p = perceive(EGO, scene([(ds, dy, rl, 30.0, 4.5)]), EXACT)
    assert sector_of(p, 0) == [sector]
    gaps = [g for g in GAP if g != UNSAFE_GAP.get(sector)] + ["backGap_isSafe"]
    assert p.true_predicates() == tuple(sorted(
        [f"{sector}_isBusy", "right_isValid", "left_isValid", f"{sector}Vel_isEqual",
         "backDist_isSafe", "frontDist_isSafe", *gaps], key=INDEX.__getitem__))
    k = SECTORS.index(sector)
    assert p.gap_m[k] == pytest.approx(abs(ds) - 4.5)
    assert p.ds_m[k] == ds and p.dy_m[k] == dy and p.speed_mps[k] == 30.0
    assert p.vehicle_id(sector) == "v0"
    assert p.describe() == f"{sector}: v0 gap {abs(ds) - 4.5:.1f} m, dv +0.0 m/s"


def test_all_sectors_together_and_empty_values() -> None:
    rows = [(*ONE_PER_SECTOR[s], 20.0 + i, 4.5) for i, s in enumerate(SECTORS)]
    p = perceive(EGO, scene(rows), EXACT)
    assert p.present.all()
    assert p.index.tolist() == list(range(8))
    assert np.allclose(p.rel_speed_mps, np.arange(8) - 10.0)
    p0 = perceive(EGO, scene([]), EXACT)
    assert not p0.present.any() and (p0.index == -1).all()
    assert (p0.gap_m == 250.0).all() and (p0.rel_speed_mps == 0).all()
    assert np.isnan(p0.ds_m).all() and np.isnan(p0.speed_mps).all()
    assert p0.true_predicates() == ("right_isValid", "left_isValid", "backDist_isSafe",
                                    "frontDist_isSafe", *GAP, "backGap_isSafe")
    assert p0.describe() == "no vehicle in any sector"
    assert p0.front_gap_m == 250.0 and p0.back_gap_m == 250.0 and np.isnan(p0.front_speed_mps)


def test_same_lane_zero_offset_is_back_and_adjacent_zero_offset_is_alongside() -> None:
    p = perceive(EGO, scene([(0.0, 0.0, 0, 30.0, 4.5), (0.0, -3.5, -1, 30.0, 4.5)]), EXACT)
    assert sector_of(p, 0) == ["back"] and sector_of(p, 1) == ["right"]
    assert p.gap_m[SECTORS.index("back")] == -4.5  # bodies overlap completely


@pytest.mark.parametrize("dv,cls", [
    (1.5, "isEqual"), (-1.5, "isEqual"), (0.0, "isEqual"),
    (np.nextafter(1.5, 2.0), "isBigger"), (np.nextafter(-1.5, -2.0), "isLower"),
    (10.0, "isBigger"), (-10.0, "isLower"),
])
@pytest.mark.parametrize("sector", SECTORS)
def test_velocity_classes_and_eta_boundary(sector: str, dv: float, cls: str) -> None:
    ego = Ego(0.0, L_AV, W_AV, True, True)  # v_AV = 0 so v_TV - v_AV == dv exactly
    ds, dy, rl = ONE_PER_SECTOR[sector]
    p = perceive(ego, scene([(ds, dy, rl, dv, 4.5)]), EXACT)
    classes = {c: p[f"{sector}Vel_{c}"] for c in ("isBigger", "isEqual", "isLower")}
    assert classes == {c: c == cls for c in classes}
    others = [n for n in PREDICATES if "Vel_" in n and not n.startswith(sector + "Vel")]
    assert not any(p[n] for n in others)


def test_default_eta_is_5_kmh() -> None:
    ego = Ego(0.0, L_AV, W_AV, True, True)
    eta = 5.0 * KMH
    assert perceive(ego, scene([(30.0, 0.0, 0, eta, 4.5)]))["frontVel_isEqual"]
    assert perceive(ego, scene([(30.0, 0.0, 0, eta * 1.001, 4.5)]))["frontVel_isBigger"]
    assert perceive(ego, scene([(30.0, 0.0, 0, -eta * 1.001, 4.5)]))["frontVel_isLower"]


@pytest.mark.parametrize("side", ["front", "back"])
def test_safe_distance_boundary(side: str) -> None:
    sign = 1.0 if side == "front" else -1.0
    name = f"{side}Dist_isSafe"
    at_c = perceive(EGO, scene([(sign * (15.0 + 4.5), 0.0, 0, 30.0, 4.5)]), EXACT)
    assert at_c.gap_m[SECTORS.index(side)] == 15.0 and not at_c[name]
    above = perceive(EGO, scene([(sign * np.nextafter(19.5, 99.0), 0.0, 0, 30.0, 4.5)]), EXACT)
    assert above[name]
    close = perceive(EGO, scene([(sign * 6.0, 0.0, 0, 30.0, 4.5)]), EXACT)
    assert not close[name]
    # A vehicle beside the AV never decides the front/back distance.
    beside = perceive(EGO, scene([(sign * 6.0, 3.5, 1, 30.0, 4.5)]), EXACT)
    assert beside[name]


@pytest.mark.parametrize("ds,rl,sector", [
    (104.5, 0, "front"), (-104.5, 0, "back"), (104.5, 1, "frontLeft"), (-104.5, -1, "backRight"),
])
def test_radar_range_boundary(ds: float, rl: int, sector: str) -> None:
    dy = 3.5 * rl
    at = perceive(EGO, scene([(ds, dy, rl, 30.0, 4.5)]), EXACT)
    assert at.gap_m[SECTORS.index(sector)] == 100.0 and sector_of(at, 0) == [sector]
    beyond = perceive(EGO, scene([(np.nextafter(ds, 2 * ds), dy, rl, 30.0, 4.5)]), EXACT)
    assert not beyond.present.any()


@pytest.mark.parametrize("rl,along,ahead,behind", [(1, "left", "frontLeft", "backLeft"),
                                                  (-1, "right", "frontRight", "backRight")])
def test_side_buffer_boundary(rl: int, along: str, ahead: str, behind: str) -> None:
    dy = 3.5 * rl
    edge = 5.0 + 4.5  # gap of exactly B = 5 m
    for sign, outside in ((1.0, ahead), (-1.0, behind)):
        at = perceive(EGO, scene([(sign * edge, dy, rl, 30.0, 4.5)]), EXACT)
        assert sector_of(at, 0) == [outside]
        inside = perceive(EGO, scene([(sign * np.nextafter(edge, 0.0), dy, rl, 30.0, 4.5)]), EXACT)
        assert sector_of(inside, 0) == [along]


def test_same_lane_ignores_side_buffer() -> None:
    p = perceive(EGO, scene([(5.0, 0.0, 0, 30.0, 4.5), (-5.0, 0.0, 0, 30.0, 4.5)]), EXACT)
    assert sector_of(p, 0) == ["front"] and sector_of(p, 1) == ["back"]
    assert p.front_gap_m == 0.5 and p.back_gap_m == 0.5


def test_nearest_wins() -> None:
    rows = [(60.0, 0.0, 0, 30.0, 4.5), (25.0, 0.0, 0, 20.0, 4.5), (40.0, 0.0, 0, 30.0, 4.5),
            (-50.0, 0.0, 0, 30.0, 4.5), (-12.0, 0.0, 0, 40.0, 4.5),
            # a 40 m road train whose centre is farther behind (28 m vs 12 m) but whose gap is
            # smaller (28 - 22.25 = 5.75 m vs 12 - 4.5 = 7.5 m): the gap decides.
            (-28.0, 0.0, 0, 30.0, 40.0)]
    p = perceive(EGO, scene(rows), EXACT)
    assert p.index[SECTORS.index("front")] == 1
    assert p.index[SECTORS.index("back")] == 5
    assert p.back_gap_m == pytest.approx(5.75)
    # Alongside: smallest |ds| wins even when another vehicle's (negative) gap is smaller.
    side = [(3.0, 3.5, 1, 30.0, 4.5), (-4.0, 3.5, 1, 30.0, 16.0)]
    ps = perceive(EGO, scene(side), EXACT)
    assert ps.index[SECTORS.index("left")] == 0
    assert ps.gap_m[SECTORS.index("left")] == pytest.approx(3.0 - 4.5)


@pytest.mark.parametrize("left_valid,right_valid", [(False, True), (True, False), (False, False)])
def test_invalid_side_is_never_busy(left_valid: bool, right_valid: bool) -> None:
    rows = [(*ONE_PER_SECTOR[s], 30.0, 4.5) for s in SECTORS]
    ego = Ego(30.0, L_AV, W_AV, left_valid, right_valid)
    p = perceive(ego, scene(rows), EXACT)
    for s in SECTORS:
        lefty, righty = "Left" in s or s == "left", "Right" in s or s == "right"
        expect = not ((lefty and not left_valid) or (righty and not right_valid))
        assert p[f"{s}_isBusy"] == expect
        assert p[f"{s}Vel_isEqual"] == expect
    assert p["left_isValid"] == left_valid and p["right_isValid"] == right_valid


def test_far_lanes_are_ignored() -> None:
    p = perceive(EGO, scene([(10.0, 7.0, 2, 30.0, 4.5), (-10.0, -7.0, -2, 30.0, 4.5),
                             (1.0, 30.0, 9, 30.0, 4.5), (1.0, -30.0, -7, 30.0, 4.5)]), EXACT)
    assert not p.present.any()


def test_predicate_views_agree() -> None:
    rows = [(*ONE_PER_SECTOR[s], 25.0 + 3 * i, 4.5) for i, s in enumerate(SECTORS)]
    p = perceive(EGO, scene(rows))
    d = p.as_dict()
    assert list(d) == list(PREDICATES)
    assert all(d[n] == p[n] == bool(p.predicates[INDEX[n]]) for n in PREDICATES)
    assert p.predicates.shape == (len(PREDICATES),) and p.predicates.dtype == bool


def test_neighbours_validation() -> None:
    with pytest.raises(ValueError, match="dy_m"):
        Neighbours(np.zeros(3), np.zeros(2), np.zeros(3, int), np.zeros(3), np.zeros(3),
                   np.zeros(3))
    with pytest.raises(ValueError, match="ids"):
        Neighbours(np.zeros(1), np.zeros(1), np.zeros(1, int), np.zeros(1), np.zeros(1),
                   np.zeros(1), ids=("a", "b"))
    nb = Neighbours([1.0], [0.0], [0.0], [3.0], [4.0], [2.0])  # lists and float lanes coerced
    assert nb.rel_lane.dtype == np.intp and len(nb) == 1


def test_features_definition() -> None:
    assert len(FEATURE_NAMES) == 17 and len(FEATURE_NAMES_WITH_SPEEDS) == 25
    rows = [(125.0, 0.0, 0, 33.0, 4.5), (-300.0, 0.0, 0, 20.0, 300.0), (1.0, 3.5, 1, 30.0, 4.5)]
    ego = Ego(16.5, L_AV, W_AV, True, True)
    p = perceive(ego, scene(rows), PerceptionParams(radar_range_m=300.0))
    assert p.present.sum() == 3
    f = p.features()
    assert f.shape == (17,) and f.dtype == np.float32
    named = dict(zip(FEATURE_NAMES, f.tolist()))
    assert named["front_ds"] == pytest.approx(0.5) and named["front_dy"] == 0.0
    assert named["back_ds"] == -1.0  # -300 m clipped to -1
    assert named["left_ds"] == pytest.approx(1.0 / 250) and named["left_dy"] == pytest.approx(3.5 / 250)
    for s in ("frontRight", "right", "frontLeft"):
        assert (named[f"{s}_ds"], named[f"{s}_dy"]) == (1.0, 0.0)  # empty ahead/alongside
    for s in ("backRight", "backLeft"):
        assert (named[f"{s}_ds"], named[f"{s}_dy"]) == (-1.0, 0.0)  # empty behind
    assert named["ego_speed"] == pytest.approx(16.5 / (118.8 / 3.6))
    g = dict(zip(FEATURE_NAMES_WITH_SPEEDS, p.features(with_speeds=True).tolist()))
    assert g["front_dv"] == pytest.approx(16.5 / 33.0) and g["frontRight_dv"] == 0.0
    fast = perceive(Ego(200.0, L_AV, W_AV, True, True), scene([])).features(FeatureScale(100.0, 10.0))
    assert fast[-1] == 1.0 and np.isfinite(fast).all()


# --- frame conversion: both driving directions ------------------------------------------------

def _frame_scene(heading: float) -> tuple:
    """The ONE_PER_SECTOR scene laid out in the SUMO frame for an AV heading ``heading``."""
    h = np.radians(heading)
    u = np.array([np.sin(h), np.cos(h)])
    left = np.array([-u[1], u[0]])
    ego_xy = np.array([1000.0, -20.0])
    rows = [ONE_PER_SECTOR[s] for s in SECTORS]
    xy = np.array([ego_xy + ds * u + dy * left for ds, dy, _ in rows])
    lanes = np.array([1 + rl for _, _, rl in rows])
    return ego_xy, xy, lanes


@pytest.mark.parametrize("heading", [90.0, 270.0, 0.0, 180.0, 33.0])
def test_frame_conversion_both_directions(heading: float) -> None:
    ego_xy, xy, lanes = _frame_scene(heading)
    n = len(lanes)
    speeds = np.full(n, 30.0)
    hd = np.full(n, heading)
    hd[0] = heading + 60.0  # the front vehicle moves at 60 deg to the AV: half its speed counts
    nb = neighbours_from_frame(ego_xy, heading, 1, xy, lanes, np.ones(n, bool), 3.5, speeds,
                               np.full(n, 4.5), np.full(n, 1.9), hd, ids=tuple(SECTORS))
    expect = np.array([ONE_PER_SECTOR[s] for s in SECTORS])
    assert np.allclose(nb.ds_m, expect[:, 0]) and np.allclose(nb.dy_m, expect[:, 1])
    assert nb.rel_lane.tolist() == expect[:, 2].astype(int).tolist()
    assert nb.speed_mps[0] == pytest.approx(15.0) and np.allclose(nb.speed_mps[1:], 30.0)
    p = perceive(EGO, nb)
    assert [p.vehicle_id(s) for s in SECTORS] == list(SECTORS)
    # Other edge: the lane offset comes from the lateral offset.
    nb2 = neighbours_from_frame(ego_xy, heading, 1, xy, lanes + 5, np.zeros(n, bool), 3.5, speeds,
                                np.full(n, 4.5), np.full(n, 1.9), np.full(n, heading))
    assert nb2.rel_lane.tolist() == expect[:, 2].astype(int).tolist()


def test_mirrored_directions_perceive_the_same() -> None:
    """The same traffic seen driving east (90 deg) and west (270 deg) gives one predicate vector."""
    out = []
    for heading in (90.0, 270.0):
        ego_xy, xy, lanes = _frame_scene(heading)
        n = len(lanes)
        nb = neighbours_from_frame(ego_xy, heading, 1, xy, lanes, np.ones(n, bool), 3.5,
                                   np.linspace(20, 40, n), np.full(n, 4.5), np.full(n, 1.9),
                                   np.full(n, heading))
        out.append(perceive(EGO, nb).predicates)
    assert (out[0] == out[1]).all()


def test_front_to_centre() -> None:
    c = front_to_centre(np.array([[10.0, 0.0], [0.0, 10.0]]), np.array([90.0, 180.0]),
                        np.array([4.0, 6.0]))
    assert np.allclose(c, [[8.0, 0.0], [0.0, 13.0]])


# --- a literal reference implementation of the spec, compared on random scenes ------------------

def reference(ego: Ego, nb: Neighbours, prm: PerceptionParams) -> dict[str, tuple[float, int]]:
    """Sector -> (key, index) by the literal rules, one vehicle at a time."""
    best: dict[str, tuple[float, int]] = {}
    for i in range(len(nb)):
        ds, rl, lt = nb.ds_m[i], nb.rel_lane[i], nb.length_m[i]
        ga = ds - (lt + ego.length_m) / 2
        gb = -ds - (lt + ego.length_m) / 2
        sector, key = None, None
        if rl == 0:
            if ds > 0 and ga <= prm.radar_range_m:
                sector, key = "front", ga
            elif ds <= 0 and gb <= prm.radar_range_m:
                sector, key = "back", gb
        elif rl in (1, -1):
            if rl == 1 and not ego.left_valid or rl == -1 and not ego.right_valid:
                continue
            side = "Left" if rl == 1 else "Right"
            if ga < prm.side_buffer_m and gb < prm.side_buffer_m:
                sector, key = side.lower(), abs(ds)
            elif ds > 0 and ga <= prm.radar_range_m:
                sector, key = "front" + side, ga
            elif ds < 0 and gb <= prm.radar_range_m:
                sector, key = "back" + side, gb
        if sector is not None and (sector not in best or key < best[sector][0]):
            best[sector] = (key, i)
    return best


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.floats(-130, 130), st.integers(-3, 3), st.floats(10, 40),
                          st.floats(3, 18)), max_size=30),
       st.booleans(), st.booleans(), st.floats(10, 40))
def test_matches_reference(rows, lv, rv, v_av) -> None:
    ego = Ego(v_av, L_AV, W_AV, lv, rv)
    nb = scene([(ds, 3.5 * rl, rl, v, lt) for ds, rl, v, lt in rows])
    p = perceive(ego, nb, EXACT)
    ref = reference(ego, nb, EXACT)
    got = {s: int(p.index[k]) for k, s in enumerate(SECTORS) if p.present[k]}
    assert set(got) == set(ref)
    for s, (key, i) in ref.items():
        # Ties in the key may pick either vehicle: then the chosen one has the same key.
        half = (nb.length_m[got[s]] + L_AV) / 2
        got_key = abs(nb.ds_m[got[s]]) - (0.0 if s in ("left", "right") else half)
        assert got[s] == i or got_key == pytest.approx(key, abs=1e-9)
        assert p.gap_m[SECTORS.index(s)] == pytest.approx(abs(nb.ds_m[got[s]]) - half)
    for k, s in enumerate(SECTORS):
        if s in ref:
            dv = nb.speed_mps[got[s]] - v_av
            assert p[f"{s}Vel_isBigger"] == (dv > 1.5) and p[f"{s}Vel_isLower"] == (dv < -1.5)
            assert p[f"{s}Vel_isEqual"] == (abs(dv) <= 1.5)
        else:
            assert not any(p[f"{s}Vel_{c}"] for c in ("isBigger", "isEqual", "isLower"))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.lists(st.tuples(st.floats(-130, 130), st.integers(-2, 2), st.floats(0, 40),
                                             st.sampled_from([3.0, 4.5, 12.0]), st.floats(-3.0, 3.0)),
                                   max_size=14),
                          st.booleans(), st.booleans(), st.floats(0, 40), st.sampled_from([2.0, 7.5, 15.0]),
                          st.booleans(), st.sampled_from([float("inf"), 30.0]), st.booleans()),
                min_size=1, max_size=12))
def test_fleet_perception_is_each_avs_perception(avs) -> None:
    # perceive_fleet (all AVs' neighbours in one sort) gives every AV exactly the Perception
    # perceive gives it alone: ties, empty scenes, invalid sides, per-AV safe distances, lane
    # ends, AVs with lateral speeds (perceived alone) and several sector-bin groups mixed.
    egos, nbs, params = [], [], []
    for rows, lv, rv, v_av, c, lat, lane_end, other_bins in avs:
        egos.append(Ego(v_av, L_AV, W_AV, lv, rv, lane_remaining_m=lane_end, signal_distance_m=40.0,
                        signal_state="r"))
        # Rounded offsets make equal gaps (ties in the sort) common.
        nb = scene([(round(ds), 3.5 * rl, rl, v, lt) for ds, rl, v, lt, _ in rows])
        if lat and rows:
            nb = Neighbours(nb.ds_m, nb.dy_m, nb.rel_lane, nb.speed_mps, nb.length_m, nb.width_m, nb.ids,
                            np.array([r[4] for r in rows]))
        nbs.append(nb)
        params.append(PerceptionParams(safe_distance_m=c, cut_in_view=True,
                                       radar_range_m=80.0 if other_bins else 100.0))
    fleet = perceive_fleet(egos, nbs, params)
    assert len(fleet) == len(egos)
    for ego, nb, p, got in zip(egos, nbs, params, fleet, strict=True):
        assert identical(got, perceive(ego, nb, p))
    # ... and identical sees a difference in the last bit of a gap or in one predicate.
    first = fleet[0]
    assert not identical(first, dataclasses.replace(first, gap_m=np.nextafter(first.gap_m, np.inf)))
    assert not identical(first, dataclasses.replace(first, predicates=~first.predicates))


def test_lane_end_predicates_depend_on_speed() -> None:
    """lane_isEnding when remaining < v * lane_end_time_s + lane_end_margin_m (10 s, 50 m)."""
    pp = PerceptionParams()
    for v, rem, ends in ((30.0, 349.0, True), (30.0, 351.0, False), (10.0, 149.0, True),
                         (10.0, 151.0, False), (0.0, 49.0, True)):
        ego = Ego(v, L_AV, W_AV, True, True, lane_remaining_m=rem)
        for nb in (Neighbours.empty(), scene([(30.0, 0.0, 0, v, 4.5)])):
            p = perceive(ego, nb, pp)
            assert p["lane_isEnding"] is ends and p.lane_remaining_m == rem
            assert not p["leftLane_isEnding"] and not p["rightLane_isEnding"]
    p = perceive(Ego(20.0, L_AV, W_AV, True, False, left_remaining_m=100.0, right_remaining_m=100.0),
                 Neighbours.empty(), pp)
    assert p["leftLane_isEnding"] and not p["rightLane_isEnding"]   # an invalid side never ends
    assert "lane ends" not in p.describe()
    assert "lane ends in 12.0 m" in perceive(Ego(5.0, L_AV, W_AV, True, True, 12.0), Neighbours.empty(), pp).describe()


def test_gap_predicates_judge_every_vehicle_of_the_lane_not_only_the_nearest() -> None:
    pp = PerceptionParams()
    slow_near = (-20.0, 3.5, 1, 20.0, 4.5)      # 15.5 m behind at equal speed: needs 16 m
    fast_far = (-120.0, 3.5, 1, 40.0, 4.5)      # 115.5 m behind, 20 m/s faster: needs 112.7 m
    ego = Ego(20.0, L_AV, W_AV, True, True)
    assert not perceive(ego, scene([slow_near]), pp)["backLeftGap_isSafe"]
    assert perceive(ego, scene([(-25.0, 3.5, 1, 20.0, 4.5)]), pp)["backLeftGap_isSafe"]
    p = perceive(ego, scene([(-25.0, 3.5, 1, 20.0, 4.5), fast_far]), pp)
    assert p.vehicle_id("backLeft") == "v0" and p["backLeftGap_isSafe"]
    p = perceive(ego, scene([(-25.0, 3.5, 1, 20.0, 4.5), (-110.0, 3.5, 1, 40.0, 4.5)]), pp)
    assert p.vehicle_id("backLeft") == "v0" and not p["backLeftGap_isSafe"]
    assert p["backRightGap_isSafe"] and p["frontLeftGap_isSafe"] and p["frontRightGap_isSafe"]


NB_EMPTY = Neighbours.empty()


def test_back_gap_only_judges_a_follower_closing_in() -> None:
    pp = PerceptionParams()
    ego = Ego(5.0, L_AV, W_AV, True, True)
    # 15 m/s faster, 33.5 m behind: needs 6 + 15 * 1 + 225 / 6 = 58.5 m (the paper's C = 15 m
    # calls it safe: backDist_isSafe).
    p = perceive(ego, scene([(-38.0, 0.0, 0, 20.0, 4.5)]), pp)
    assert p["backDist_isSafe"] and not p["backGap_isSafe"]
    assert perceive(ego, scene([(-66.0, 0.0, 0, 20.0, 4.5)]), pp)["backGap_isSafe"]
    # A tailgater at the AV's speed is not closing in: safe whatever its gap.
    p = perceive(ego, scene([(-6.0, 0.0, 0, 5.0, 4.5)]), pp)
    assert p["backGap_isSafe"] and not p["backTtc_isShort"]
    # backTtc_isShort: gap / closing speed below lane_clear_time_s (2.0 s): 5.5 m at 3 m/s, not 6.5 m.
    assert perceive(ego, scene([(-10.0, 0.0, 0, 8.0, 4.5)]), pp)["backTtc_isShort"]
    assert not perceive(ego, scene([(-11.0, 0.0, 0, 8.0, 4.5)]), pp)["backTtc_isShort"]
    assert not perceive(ego, NB_EMPTY, pp)["backTtc_isShort"]


# --- crossing objects (crossing_isAhead) ----------------------------------------------------
def _walker(ds: float, dy: float, lat: float | None, speed: float = 0.0, ego_speed: float = 12.5):
    """Perception of one 0.5 m x 0.6 m object at (ds, dy) walking sideways at lat m/s."""
    nb = Neighbours([ds], [dy], [int(round(dy / 3.5))], [speed], [0.5], [0.6], ids=("ped",),
                    lat_speed_mps=None if lat is None else [lat])
    ego = Ego(speed_mps=ego_speed, length_m=L_AV, width_m=W_AV, left_valid=True, right_valid=True)
    return perceive(ego, nb, PerceptionParams())


def test_an_object_walking_into_the_path_ahead_is_crossing() -> None:
    # 30 m ahead, 3.5 m to the right, walking left at 1.4 m/s: it enters the corridor
    # (0.3 + 0.95 + 0.5 = 1.75 m) in 1.25 s, the AV at 12.5 m/s passes it in 2.8 s.
    p = _walker(30.0 + 2.5, -3.5, 1.4)
    assert p["crossing_isAhead"] and p.crossing_id == "ped"
    assert p.crossing_gap_m == pytest.approx(30.0)
    assert "crossing: ped in 30.0 m" in p.describe()
    assert _walker(30.0 + 2.5, 0.5, -1.4)["crossing_isAhead"]     # in the path, walking on


@pytest.mark.parametrize("ds, dy, lat, speed, why", [
    (32.5, -3.5, -1.4, 0.0, "walking away from the path"),
    (32.5, -3.5, None, 0.0, "no lateral speed measured"),
    (32.5, -3.5, 0.3, 0.0, "too slow sideways: standing"),
    (32.5, -3.5, 1.4, 10.0, "moving along the road: a vehicle"),
    (82.5, -3.5, 1.4, 0.0, "beyond the stopping range (26 + 25 + 20 = 71 m)"),
    (12.5, -9.0, 1.4, 0.0, "the AV has passed before it steps in"),
    (-5.0, 0.0, 1.4, 0.0, "behind the AV"),
])
def test_what_is_not_crossing(ds, dy, lat, speed, why) -> None:
    assert not _walker(ds, dy, lat, speed)["crossing_isAhead"], why


def test_a_standing_av_sees_an_object_walking_towards_its_path() -> None:
    assert _walker(15.0, -6.0, 1.0, ego_speed=0.0)["crossing_isAhead"]
    assert not _walker(25.0, -6.0, 1.0, ego_speed=0.0)["crossing_isAhead"]   # beyond the 20 m margin


# --- vehicles cutting in (Perception.cut_in) ---------------------------------------------------
def _drifting(dy: float, lat: float | None, ds: float = 20.0 + 4.5, speed: float = 25.0):
    nb = Neighbours([ds], [dy], [1 if dy > 0 else -1], [speed], [4.5], [1.9], ids=("cut",),
                    lat_speed_mps=None if lat is None else [lat])
    return perceive(EGO, nb, PerceptionParams(cut_in_view=True))


def test_the_cut_in_view_is_off_by_default_and_can_be_turned_on() -> None:
    nb = Neighbours([24.5], [3.5], [1], [25.0], [4.5], [1.9], ids=("cut",), lat_speed_mps=[-0.5])
    assert perceive(EGO, nb, PerceptionParams()).cut_in is None
    assert perceive(EGO, nb, PerceptionParams(cut_in_view=True)).cut_in is not None


def test_a_car_drifting_in_ahead_is_the_leader_of_the_cut_in_view() -> None:
    # 3.5 m left, drifting right at 0.5 m/s: it reaches the corridor (1.9 + 0.5 = 2.4 m) in
    # 2.2 s <= cut_in_horizon_s: in the cut-in view it is front (the leader) and still frontLeft.
    p = _drifting(3.5, -0.5)
    assert not p["front_isBusy"] and p["frontLeft_isBusy"]      # the plain view: unchanged
    c = p.cut_in
    assert c is not None and c["front_isBusy"] and c["frontLeft_isBusy"] and c.vehicle_id("front") == "cut"
    assert c.front_gap_m == pytest.approx(20.0) and c["frontVel_isLower"] and c.cut_in is None
    assert _drifting(-3.5, 0.5).cut_in is not None               # from the right


@pytest.mark.parametrize("dy, lat, ds, why", [
    (3.5, 0.5, 24.5, "drifting away"),
    (3.5, -0.2, 24.5, "lateral jitter below cut_in_lateral_speed_mps"),
    (3.5, None, 24.5, "no lateral speed measured"),
    (3.5, -0.35, 24.5, "reaches the corridor in 3.1 s > cut_in_horizon_s"),
    (3.5, -0.5, 2.0, "alongside, not ahead (body_lanes' 0.3 m rule decides)"),
    (7.0, -1.0, 24.5, "two lanes away"),
])
def test_what_is_not_cutting_in(dy, lat, ds, why) -> None:
    assert _drifting(dy, lat, ds).cut_in is None, why


def test_an_object_crossing_is_no_cut_in() -> None:
    """Slower along the road than stopped_speed_mps, a drifting object crosses (h21's stop), it
    does not cut in; at stopped_speed_mps it does."""
    slow = PerceptionParams().stopped_speed_mps
    assert _drifting(3.5, -0.5, speed=0.9 * slow).cut_in is None
    assert _drifting(3.5, -0.5, speed=slow).cut_in is not None
