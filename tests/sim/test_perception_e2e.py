"""End to end through libsumo: vehicles placed in SUMO, read back with the TraCI getters the
simulation uses, converted with front_to_centre / neighbours_from_frame, perceived, and checked
against the intended layout and SUMO's own leader/follower/neighbour queries; collisions of
record against SUMO's collision list. Both driving directions (east = L2R, west = R2L)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from converters.netbuild import EdgeSpec, LaneSpec, NodeSpec, build_network
from sil_sumo.core.perception import Ego, front_to_centre, neighbours_from_frame, perceive
from sil_sumo.core.predicates import SECTORS
from sil_sumo.sim.collision import INTO_LEADER, REAR_ENDED, Box, classify, overlaps
from sil_sumo.sim.session import Session

pytestmark = pytest.mark.e2e

LANE_W = 3.5
DT = 0.04
# Intended layout: sector -> (lane offset, longitudinal centre offset ds, speed m/s); AV: 25 m/s.
LAYOUT = {
    "front": (0, 30.0, 20.0), "back": (0, -30.0, 35.0),
    "frontLeft": (1, 40.0, 25.5), "left": (1, 1.0, 25.0), "backLeft": (1, -35.0, 24.0),
    "frontRight": (-1, 45.0, 31.0), "right": (-1, -2.0, 25.0), "backRight": (-1, -50.0, 10.0),
}
AV_SPEED = 25.0


@pytest.fixture(scope="module")
def sumocfg(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("perception_e2e")
    lanes = tuple(LaneSpec(LANE_W) for _ in range(3))
    nodes = [NodeSpec("e0", 0, 0), NodeSpec("e1", 2000, 0),
             NodeSpec("w0", 2000, 30), NodeSpec("w1", 0, 30)]
    edges = [EdgeSpec("east", "e0", "e1", lanes, 40.0), EdgeSpec("west", "w0", "w1", lanes, 40.0)]
    net = build_network(nodes, edges, [], d / "test.net.xml")
    (d / "test.rou.xml").write_text(
        '<routes>\n  <vType id="car" length="4.5" width="1.9" minGap="0" maxSpeed="60"/>\n'
        '  <route id="east" edges="east"/>\n  <route id="west" edges="west"/>\n</routes>\n')
    cfg = d / "test.sumocfg"
    cfg.write_text(f'<configuration><input><net-file value="{net.name}"/>'
                   '<route-files value="test.rou.xml"/></input></configuration>\n')
    return cfg


def _add(conn, vid: str, route: str, lane: int, pos: float, speed: float) -> None:
    conn.vehicle.add(vid, route, typeID="car", departLane=str(lane), departPos=str(pos),
                     departSpeed=str(speed))
    conn.vehicle.setSpeedMode(vid, 0)
    conn.vehicle.setLaneChangeMode(vid, 0)
    conn.vehicle.setSpeed(vid, speed)


def _read(conn, ids: list[str]) -> dict[str, np.ndarray]:
    """The TraCI getters the simulation uses, as arrays (positions = front bumpers)."""
    v = conn.vehicle
    return dict(
        xy=np.array([v.getPosition(i) for i in ids]), heading=np.array([v.getAngle(i) for i in ids]),
        lane=np.array([v.getLaneIndex(i) for i in ids]), road=[v.getRoadID(i) for i in ids],
        speed=np.array([v.getSpeed(i) for i in ids]), length=np.array([v.getLength(i) for i in ids]),
        width=np.array([v.getWidth(i) for i in ids]))


@pytest.mark.parametrize("route", ["east", "west"])
def test_sectors_from_sumo(sumocfg: Path, route: str) -> None:
    with Session(sumocfg, DT, seed=1, extra=("--insertion-checks", "none")) as s:
        conn = s.conn
        _add(conn, "av", route, 1, 500.0, AV_SPEED)
        for sector, (dl, ds, v) in LAYOUT.items():
            # departPos is the front bumper; the AV's front is at 500 and both are 4.5 m long.
            _add(conn, sector, route, 1 + dl, 500.0 + ds, v)
        _add(conn, "far_left_lane2", route, 2, 800.0, 25.0)  # beyond radar range: ignored
        conn.simulationStep()  # insertion
        conn.simulationStep()  # one move at the set speeds
        others = [i for i in conn.vehicle.getIDList() if i != "av"]
        assert len(others) == len(LAYOUT) + 1
        av = _read(conn, ["av"])
        o = _read(conn, others)
        assert av["heading"][0] == pytest.approx(90.0 if route == "east" else 270.0)
        ego_c = front_to_centre(av["xy"], av["heading"], av["length"])[0]
        nb = neighbours_from_frame(
            ego_c, float(av["heading"][0]), int(av["lane"][0]),
            front_to_centre(o["xy"], o["heading"], o["length"]), o["lane"],
            np.array([r == av["road"][0] for r in o["road"]]), LANE_W, o["speed"], o["length"],
            o["width"], o["heading"], ids=tuple(others))
        ego = Ego(float(av["speed"][0]), 4.5, 1.9, left_valid=True, right_valid=True)
        p = perceive(ego, nb)
        assert [p.vehicle_id(sec) for sec in SECTORS] == list(SECTORS)
        av_pos = conn.vehicle.getLanePosition("av")
        for k, sec in enumerate(SECTORS):
            dl, ds, v = LAYOUT[sec]
            # SUMO's lane coordinate (front bumpers, equal lengths) gives the same offset.
            assert p.ds_m[k] == pytest.approx(conn.vehicle.getLanePosition(sec) - av_pos, abs=1e-3)
            assert p.ds_m[k] == pytest.approx(ds + (v - AV_SPEED) * DT, abs=1e-3)
            assert p.dy_m[k] == pytest.approx(dl * LANE_W, abs=1e-3)
            assert p.speed_mps[k] == pytest.approx(v)
            dv = v - AV_SPEED
            cls = "isBigger" if dv > p_eta() else "isLower" if dv < -p_eta() else "isEqual"
            assert p[f"{sec}Vel_{cls}"]
        # SUMO's own queries agree on who leads/follows and on the bumper-to-bumper gaps.
        leader, lgap = conn.vehicle.getLeader("av", 200.0)
        follower, fgap = conn.vehicle.getFollower("av", 200.0)
        assert (leader, follower) == ("front", "back")
        assert p.front_gap_m == pytest.approx(lgap, abs=1e-3)
        assert p.back_gap_m == pytest.approx(fgap, abs=1e-3)
        # getNeighbors (mode bits: 1 = right, 2 = leaders) counts alongside vehicles as the
        # nearest leader or follower by front bumper; ours puts them in left/right.
        near = {m: [i for i, _ in conn.vehicle.getNeighbors("av", m)] for m in range(4)}
        assert near[0b010][0] in ("left", "frontLeft") and near[0b000][0] in ("left", "backLeft")
        assert near[0b011][0] in ("right", "frontRight")
        assert near[0b001][0] in ("right", "backRight")
        assert p["frontDist_isSafe"] and p["backDist_isSafe"]


def p_eta() -> float:
    from sil_sumo.core.params import PerceptionParams

    return PerceptionParams().velocity_threshold_mps


@pytest.mark.parametrize("route", ["east", "west"])
def test_collisions_of_record_agree_with_sumo(sumocfg: Path, route: str) -> None:
    """Same-lane overlaps (which SUMO checks without the sublane model) match its collision list."""
    with Session(sumocfg, DT, seed=1, extra=("--insertion-checks", "none")) as s:
        conn = s.conn
        _add(conn, "av", route, 1, 500.0, 25.0)
        _add(conn, "lead_hit", route, 1, 504.3, 20.0)     # rear 0.2 m behind the AV's front
        _add(conn, "av2", route, 0, 700.0, 25.0)
        _add(conn, "lead_clear", route, 0, 705.0, 25.0)   # 0.5 m clear gap
        conn.simulationStep()  # insertion (SUMO checks collisions after moves)
        conn.simulationStep()
        colliding = set(conn.simulation.getCollidingVehiclesIDList())
        ids = ["lead_hit", "lead_clear"]
        o = _read(conn, ids)
        boxes = Box.from_front(o["xy"][:, 0], o["xy"][:, 1], o["heading"], o["length"], o["width"])
        for ego_id in ("av", "av2"):
            e = _read(conn, [ego_id])
            ego = Box.from_front(e["xy"][:, 0], e["xy"][:, 1], e["heading"], e["length"],
                                 e["width"])
            hit = overlaps(ego, boxes)
            for j, vid in enumerate(ids):
                same_lane = o["lane"][j] == e["lane"][0]
                if same_lane:
                    assert hit[j] == (vid in colliding and ego_id in colliding), (ego_id, vid)
        assert {"av", "lead_hit"} <= colliding and "lead_clear" not in colliding
        e = _read(conn, ["av"])
        ego = Box.from_front(e["xy"][:, 0], e["xy"][:, 1], e["heading"], e["length"], e["width"])
        other = Box.from_front(o["xy"][:1, 0], o["xy"][:1, 1], o["heading"][:1], o["length"][:1],
                               o["width"][:1])
        rec = classify(ego, 25.0, 0.0, False, None, other, 20.0, 0.0, True)
        assert (rec.kind, rec.at_fault) == (INTO_LEADER, True)
        rev = classify(other, 20.0, 0.0, False, None, ego, 25.0, 0.0, True)
        assert (rev.kind, rev.at_fault) == (REAR_ENDED, False)
