"""SILController end to end on networks not made by our converters: a netgenerate grid with
traffic lights and randomTrips demand, and a curved three-lane netconvert highway with an on-ramp
merge (acceleration lane that ends) and an off-ramp; SIL drives "ego" among SUMO traffic until it
arrives, with libsumo and with traci (the sumo binary). Every figure asserted is measured."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.params import PerceptionParams
from sil_sumo.core.predicates import SECTORS
from sil_sumo.plugin import ARRIVED, DRIVING, SILController, VehicleNotFoundError
from sil_sumo.plugin.attach import drive
from sil_sumo.plugin.params import ControllerParams
from sil_sumo.plugin.studies import grid_study, merge_study
from sil_sumo.sim.session import import_libsumo

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def studies(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("plugin_studies")
    return {"grid": grid_study(d / "grid"), "merge": merge_study(d / "merge"),
            "merge_main": merge_study(d / "merge_main", ego_route="up acc down on", seed=2),
            "merge_exit": merge_study(d / "merge_exit", ego_route="up acc down exit",
                                       ego_depart_lane="2", seed=3)}


_LABELS = iter(range(10 ** 6))


def _start(study: Any, backend: str) -> Any:
    args = ["-c", str(study.sumocfg)]
    if backend == "libsumo":
        conn = import_libsumo()
        conn.start(["sumo", *args])
        return conn
    import traci
    from sumolib import checkBinary

    label = f"test_plugin_{os.getpid()}_{next(_LABELS)}"
    traci.start([checkBinary("sumo"), *args], label=label, stdout=open(os.devnull, "w"))
    return traci.getConnection(label)


class Log:
    """Everything the tests check, collected per step."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self.steps: list[Any] = []
        self.edges: list[str] = []
        self.violations: list[str] = []

    def __call__(self, step: Any) -> None:
        self.steps.append(step)
        if step.status != DRIVING:
            return
        # Every lane change SUMO made on an edge was asked for by the controller (SUMO makes
        # none of its own; stale requests were withdrawn): the previous step asked that way.
        if self.edges and self.edges[-1] == step.edge_id and self.last.lane_index != step.lane_index:
            asked = self.last.lane_action
            want = "LLC" if step.lane_index > self.last.lane_index else "RLC"
            if asked != want:
                self.violations.append(f"t={step.time_s}: unrequested lane change on {step.edge_id}")
        self.last = step
        self.edges.append(step.edge_id)
        assert step.explanation and step.decision is not None and str(step.decision.explanation)
        # SIL's own lane changes only into lanes that exist, are valid and continue the route.
        if step.reason == "sil" and step.lane_action != "LK":
            p = step.perception
            side = "left" if step.lane_action == "LLC" else "right"
            if not p[f"{side}_isValid"] or p[f"{side}_isBusy"]:
                self.violations.append(f"t={step.time_s}: {step.lane_action} into an invalid/busy side")


def _run(study: Any, backend: str) -> tuple[Any, Log]:
    conn = _start(study, backend)
    try:
        log = Log(conn)
        res = drive(conn, study.vehicle_id, until_s=900.0, on_step=log)
        return res, log
    finally:
        conn.close()


@pytest.mark.parametrize("backend", ["libsumo", "traci"])
def test_grid(studies: dict[str, Any], backend: str) -> None:
    res, log = _run(studies["grid"], backend)
    assert res.end_reason == ARRIVED, res
    assert not res.collisions and not res.overlaps
    assert res.time_s > 180.0                       # several simulated minutes among traffic
    assert res.distance_m > 3000.0                  # the 14-edge loop (minus junction cuts)
    # Turns need lane changes: SIL's mandatory merges (h15/h16: the lane ends for the route)
    # and the plug-in's route changes together.
    forced = sum(1 for s in log.steps if s.status == DRIVING and (s.reason == "route" or (
        s.reason == "sil" and s.decision.explanation.reason == "mandatory")))
    assert res.lane_changes >= 2 and forced >= 2
    assert not log.violations
    # The whole route was driven, through junction internal lanes, in order.
    from sil_sumo.plugin.studies import GRID_EGO_ROUTE
    visited = [e for i, e in enumerate(log.edges) if not e.startswith(":") and (i == 0 or log.edges[i - 1] != e)]
    assert visited == list(GRID_EGO_ROUTE)
    assert any(e.startswith(":") for e in log.edges)
    # It stopped at red lights (speedMode keeps SUMO's junction rules): some steps at ~0 m/s.
    assert sum(1 for s in log.steps if s.status == DRIVING and s.speed_mps < 0.1) > 10


@pytest.mark.parametrize("backend", ["libsumo", "traci"])
def test_merge_from_ramp(studies: dict[str, Any], backend: str) -> None:
    res, log = _run(studies["merge"], backend)
    assert res.end_reason == ARRIVED, res
    assert not res.collisions and not res.overlaps
    assert res.distance_m > 4000.0 and res.mean_speed_mps > 20.0
    assert not log.violations
    on_acc = [s for s in log.steps if s.status == DRIVING and s.edge_id == "acc"]
    # It entered the acceleration lane and left it before it ended: SIL's mandatory merge
    # (h15, the lane ends) or, as the last resort, the plug-in's route change.
    assert on_acc[0].lane_index == 0 and on_acc[-1].lane_index >= 1
    assert any(s.reason == "route" or (s.reason == "sil" and s.decision.explanation.reason == "mandatory")
               for s in on_acc)
    # The acceleration lane never counts as a valid right side for a vehicle on lane 1.
    assert all(not s.perception["right_isValid"] for s in on_acc if s.lane_index == 1)
    assert [e for i, e in enumerate(log.edges) if not e.startswith(":") and (i == 0 or log.edges[i - 1] != e)] \
        == ["ramp", "acc", "down", "on"]


def test_merge_main_road_and_sensing(studies: dict[str, Any]) -> None:
    """Main-road start (other seed); each step, the perceived offsets of every sector's vehicle
    agree with SUMO's lane positions on the curve (so the minGap handling of getLeader,
    getFollower and getNeighbors is right)."""
    study = studies["merge_main"]
    conn = _start(study, "libsumo")
    try:
        checked = 0
        sides = 0

        def check(step: Any) -> None:
            nonlocal checked, sides
            p = step.perception
            if step.status != DRIVING or p is None or step.edge_id != "down":
                return
            v = conn.vehicle
            for k, sector in enumerate(SECTORS):
                other = p.vehicle_id(sector)
                side = 1 if "Left" in sector or sector == "left" else -1 if "Right" in sector or sector == "right" else 0
                if other is None or v.getRoadID(other) != "down" or v.getLaneIndex(other) != step.lane_index + side:
                    continue
                ego_front, other_front = v.getLanePosition("ego"), v.getLanePosition(other)
                ds = (other_front - v.getLength(other) / 2) - (ego_front - v.getLength("ego") / 2)
                assert p.ds_m[k] == pytest.approx(ds, abs=1e-6), (sector, other)
                checked += 1
                sides += side != 0

        res = drive(conn, study.vehicle_id, until_s=900.0, on_step=check)
    finally:
        conn.close()
    assert res.end_reason == ARRIVED and not res.collided
    assert checked > 200 and sides > 50


def test_off_ramp_route_from_the_left_lane(studies: dict[str, Any]) -> None:
    """Ego departs in the leftmost lane with a route to the off-ramp: route lane changes (the
    plug-in's, or SIL's own mandatory change h16 where the lane ends for the route) bring it to
    the exit lane in time, SIL never moves it away from the exit near the split."""
    conn = _start(studies["merge_exit"], "libsumo")
    try:
        log = Log(conn)
        res = drive(conn, "ego", until_s=900.0, on_step=log)
    finally:
        conn.close()
    assert res.end_reason == ARRIVED and not res.collided and not log.violations
    begun = [s for s in log.steps if s.status == DRIVING and s.lane_action != "LK" and s.reason != "hold"]
    assert len(begun) >= 2 and all(s.lane_action == "RLC" for s in begun)
    assert all(s.reason == "route" or "(h16)" in s.explanation for s in begun)
    assert any(s.reason == "route" for s in begun)
    assert "exit" in log.edges and "on" not in log.edges
    last_down = [s for s in log.steps if s.status == DRIVING and s.edge_id == "down"][-1]
    assert last_down.lane_index == 0


@pytest.mark.parametrize("option", [("--lanechange.duration", "3"), ("--lateral-resolution", "0.8")])
def test_continuous_lane_changes_are_held(studies: dict[str, Any], option: tuple[str, str]) -> None:
    """With SUMO's continuous lane changing or the sublane model a change takes time: the
    controller holds it (reason 'hold') until the vehicle is settled in the target lane."""
    study = studies["merge"]
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(study.sumocfg), *option])
    try:
        log = Log(conn)
        res = drive(conn, "ego", until_s=900.0, on_step=log)
        dt = conn.simulation.getDeltaT()
    finally:
        conn.close()
    assert res.end_reason == ARRIVED and not res.collided and not log.violations
    assert res.lane_changes >= 1
    held = sum(1 for s in log.steps if s.status == DRIVING and s.reason == "hold")
    assert held * dt >= 1.5 * res.lane_changes        # each change lasted well over one step


@pytest.mark.parametrize("step_length", ["1.0", "0.5"])
def test_grid_coarse_steps_keep_limits_and_gaps(studies: dict[str, Any], step_length: str) -> None:
    """SUMO's default 1 s step: no collision (SUMO counts gaps below minGap), the speed limit
    and the lower limits of junction turns are kept within one step's braking."""
    study = studies["grid"]
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(study.sumocfg), "--step-length", step_length])
    over: list[float] = []

    def check(step: Any) -> None:
        if step.status == DRIVING:
            over.append(step.speed_mps - conn.vehicle.getAllowedSpeed("ego"))

    try:
        res = drive(conn, "ego", until_s=1200.0, on_step=check)
        decel = 8.0 * float(step_length)     # LongitudinalParams.max_decel_mps2 per step
    finally:
        conn.close()
    assert res.end_reason == ARRIVED and not res.collisions and not res.overlaps
    assert res.min_gap_m >= 2.5              # the vehicle type's minGap
    assert max(over) <= decel / 2 + 0.5


def test_unknown_vehicle_and_leaving(studies: dict[str, Any]) -> None:
    conn = _start(studies["merge"], "libsumo")
    try:
        with pytest.raises(VehicleNotFoundError, match="'no_such_car'"):
            SILController(conn, "no_such_car")
        while "ego" not in conn.vehicle.getIDList():
            conn.simulationStep()
        # Parameters are checked by the same function as a scenario file's.
        bad = ControllerParams(perception=PerceptionParams(radar_range_m=300.0))
        with pytest.raises(SilSumoError, match="PerceptionParams.radar_range_m: must not exceed"):
            SILController(conn, "ego", params=bad)
        ctl = SILController(conn, "ego")
        conn.vehicle.remove("ego")                 # a user's script removes it
        conn.simulationStep()
        first = ctl.step()
        assert first.terminal and first.status == "left" and ctl.step().status == "left"
        assert first.as_dict()["status"] == "left"
    finally:
        conn.close()


def test_several_controlled_vehicles(studies: dict[str, Any]) -> None:
    """Each SILController drives its own vehicle: ego and the next three cars of the main flow
    (one of them may be ego's leader or follower), all to arrival without a collision."""
    conn = _start(studies["merge"], "libsumo")
    controllers: dict[str, SILController] = {}
    done: dict[str, str] = {}
    collisions: list[Any] = []
    try:
        while len(done) < 4 and conn.simulation.getTime() < 600.0:
            conn.simulationStep()
            for vid in conn.simulation.getDepartedIDList():
                if (vid == "ego" or (vid.startswith("cars.") and "ego" in controllers)) and len(controllers) < 4:
                    controllers[vid] = SILController(conn, vid)
            for vid, ctl in controllers.items():
                if vid not in done:
                    st = ctl.step()
                    if st.terminal:
                        done[vid] = st.status
            collisions += [c for c in conn.simulation.getCollisions() if {c.collider, c.victim} & set(controllers)]
    finally:
        conn.close()
    assert len(controllers) == 4 and set(done.values()) == {ARRIVED}
    assert not collisions


def test_lane_permissions(tmp_path: Path) -> None:
    """A bus lane (lane 0 allow="bus") next to the ego is never a valid side nor entered, on a
    two-edge road whose lane count changes (3 -> 4 with a second, passenger lane added left)."""
    import subprocess

    from sumolib import checkBinary

    (tmp_path / "bus.nod.xml").write_text(
        '<nodes><node id="a" x="0" y="0"/><node id="b" x="1500" y="0"/>'
        '<node id="c" x="2700" y="400"/></nodes>')
    (tmp_path / "bus.edg.xml").write_text(
        '<edges><edge id="ab" from="a" to="b" numLanes="3" speed="27.8" width="3.5">'
        '<lane index="0" allow="bus"/></edge>'
        '<edge id="bc" from="b" to="c" numLanes="4" speed="27.8" width="3.5" '
        'shape="1500,0 1900,20 2300,120 2700,400"><lane index="0" allow="bus"/></edge></edges>')
    subprocess.run([checkBinary("netconvert"), "-n", "bus.nod.xml", "-e", "bus.edg.xml",
                    "--no-turnarounds", "true", "-o", "bus.net.xml"], cwd=tmp_path, check=True,
                   capture_output=True)
    (tmp_path / "bus.rou.xml").write_text(
        '<routes><vType id="bus" vClass="bus" length="12" maxSpeed="20"/>'
        '<vType id="car" length="4.5" maxSpeed="30" sigma="0.5"/>'
        '<route id="r" edges="ab bc"/>'
        '<flow id="buses" type="bus" route="r" begin="0" end="300" period="6" departLane="0"/>'
        '<flow id="cars" type="car" route="r" begin="0" end="300" vehsPerHour="1800" departLane="random"/>'
        '<vehicle id="ego" route="r" depart="15" departLane="1" departSpeed="max"/></routes>')
    (tmp_path / "bus.sumocfg").write_text(
        '<configuration><input><net-file value="bus.net.xml"/><route-files value="bus.rou.xml"/>'
        '</input><time><step-length value="0.1"/></time></configuration>')
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(tmp_path / "bus.sumocfg")])
    lanes: list[tuple[str, int, bool]] = []
    try:
        res = drive(conn, "ego", until_s=400.0, on_step=lambda st: st.status == DRIVING and lanes.append(
            (st.edge_id, st.lane_index, st.perception["right_isValid"])))
    finally:
        conn.close()
    assert res.end_reason == ARRIVED and not res.collided
    assert all(lane >= 1 for edge, lane, _ in lanes if not edge.startswith(":"))
    assert all(not right for edge, lane, right in lanes if lane == 1 and not edge.startswith(":"))
    assert any(edge == "bc" for edge, _, _ in lanes)


def test_collision_removal_is_a_terminal_status(studies: dict[str, Any]) -> None:
    """A study removing collided vehicles (--collision.action remove): a SUMO car driven into
    the ego from behind ends the run with status 'collided' (not 'arrived'), no exception."""
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(studies["merge"].sumocfg), "--collision.action", "remove"])
    try:
        while "ego" not in conn.vehicle.getIDList():
            conn.simulationStep()
        ctl = SILController(conn, "ego")
        conn.vehicle.add("rammer", "ramp_on", departLane="0", departPos="0", departSpeed="0")
        for _ in range(30):
            ctl.step()
            conn.simulationStep()
        follower = conn.vehicle.getFollower("ego", 100.0)
        if follower and follower[0] and follower[0] != "rammer":
            conn.vehicle.remove(follower[0])
        lane, pos = conn.vehicle.getLaneID("ego"), conn.vehicle.getLanePosition("ego")
        conn.vehicle.setSpeedMode("rammer", 0)
        conn.vehicle.moveTo("rammer", lane, pos - 6.0)
        conn.vehicle.setSpeed("rammer", 45.0)
        statuses = []
        for _ in range(30):
            conn.simulationStep()
            statuses.append(ctl.step().status)
            if statuses[-1] != DRIVING:
                break
    finally:
        conn.close()
    assert statuses[-1] == "collided"


@pytest.mark.parametrize("dropped, start_lane, rule", [("right", 0, "llc_isMandatory"),
                                                       ("left", 2, "rlc_isMandatory")])
def test_lane_drop_while_sil_drives_in_the_ending_lane(tmp_path: Path, dropped: str, start_lane: int,
                                                       rule: str) -> None:
    """A netconvert road whose lane count drops 3 -> 2 (the right or the left lane ends) after
    600 m, with SUMO traffic in the other lanes; ego starts in the lane that ends. SIL's own
    mandatory-merge rule (not the plug-in's route fallback) takes it out in time, through a gap
    its gap rules accept: it arrives without a collision, never on the dropped lane's end."""
    import subprocess

    from sumolib import checkBinary

    (tmp_path / "d.nod.xml").write_text(
        '<nodes><node id="a" x="0" y="0"/><node id="b" x="600" y="0"/><node id="c" x="1800" y="0"/></nodes>')
    (tmp_path / "d.edg.xml").write_text(
        '<edges><edge id="ab" from="a" to="b" numLanes="3" speed="27.8" width="3.5"/>'
        '<edge id="bc" from="b" to="c" numLanes="2" speed="27.8" width="3.5"/></edges>')
    kept = (1, 2) if dropped == "right" else (0, 1)
    (tmp_path / "d.con.xml").write_text(
        "<connections>" + "".join(f'<connection from="ab" to="bc" fromLane="{f}" toLane="{t}"/>'
                                  for t, f in enumerate(kept)) + "</connections>")
    subprocess.run([checkBinary("netconvert"), "-n", "d.nod.xml", "-e", "d.edg.xml", "-x", "d.con.xml",
                    "--no-turnarounds", "true", "-o", "d.net.xml"], cwd=tmp_path, check=True,
                   capture_output=True)
    lanes = " ".join(str(k) for k in kept)
    (tmp_path / "d.rou.xml").write_text(
        '<routes><vType id="car" length="4.5" maxSpeed="30" sigma="0.5"/><route id="r" edges="ab bc"/>'
        + "".join(f'<flow id="f{k}" type="car" route="r" begin="0" end="200" vehsPerHour="900" '
                  f'departLane="{k}" departSpeed="max"/>' for k in lanes.split())
        + f'<vehicle id="ego" route="r" depart="30" departLane="{start_lane}" departSpeed="max"/></routes>')
    (tmp_path / "d.sumocfg").write_text(
        '<configuration><input><net-file value="d.net.xml"/><route-files value="d.rou.xml"/>'
        '</input><time><step-length value="0.1"/></time></configuration>')
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(tmp_path / "d.sumocfg"), "--collision.action", "warn"])
    try:
        log = Log(conn)
        res = drive(conn, "ego", until_s=400.0, on_step=log)
    finally:
        conn.close()
    assert res.end_reason == ARRIVED and not res.collisions and not res.overlaps and not log.violations
    on_ab = [s for s in log.steps if s.status == DRIVING and s.edge_id == "ab"]
    assert on_ab[0].lane_index == start_lane and on_ab[-1].lane_index != start_lane
    ending = [s for s in on_ab if s.lane_index == start_lane]
    assert not ending[0].perception["lane_isEnding"] and ending[-1].perception["lane_isEnding"]
    assert any(s.reason == "sil" and s.decision.explanation.winner_rule == rule for s in ending)
    # It left the lane with room to spare (the lane is 600 m long; its end is at the junction).
    assert ending[-1].perception.lane_remaining_m > 20.0
    assert not any(s.reason == "route" for s in on_ab)
    assert "bc" in log.edges
