"""The OpenSCENARIO reader on the vendored ALKS files: grids, constraints, resolution, road import."""
from __future__ import annotations

import pytest
import sumolib
from helpers import ROOT

from converters import openscenario as osc
from converters.errors import DatasetError

ALKS = ROOT / "scenarios" / "alks"
CUT_IN = ALKS / "alks_scenario_4_4_1_cut_in_no_collision_variation.xosc"
SIDE = ALKS / "concrete_scenarios" / "alks_scenario_4_1_3_side_vehicle_template.xosc"


def test_every_variation_file_expands_with_its_template():
    files = sorted(ALKS.glob("*_variation*.xosc"))
    assert len(files) == 15
    for f in files:
        v = osc.read_variation(f)
        assert v.template.is_file() and v.template.parent.name == "concrete_scenarios"
        e = osc.expand(v)
        assert len(e.valid) + e.discarded == v.grid_size > 0


def test_cut_in_grid_is_the_product_of_the_files_distributions():
    v = osc.read_variation(CUT_IN)
    # ego 20..60/10 (5), 5 models, 2 sides, rel. speed -50..-10/10 (5), dx0 0..60/10 (7),
    # Vy 0.5..3/0.5 (6), acceleration -3..3/1.5 (5), as the file lists them
    assert v.grid_size == 5 * 5 * 2 * 5 * 7 * 6 * 5
    vy = next(a for a in v.axes if a[0][0][0] == "CutInVehicle_LaneChange_MaxLateralVelocity_Vy_mps")
    assert [float(choice[0][1]) for choice in vy] == [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]


def test_cut_in_constraints_discard_the_files_own_example():
    """The file's comment: ego 20 km/h with -50 km/h relative speed is outside the constraints."""
    decls = osc.read_parameters(osc.read_variation(CUT_IN).template)
    base = {"Ego_InitSpeed_Ve0_kph": "60.0", "CutInVehicle_RelativeInitSpeed_Ve0_Vo0_kph": "-20.0",
            "CutInVehicle_LaneChange_MaxLateralVelocity_Vy_mps": "2.0"}
    assert osc.violations(decls, base) == []
    bad = osc.violations(decls, {**base, "Ego_InitSpeed_Ve0_kph": "20.0",
                                 "CutInVehicle_RelativeInitSpeed_Ve0_Vo0_kph": "-50.0"})
    assert bad == ["CutInVehicle_LaneChange_MaxLateralVelocity_Vy_mps=2.0"]
    # Vy must stay below the cut-in vehicle's speed: (20 - 10) / 3.6 = 2.78 m/s
    slow = {**base, "Ego_InitSpeed_Ve0_kph": "20.0", "CutInVehicle_RelativeInitSpeed_Ve0_Vo0_kph": "-10.0"}
    assert osc.violations(decls, {**slow, "CutInVehicle_LaneChange_MaxLateralVelocity_Vy_mps": "2.5"}) == []
    assert osc.violations(decls, {**slow, "CutInVehicle_LaneChange_MaxLateralVelocity_Vy_mps": "3.0"})
    assert osc.violations(decls, {**base, "Ego_InitSpeed_Ve0_kph": "70.0"}) == ["Ego_InitSpeed_Ve0_kph=70.0"]


def test_constraint_groups_are_alternatives():
    """Two groups 'equalTo 1' and 'equalTo -1' on one parameter: either value, nothing else."""
    decls = osc.read_parameters(SIDE)
    name = "SideVehicle_InitPosition_RelativeLaneId"
    assert osc.violations(decls, {name: "1"}) == [] and osc.violations(decls, {name: "-1"}) == []
    assert osc.violations(decls, {name: "0"}) == [f"{name}=0"]


def test_every_valid_cut_in_combination_checks_against_the_constraint_by_hand():
    e = osc.expand(osc.read_variation(CUT_IN))
    for a in e.valid[::97]:
        v_cut = (float(a["Ego_InitSpeed_Ve0_kph"]) + float(a["CutInVehicle_RelativeInitSpeed_Ve0_Vo0_kph"])) / 3.6
        assert 0 < float(a["CutInVehicle_LaneChange_MaxLateralVelocity_Vy_mps"]) < v_cut


def test_expressions():
    p = {"a": "-5.0", "v": "5.0"}
    assert float(osc.evaluate("${2 * sqrt( $a * $a ) / ($v / 3.6)}", p)) == pytest.approx(2 * 5 / (5 / 3.6))
    assert osc.evaluate("$a", p) == "-5.0" and osc.evaluate("plain", p) == "plain"
    assert float(osc.evaluate("${-$a}", p)) == 5.0
    with pytest.raises(ValueError):
        osc.evaluate("${__import__('os')}", p)
    with pytest.raises(KeyError):
        osc.evaluate("${$nope + 1}", p)


def test_resolve_substitutes_parameters_and_expressions():
    tpl = osc.read_variation(CUT_IN).template
    s = osc.resolve(tpl, {"CutInVehicle_HeadwayDistanceTrigger_dx0_m": "20.0",
                          "CutInVehicle_RelativeInitSpeed_Ve0_Vo0_kph": "-30.0"})
    tele = s.storyboard.init.initactions["CutInVehicle"][0]
    assert tele.position.ds == pytest.approx(20.0 + 10.0 * 30.0 / 3.6)
    assert s.storyboard.init.initactions["Ego"][1].speed == pytest.approx(60.0 / 3.6)


def test_sample_is_seeded_and_valid():
    e = osc.expand(osc.read_variation(CUT_IN))
    a, b = osc.sample(e.valid, 20, seed=1), osc.sample(e.valid, 20, seed=1)
    assert a == b and len(a) == 20 and osc.sample(e.valid, 20, seed=2) != a
    assert all(x in e.valid for x in a)


def test_bad_file_is_one_error_naming_it(tmp_path):
    bad = tmp_path / "bad.xosc"
    bad.write_text("<OpenSCENARIO><FileHeader", encoding="utf-8")
    with pytest.raises(DatasetError, match="bad.xosc"):
        osc.read_variation(bad)


def test_road_import_lane_mapping(tmp_path):
    """netconvert: the right-hand lanes (ids -3..-5, driving +s) are edge '-0', SUMO index 2..0
    (left to right); the hard shoulder (-6, 'stop') and the borders are not imported; the
    left-hand lanes (3..5) are edge '0' and drive -s; lane centres sit where the widths put them."""
    path = osc.import_road(ALKS / "concrete_scenarios/road_networks/alks_road_straight.xodr",
                           tmp_path / "straight.net.xml")
    lanes = osc.opendrive_lanes(path)
    assert lanes[("0", -5)] == ("-0", 0) and lanes[("0", -4)] == ("-0", 1) and lanes[("0", -3)] == ("-0", 2)
    assert lanes[("0", 3)] == ("0", 2) and ("0", -6) not in lanes and len(lanes) == 6
    net = sumolib.net.readNet(str(path))
    fwd, back = net.getEdge("-0"), net.getEdge("0")
    assert [ln.getWidth() for ln in fwd.getLanes()] == [3.5, 3.5, 3.5]
    assert fwd.getLength() == pytest.approx(10000.0)
    (x0, _), (x1, _) = fwd.getShape()[0], fwd.getShape()[-1]
    assert x1 - x0 == pytest.approx(10000.0) and back.getShape()[0][0] > back.getShape()[-1][0]
    # border -1 (2.0 m) + border -2 (0.75 m) + half of lane -3 (1.75 m): lane -3's centre at y = -4.5
    ys = [ln.getShape()[0][1] for ln in fwd.getLanes()]
    assert ys == pytest.approx([-11.5, -8.0, -4.5])
