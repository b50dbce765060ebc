"""The ALKS scenarios on curved OpenDRIVE roads: the carriageway's Frenet frame, OpenDRIVE s mapped
to its station, and cases run through libsumo along the curve (e2e)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import sumolib

from sil_sumo.core.names import AV_ID
from sil_sumo.policies import make_policy
from sil_sumo.sim.road import Carriageway, read_carriageways
from sil_sumo.sim.session import KEEP_ROUTE_FREE, KEEP_ROUTE_ON_ROUTE
from sil_sumo.suite import alks
from sil_sumo.suite.runtime import CaseEpisode, case_scenario, case_spec

ROADS = alks.ALKS_DIR / "concrete_scenarios" / "road_networks"
LEFT_250 = "./road_networks/alks_road_left_radius_250m.xodr"
RIGHT_250 = "./road_networks/alks_road_right_radius_250m.xodr"


def _road(name: str):
    xodr = (ROADS / f"{name}.xodr").resolve()
    net, _, cws = alks.road_net(xodr)
    return xodr, net, cws


@pytest.mark.parametrize("name", ["alks_road_left_radius_250m", "alks_road_different_curvatures"])
def test_curved_road_is_one_carriageway_whose_lanes_follow_the_sumo_lane_shapes(name):
    _, net, cws = _road(name)
    cw = cws["l2r"]
    assert cw.frame is not None and len(cw.segments) == 1
    seg = cw.segments[0]
    # three 3.5 m driving lanes about the reference line (their centre line), lane 0 rightmost
    assert seg.lane_centre_y_m == pytest.approx([-3.5, 0.0, 3.5], abs=1e-3)
    lanes = sumolib.net.readNet(str(net)).getEdge(seg.edge_id).getLanes()
    rng = np.random.default_rng(0)
    for lane in lanes:
        shape = np.asarray(lane.getShape())
        for k in rng.integers(1, len(shape) - 1, 20):
            x, y, h = cw.from_world(float(shape[k, 0]), float(shape[k, 1]), 90.0)
            assert seg.lane_at(y) == lane.getIndex()
            assert abs(y - seg.lane_centre_y_m[lane.getIndex()]) < 0.01
            back = cw.to_world(x, y, h)
            assert math.hypot(back[0] - shape[k, 0], back[1] - shape[k, 1]) < 0.02
            assert abs((back[2] - 90.0 + 180.0) % 360.0 - 180.0) < 1e-6


def test_straight_road_has_no_frame_and_reads_as_before():
    _, net, cws = _road("alks_road_straight")
    plain = read_carriageways(net)
    assert set(cws) == set(plain) and all(cws[d].frame is None for d in cws)
    for d in plain:
        for a, b in zip(cws[d].segments, plain[d].segments, strict=True):
            assert (a.edge_id, a.x_start_m, a.x_end_m, a.lane_ids) == (b.edge_id, b.x_start_m, b.x_end_m, b.lane_ids)
            assert a.lane_centre_y_m.tolist() == b.lane_centre_y_m.tolist()
        assert cws[d].to_world(12.5, -8.0, 93.0) == (12.5, -8.0, 93.0)


def test_opendrive_station_maps_onto_the_sumo_lane_length():
    # The 250 m left arc, 1500 m along OpenDRIVE's reference line: the driving lanes' centre line
    # lies 8 m right of it, so it is 1500 * (1 + 8 / 250) = 1548 m long; netconvert's lanes are
    # 1547.93 m (their polyline). Straight: the identity.
    xodr, net, cws = _road("alks_road_left_radius_250m")
    st = alks.station_map(xodr, net, cws)
    sumo_length = sumolib.net.readNet(str(net)).getEdge("-0").getLength()
    assert st("0", 1500.0) == pytest.approx(sumo_length, abs=0.2)
    assert st("0", 750.0) == pytest.approx(sumo_length / 2, abs=0.1)
    xodr, net, cws = _road("alks_road_straight")
    assert alks.station_map(xodr, net, cws)("0", 1234.5) == 1234.5


def _run(key: str, assignment: dict, policy: str, duration_s: float | None = None):
    case = alks.to_case(alks.load(key), assignment, 1, 0)
    if duration_s is not None:
        case = replace(case, duration_s=duration_s)
    spec, sc = case_spec(case, policy), case_scenario(case)
    ep = CaseEpisode(case, spec, make_policy(policy, sc), sc)
    seen = []

    def on_step(e, conn, traffic, av):
        v = conn.vehicle
        obs = getattr(e, "_obs", None)
        perc = obs.perception if obs is not None else None
        others = {a.id: (v.getLaneID(a.id), v.getLanePosition(a.id), v.getPosition(a.id)) for a in case.actors}
        seen.append(dict(xy=v.getPosition(AV_ID), angle=v.getAngle(AV_ID),
                         lane=v.getLaneID(AV_ID), lat=v.getLateralLanePosition(AV_ID), pos=v.getLanePosition(AV_ID),
                         leader=v.getLeader(AV_ID, 250.0),
                         front=perc.front_gap_m if perc is not None and perc["front_isBusy"] else None,
                         others=others))
    ep.on_step = on_step
    return case, ep.run(), seen


@pytest.mark.parametrize("road", [LEFT_250, RIGHT_250])
def test_e2e_gap_along_the_curve_is_sumos_leader_distance(road):
    # 4.3_1 (follow a lead vehicle) on a 250 m arc: the AV's front gap (station difference minus
    # half lengths) against vehicle.getLeader (SUMO's distance along the lane; the AV's minGap is 0).
    case, res, seen = _run("4.3_1", {"Road": road}, "keep")
    assert not res.collided and res.end_reason in ("data_end", "time_limit")
    # From 1 s on: on the right arc SUMO maps the freshly inserted AV onto lane -0_0 in the first
    # step and its lane position lags the moveToXY place by up to 1.4 m over the first 6 steps
    # (measured; a known gap, docs/alks.md), then agrees.
    after = seen[int(round(1.0 / case.step_s)):]
    pairs = [(s["leader"][1], s["front"]) for s in after if s["leader"] and s["leader"][0] and s["front"] is not None]
    assert len(pairs) > 0.9 * len(after)
    err = np.abs(np.array([a - b for a, b in pairs]))
    assert err.max() < 0.1, err.max()
    assert {s["lane"] for s in after} == {"-0_1"}        # the ego lane -4 all along


def test_e2e_free_driving_keeps_its_lane_at_the_set_speed_on_the_s_curve():
    # 4.1_1 on alks_road_different_curvatures (straight, spiral, arc, spiral ... both ways)
    case, res, seen = _run("4.1_1", {}, "sil", duration_s=120.0)
    assert not res.collided and res.end_reason == "time_limit"
    assert {s["lane"] for s in seen} == {"-0_1"} and max(abs(s["lat"]) for s in seen) < 0.1
    assert res.mean_speed_mps == pytest.approx(case.ego.desired_speed_mps, rel=0.01)
    # SUMO's lane position advances by the set speed: the frame's station is SUMO's along the lane
    assert (seen[-1]["pos"] - seen[0]["pos"]) / ((len(seen) - 1) * case.step_s) == pytest.approx(
        case.ego.desired_speed_mps, rel=0.005)


def test_e2e_side_vehicle_stays_beside_the_ego_on_the_curve():
    case, res, seen = _run("4.1_3", {}, "keep", duration_s=120.0)
    assert not res.collided and res.end_reason == "time_limit"
    side = case.actors[0].id
    lanes = {s["others"][side][0] for s in seen[10:]}
    assert lanes == {"-0_2"}                       # the lane left of the ego's
    # Beside it all along: the front bumpers' offset along the AV's heading in the SUMO frame
    # (SUMO's lane positions are no measure here: it stretches every lane to the edge's mean
    # length, so on the S-curve lane -0_2's positions drift by t * the turn, about 4 m).
    ds = [(s["others"][side][2][0] - s["xy"][0]) * math.sin(math.radians(s["angle"]))
          + (s["others"][side][2][1] - s["xy"][1]) * math.cos(math.radians(s["angle"])) for s in seen[10:]]
    assert max(ds) - min(ds) < 0.5


def test_e2e_route_matched_placement_is_sumos_free_placement_on_the_curve(monkeypatch):
    # On a curved carriageway moveToXY matches the AV and the scripted actors on their route
    # (keepRoute 3, ~3x cheaper there than the free search, 2): SUMO's state after every step is
    # the same, field by field (4.1_3: the ego and the side vehicle, 20 s along the S-curve).
    cw = alks.road_net((ROADS / "alks_road_different_curvatures.xodr").resolve())[2]["l2r"]
    assert cw.keep_route == KEEP_ROUTE_ON_ROUTE
    _, on_route, seen_on_route = _run("4.1_3", {}, "keep", duration_s=20.0)
    monkeypatch.setattr(Carriageway, "keep_route", property(lambda self: KEEP_ROUTE_FREE))
    _, free, seen_free = _run("4.1_3", {}, "keep", duration_s=20.0)
    assert len(seen_on_route) == len(seen_free) > 400
    assert seen_on_route == seen_free
    assert on_route.row() | {"wall_s": 0} == free.row() | {"wall_s": 0}
