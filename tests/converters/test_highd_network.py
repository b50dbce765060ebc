"""HighD network and scenario folder: netconvert geometry, lane-centre check, sumolib read-back,
demand attributes, atomic writes."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sumolib
from highd_small import LOWER, UPPER, write_small
from lxml import etree

from converters import highd, netbuild
from converters.errors import DatasetError
from converters.scenario_files import read_tracks
from sil_sumo.core.schema import ScenarioFiles

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> ScenarioFiles:
    root = tmp_path_factory.mktemp("net")
    write_small(root / "data", n=8, frames=60)
    return highd.convert(root / "data", 25, root / "sumo_nets" / "highd_25")


def test_folder_layout(scenario: ScenarioFiles) -> None:
    assert scenario.exists()
    assert scenario.net.name == "highd_25.net.xml" and scenario.routes.name == "highd_25.rou.xml"
    assert not [p for p in scenario.root.parent.iterdir() if p.name.startswith(".")], "temp folder left"


def test_network_lanes_from_markings(scenario: ScenarioFiles) -> None:
    net = sumolib.net.readNet(str(scenario.net))
    assert {e.getID() for e in net.getEdges()} == {"l2r", "r2l"}
    for eid, marks, flip in (("l2r", LOWER, True), ("r2l", UPPER, False)):
        lanes = net.getEdge(eid).getLanes()
        assert len(lanes) == 3
        centres = [-(a + b) / 2 for a, b in zip(marks, marks[1:])]
        widths = [b - a for a, b in zip(marks, marks[1:])]
        if flip:                                  # l2r: index 0 = bottom lane
            centres, widths = centres[::-1], widths[::-1]
        for lane, c, w in zip(lanes, centres, widths):
            shape = np.asarray(lane.getShape())
            assert np.allclose(shape[:, 1], c, atol=0.002), (eid, lane.getIndex())
            assert lane.getWidth() == pytest.approx(w, abs=0.002)
    t = read_tracks(scenario.tracks)
    l2r = np.asarray(net.getEdge("l2r").getShape())
    assert l2r[0, 0] <= t["x_m"].min() - highd.EDGE_MARGIN_M + 5 and l2r[-1, 0] >= t["x_m"].max() + 40
    r2l = np.asarray(net.getEdge("r2l").getShape())
    assert r2l[0, 0] > r2l[-1, 0]                 # drawn in its driving direction
    assert net.getEdge("l2r").getSpeed() == pytest.approx(highd.DEFAULT_SPEED_LIMIT_MPS, abs=1e-3)


def test_lane_centre_check_in_meta(scenario: ScenarioFiles) -> None:
    meta = json.loads(scenario.meta.read_text())
    chk = meta["lane_centre_check"]
    assert chk["passed"] and chk["max_abs_mean_offset_m"] <= 0.3 and len(chk["lanes"]) >= 4
    g = meta["geometry"]["l2r"]
    assert g["lane_count"] == 3 and len(g["lane_widths_m"]) == 3 and g["direction"] == "l2r"
    assert meta["dataset"] == "highd" and meta["synthetic"] is False
    assert len(meta["sources"]) == 3 and all(len(s["sha256"]) == 64 for s in meta["sources"])
    assert meta["counts"]["vehicles"] == 8 and meta["converter_version"]


def test_lane_centre_check_rejects_wrong_markings(tmp_path: Path) -> None:
    write_small(tmp_path / "data", n=8, frames=40)
    p = tmp_path / "data" / "25_recordingMeta.csv"
    shifted = ";".join(f"{m + 0.6:.2f}" for m in LOWER)
    p.write_text(p.read_text().replace(";".join(map(str, LOWER)), shifted))
    with pytest.raises(DatasetError, match="lane .* of edge l2r"):
        highd.convert(tmp_path / "data", 25, tmp_path / "out" / "highd_25")
    assert not (tmp_path / "out" / "highd_25").exists()
    assert list((tmp_path / "out").iterdir()) == []
    files = highd.convert(tmp_path / "data", 25, tmp_path / "out" / "highd_25", lane_tolerance_m=0.8)
    assert 0.3 < json.loads(files.meta.read_text())["lane_centre_check"]["max_abs_mean_offset_m"] < 0.8


def test_routes_read_back(scenario: ScenarioFiles) -> None:
    t = read_tracks(scenario.tracks)
    vehs = {v.id: v for v in sumolib.xml.parse(str(scenario.routes), "vehicle")}
    assert set(vehs) == set(t["vehicle_id"])
    types = {v.id: v for v in sumolib.xml.parse(str(scenario.routes), "vType")}
    meta = json.loads(scenario.meta.read_text())
    for vid, grp in t.groupby("vehicle_id"):
        v = vehs[vid]
        first = grp.sort_values("frame").iloc[0]
        assert v.insertionChecks == "none"
        assert float(v.depart) == pytest.approx((first["frame"] - 1) * 0.04)
        assert int(v.departLane) == first["lane_index"]
        assert float(v.departSpeed) == pytest.approx(first["speed_mps"], abs=1e-3)
        # own mean speed as desired speed, but never below the departure speed (SUMO rejects that)
        limit = meta["speed_limit_mps"]
        expect = max(grp["speed_mps"].mean() / limit, first["speed_mps"] / limit + 1e-3)
        assert float(v.speedFactor) == pytest.approx(expect, abs=1e-4)
        ty = types[v.type]
        assert float(ty.length) == pytest.approx(first["length_m"]) and ty.carFollowModel == "IDM"
        assert ty.laneChangeModel == "LC2013" and float(ty.maxSpeed) > t["speed_mps"].max()
    cfg = etree.parse(str(scenario.sumocfg))
    assert cfg.find(".//net-file").get("value") == scenario.net.name
    assert float(cfg.find(".//step-length").get("value")) == 0.04


def test_depart_pos_is_the_front_bumper(scenario: ScenarioFiles) -> None:
    net = sumolib.net.readNet(str(scenario.net))
    t = read_tracks(scenario.tracks)
    for v in sumolib.xml.parse(str(scenario.routes), "vehicle"):
        first = t[t["vehicle_id"] == v.id].sort_values("frame").iloc[0]
        lane = net.getEdge(first["edge_id"]).getLane(int(first["lane_index"]))
        x, y = sumolib.geomhelper.positionAtShapeOffset(lane.getShape(), float(v.departPos))
        assert x == pytest.approx(first["front_x_m"], abs=0.01)


def test_replace_existing_is_atomic(tmp_path: Path) -> None:
    write_small(tmp_path / "data", n=4, frames=30)
    out = tmp_path / "nets" / "highd_25"
    highd.convert(tmp_path / "data", 25, out)
    before = out.joinpath("meta.json").read_text()

    def boom(files: ScenarioFiles) -> dict:
        assert files.exists() and files.root != out        # validate sees the temp folder
        raise RuntimeError("validation crashed")

    with pytest.raises(RuntimeError):
        highd.convert(tmp_path / "data", 25, out, validate=boom)
    assert out.joinpath("meta.json").read_text() == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["highd_25"]
    highd.convert(tmp_path / "data", 25, out, validate=lambda f: {"passed": True, "x": 1})
    assert json.loads(out.joinpath("meta.json").read_text())["replay_fidelity"] == {"passed": True, "x": 1}


def test_netbuild_general(tmp_path: Path) -> None:
    """Per-lane widths/speeds and connections between edges (what NGSIM needs)."""
    nodes = [netbuild.NodeSpec("a", 0, 0), netbuild.NodeSpec("b", 100, 0), netbuild.NodeSpec("c", 200, 0)]
    edges = [netbuild.EdgeSpec("e1", "a", "b", (netbuild.LaneSpec(3.5), netbuild.LaneSpec(3.7, 20.0)), 30.0),
             netbuild.EdgeSpec("e2", "b", "c", (netbuild.LaneSpec(3.6),), 25.0)]
    cons = [netbuild.ConnectionSpec("e1", "e2", 1, 0)]
    out = netbuild.build_network(nodes, edges, cons, tmp_path / "t.net.xml")
    net = sumolib.net.readNet(str(out))
    e1 = net.getEdge("e1")
    assert [round(ln.getWidth(), 3) for ln in e1.getLanes()] == [3.5, 3.7]
    assert e1.getLane(1).getSpeed() == pytest.approx(20.0)
    assert [c.getToLane().getIndex() for c in e1.getLane(1).getOutgoing()] == [0]
    assert e1.getLane(0).getOutgoing() == []
    with pytest.raises(netbuild.NetconvertError):
        netbuild.build_network(nodes, [netbuild.EdgeSpec("x", "a", "nowhere", (netbuild.LaneSpec(3.5),), 30.0)],
                               (), tmp_path / "bad.net.xml")
