"""SIL inside SUMO studies at the study's own step length (0.1-1 s), with and
without the sublane model: steady speed on a free road within the vehicle's own limits, red
lights without SUMO's emergency stops (h19), lane changes SUMO executes, teleports reported on
the step, a stopped vehicle passed on the right (h20), SUMO's own counts in the metrics, and
``SILFleet`` over a penetration rate. Every figure asserted is measured by SUMO or from it."""
from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

import pytest

from sil_sumo.plugin import ARRIVED, DRIVING, TELEPORTED
from sil_sumo.plugin.attach import drive
from sil_sumo.plugin.compare import compare, run_study
from sil_sumo.plugin.fleet import FleetSelection, SILFleet
from sil_sumo.plugin.params import ControllerParams, PluginParams
from sil_sumo.plugin.studies import grid_study, interchange_study, merge_study
from sil_sumo.plugin.sumo_log import LOG_OPTIONS, read_message_log
from sil_sumo.sim.session import import_libsumo

pytestmark = pytest.mark.e2e


def _drive(cfg: Path, extra: list[str], log: Path, until_s: float = 900.0, vehicle: str = "ego",
           params: ControllerParams | None = None):
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(cfg), *LOG_OPTIONS(log), *extra])
    steps: list = []
    try:
        res = drive(conn, vehicle, until_s=until_s, on_step=steps.append, params=params)
    finally:
        conn.close()
    return res, steps, read_message_log(log).of(vehicle), None


@pytest.mark.parametrize("step_s,sublane", [(0.5, False), (1.0, False), (1.0, True)])
def test_free_road_speed_is_steady_and_within_the_vtype_limits(tmp_path: Path, step_s: float,
                                                                sublane: bool) -> None:
    # The ego alone on the motorway, departing (33.9 m/s) faster than the paper's V_d (30.6 m/s)
    # it drives here (issue: stdev 1.06 m/s at 0.5 s, 3.16 at 1 s; +3 m/s^2 against the
    # vType's 2.6).
    st = merge_study(tmp_path, step_length_s=step_s, main_veh_per_hour=1, ramp_veh_per_hour=1,
                     ego_route="up acc down on", ego_depart_s=5)
    extra = ["--lateral-resolution", "0.3"] if sublane else []
    paper_speed = ControllerParams(plugin=PluginParams(vehicle_desired_speed=False))
    res, steps, counts, _ = _drive(st.sumocfg, extra, tmp_path / "m.log", params=paper_speed)
    assert res.end_reason == ARRIVED
    driving = [s for s in steps if s.status == DRIVING]
    assert driving[0].speed_mps - driving[-1].speed_mps > 3.0      # it did slow down
    free = [s.speed_mps for s in driving if s.time_s > res.depart_time_s + 30]
    assert len(free) > 50 and statistics.pstdev(free) < 0.3
    dv = [b.speed_mps - a.speed_mps for a, b in zip(driving, driving[1:])]
    assert max(dv) <= 2.6 * step_s + 1e-6          # SUMO's default passenger accel
    assert min(dv) >= -4.5 * step_s - 1e-6         # and decel
    assert counts["sumo_emergency_braking"] == 0


@pytest.mark.parametrize("step_s", [0.5, 1.0])
def test_red_lights_stop_on_the_line_without_emergency_stops(tmp_path: Path, step_s: float) -> None:
    st = grid_study(tmp_path, step_length_s=step_s)
    res, steps, counts, _ = _drive(st.sumocfg, [], tmp_path / "m.log")
    assert res.end_reason == ARRIVED
    assert counts["sumo_red_light_emergency_stops"] == 0 and counts["sumo_emergency_braking"] == 0
    said = [s.explanation for s in steps if s.status == DRIVING and "stop: signal red in" in s.explanation]
    assert said and all("(h19)" in e for e in said)
    # It waited at a red light (stood still) and went on.
    assert any(s.status == DRIVING and s.speed_mps < 0.1 and "signal red" in s.explanation for s in steps)


@pytest.mark.parametrize("step_s", [0.5, 1.0])
def test_no_speed_see_saw_through_the_city(tmp_path: Path, step_s: float) -> None:
    # The grid loop: turns onto slower junction lanes, lights, queues. Today's code alternated
    # its acceleration 52 (0.5 s) / 85 (1 s) times by more than 0.5 m/s^2, at up to 25 m/s^2.
    st = grid_study(tmp_path, step_length_s=step_s)
    res, steps, counts, _ = _drive(st.sumocfg, [], tmp_path / "m.log")
    assert res.end_reason == ARRIVED
    d = [s for s in steps if s.status == DRIVING]
    acc = [(b.speed_mps - a.speed_mps) / step_s for a, b in zip(d, d[1:])]
    flips = sum(1 for x, y in zip(acc, acc[1:]) if x * y < 0 and abs(x) > 0.5 and abs(y) > 0.5)
    assert flips <= 15
    # Braking beyond the vType's decel (4.5) only where the explanation names an emergency.
    hard = [a for a, x in zip(d, acc) if x < -4.5 - 1e-6]
    assert all(s.limit.startswith("emergency") for s in hard)
    assert max(acc) <= 2.6 + 1e-6


@pytest.mark.parametrize("resolution", ["0.3", "0.8"])
def test_lane_changes_execute_under_the_sublane_model(tmp_path: Path, resolution: str) -> None:
    # A slow car ahead in the right lane, the left lane empty: SIL asks to pass (h6). With
    # laneChangeMode 768 SUMO's sublane model never carried the request out (128 requests in
    # 400 s, the ego stayed behind); with 512 it passes and arrives.
    st = merge_study(tmp_path, step_length_s=0.5, main_veh_per_hour=1, ramp_veh_per_hour=1,
                     ego_route="up acc down on", ego_depart_lane="0", ego_depart_s=5)
    add = tmp_path / "slow.add.xml"
    add.write_text("""<additional><vType id="slow" length="5" maxSpeed="12" speedDev="0"/>
  <route id="slow_route" edges="up acc down on"/>
  <vehicle id="slow" type="slow" route="slow_route" depart="0" departLane="0" departPos="300" departSpeed="12"/>
</additional>""", encoding="utf-8")
    res, steps, counts, _ = _drive(st.sumocfg, ["-a", str(add), "--lateral-resolution", resolution],
                                   tmp_path / "m.log", until_s=400.0)
    assert res.end_reason == ARRIVED and res.lane_changes >= 1 and res.expired_lane_requests == 0
    assert res.time_s < 200.0
    assert counts["sumo_teleports"] == 0 and counts["sumo_emergency_braking"] == 0


def _blocker(folder: Path, lane: str, pos_m: float, route: str) -> Path:
    add = folder / "blocker.add.xml"
    add.write_text(f"""<additional>
  <vType id="stopped_truck" vClass="truck" length="12"/>
  <route id="blocker_route" edges="{route}"/>
  <vehicle id="blocker" type="stopped_truck" route="blocker_route" depart="0" departLane="{lane[-1]}"
           departPos="{pos_m - 20:g}" departSpeed="0">
    <stop lane="{lane}" endPos="{pos_m:g}" duration="100000"/>
  </vehicle>
</additional>
""", encoding="utf-8")
    return add


def test_teleport_is_reported_on_the_step_sumo_starts_it(tmp_path: Path) -> None:
    # A truck stands on the one-lane ramp; SUMO teleports the waiting ego after 5 s.
    st = merge_study(tmp_path, step_length_s=0.5, main_veh_per_hour=1, ramp_veh_per_hour=1)
    add = _blocker(tmp_path, "ramp_0", 300.0, "ramp acc down on")
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(st.sumocfg), "-a", str(add), "--time-to-teleport", "5"])
    try:
        from sil_sumo.plugin.attach import wait_for_departure
        from sil_sumo.plugin.controller import SILController

        wait_for_departure(conn, "ego", None)
        ctl = SILController(conn, "ego")
        while True:
            s = ctl.step()
            if s.terminal:
                break
            conn.simulationStep()
            teleporting = "ego" in conn.simulation.getStartingTeleportIDList()
            if teleporting:
                s = ctl.step()
                break
        assert teleporting and s.status == TELEPORTED
    finally:
        conn.close()


def test_a_stopped_vehicle_is_passed_on_the_right(tmp_path: Path) -> None:
    # The ego drives in the left lane of the 3-lane motorway; a truck stands there ahead. No left
    # lane: before h20 SIL waited behind it for ever.
    st = merge_study(tmp_path, step_length_s=0.5, main_veh_per_hour=1, ramp_veh_per_hour=1,
                     ego_route="up acc down on", ego_depart_lane="2", ego_depart_s=5)
    add = _blocker(tmp_path, "up_2", 900.0, "up acc down on")
    res, steps, counts, _ = _drive(st.sumocfg, ["-a", str(add)], tmp_path / "m.log")
    assert res.end_reason == ARRIVED and res.time_s < 200.0
    winners = [s.decision.explanation.winner_rule for s in steps if s.status == DRIVING]
    assert "rlcBlocked_isBetter" in winners


def test_attach_metrics_carry_sumo_counts(tmp_path: Path) -> None:
    from sil_sumo.cli import main

    st = grid_study(tmp_path / "grid", step_length_s=1.0)
    assert main(["attach", "--sumocfg", str(st.sumocfg), "--vehicle", "ego", "--out", str(tmp_path / "out")]) == 0
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["end_reason"] == "arrived"
    assert m["sumo_red_light_emergency_stops"] == 0 and m["sumo_emergency_braking"] == 0
    assert m["sumo_teleports"] == 0 and m["sumo_collisions"] == 0


def test_fleet_against_sumo_on_the_grid(tmp_path: Path) -> None:
    # 15 % of the grid's vehicles (seeded): SIL no worse than SUMO's own model for them.
    st = grid_study(tmp_path, step_length_s=1.0, end_s=400.0)
    sel = FleetSelection(fraction=0.15, seed=1)
    sumo = run_study(st.sumocfg, sel, sil=False, until_s=500.0)
    sil = run_study(st.sumocfg, sel, sil=True, until_s=500.0)
    assert set(sumo.vehicles) == set(sil.vehicles) and len(sil.vehicles) >= 10
    c = compare(sumo, sil)
    assert c["eb_sil"] <= c["eb_sumo"] and c["red_sil"] == 0 and c["teleports_sil"] == 0
    assert c["collisions_sil"] == 0 and c["sil_unfinished"] == 0
    assert c["free_stdev_max_mps"] < 0.3


def test_fleet_selection_is_seeded_and_order_free() -> None:
    a = FleetSelection(fraction=0.2, seed=3)
    ids = [f"v{i}" for i in range(2000)]
    picked = {i for i in ids if a.chosen(i, "car")}
    assert 300 < len(picked) < 500
    assert picked == {i for i in reversed(ids) if a.chosen(i, "car")}
    assert picked != {i for i in ids if FleetSelection(fraction=0.2, seed=4).chosen(i, "car")}
    typed = FleetSelection(vtypes=frozenset({"truck"}))
    assert typed.chosen("x", "truck") and not typed.chosen("x", "car")


def _wheel_study(tmp_path: Path, name: str) -> Path:
    """A copy of a study shipped in the eclipse-sumo wheel (sumo/tools/game/): its outputs
    land in tmp_path, not in the installed package."""
    import shutil

    import sumo

    src = Path(sumo.__file__).parent / "tools" / "game"
    shutil.copytree(src / name, tmp_path / name)
    for f in (f"{name}.sumocfg", "input_additional.add.xml"):
        shutil.copy(src / f, tmp_path / f)
    return tmp_path / f"{name}.sumocfg"


@pytest.mark.parametrize("name,step_s,end_s", [("A10KW", "1.0", 200.0), ("fkk_in", "0.5", 180.0)])
def test_fleet_in_the_wheels_own_studies(tmp_path: Path, name: str, step_s: str, end_s: float) -> None:
    # The A10KW motorway (ramps, a 7.8 m edge where the lane must change: SUMO emergency-
    # stopped SIL cars there) and Ingolstadt's signalised fkk_in, with their own settings.
    cfg = _wheel_study(tmp_path, name)
    opts = ["--step-length", step_s, "--end", f"{end_s:g}"]
    sel = FleetSelection(fraction=0.15, seed=1)
    sumo_run = run_study(cfg, sel, sil=False, extra=opts, until_s=end_s)
    sil_run = run_study(cfg, sel, sil=True, extra=opts, until_s=end_s)
    c = compare(sumo_run, sil_run)
    assert c["vehicles"] >= 5 and sil_run.sil_vehicle_steps > 100
    assert c["eb_sil"] <= c["eb_sumo"] and c["red_sil"] == 0 and c["stops_sil"] <= c["stops_sumo"]
    assert c["teleports_sil"] <= c["teleports_sumo"] and c["collisions_sil"] == 0


@pytest.mark.parametrize("step_s,sublane", [(0.5, False), (1.0, True)])
def test_fleet_on_an_osm_style_motorway_interchange(tmp_path: Path, step_s: float, sublane: bool) -> None:
    # Two motorways crossing on a bridge, slip ramps with deceleration lanes and acceleration
    # lanes that end, written as OSM maps them (one-way carriageways, highway.motorway types)
    # in plain nodes/edges/connections XML through netconvert: 15 % of the vehicles SIL.
    st = interchange_study(tmp_path, step_length_s=step_s, end_s=200.0)
    net = (tmp_path / "interchange.net.xml").read_text()
    assert 'type="highway.motorway_link"' in net and 'id="ramp_E"' in net
    extra = ["--lateral-resolution", "0.3"] if sublane else []
    sel = FleetSelection(fraction=0.15, seed=1, ids=frozenset({st.vehicle_id}))
    sumo_run = run_study(st.sumocfg, sel, sil=False, extra=extra, until_s=500.0)
    sil_run = run_study(st.sumocfg, sel, sil=True, extra=extra, until_s=500.0)
    c = compare(sumo_run, sil_run)
    assert c["vehicles"] >= 30 and c["arrived_both"] == c["vehicles"]
    assert c["eb_sil"] <= c["eb_sumo"] and c["stops_sil"] <= c["stops_sumo"]
    assert c["teleports_sil"] == 0 and c["collisions_sil"] == 0 and c["sil_unfinished"] == 0
    assert c["free_stdev_max_mps"] < 0.3
    # The ego's route (INTERCHANGE_EGO_ROUTE): deceleration lane, slip ramp, acceleration lane
    # that ends; it merged (no teleport, no lane-end stop) within 1.2x SUMO's time.
    assert sil_run.vehicles[st.vehicle_id].travel_s < 1.2 * sumo_run.vehicles[st.vehicle_id].travel_s


def _fleet_steps(cfg: Path, until_s: float, extra: list[str] | None = None, fraction: float = 0.3,
                 **fleet: Any) -> list[dict]:
    """Every ControlStep record of a SILFleet over ``fraction`` of the vehicles until ``until_s``."""
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(cfg), "--no-step-log", "true", *(extra or [])])
    out: list[dict] = []
    try:
        f = SILFleet(conn, FleetSelection(fraction=fraction, seed=1), **fleet)
        while conn.simulation.getTime() < until_s:
            conn.simulationStep()
            out += [st.as_dict() for st in f.step()]
    finally:
        conn.close()
    return out


def test_subscriptions_give_the_getters_decisions_step_by_step(tmp_path: Path) -> None:
    # The fleet reads each vehicle's own values (variable subscriptions) and, with context,
    # its neighbours' speeds and lateral positions (context subscriptions, lanes filter): the
    # decisions, speeds commanded and explanations are those of the getters, step by step.
    st = interchange_study(tmp_path, step_length_s=0.5, end_s=120.0)
    getters = _fleet_steps(st.sumocfg, 120.0, subscriptions=False)
    assert len(getters) > 2000 and any(r.get("lane_action") in ("LLC", "RLC") for r in getters)
    assert _fleet_steps(st.sumocfg, 120.0, subscriptions=True) == getters
    assert _fleet_steps(st.sumocfg, 120.0, subscriptions=True, context=True) == getters


def test_a_merge_foe_with_right_of_way_is_yielded_to(tmp_path: Path) -> None:
    # The wheel's ramp study at 0.1 s with the sublane model: a SIL car and a car with right of
    # way entered junction gneJ14's merging lanes together and SUMO teleported the SIL car for
    # the overlap (offramp.13 at 151 s, 15 % SIL). The merge foe is now yielded to before the
    # conflict area, named in the trace; no teleport, no collision (30 % SIL, the first minute).
    cfg = _wheel_study(tmp_path, "ramp")
    extra = ["--step-length", "0.1", "--end", "200", "--lateral-resolution", "0.3"]
    steps = _fleet_steps(cfg, 60.0, extra, fraction=0.3)
    ends = {r["vehicle"]: r["status"] for r in steps if r["status"] != DRIVING}
    assert ends and TELEPORTED not in ends.values() and "collided" not in ends.values()
    said = [r for r in steps if "yield: " in r.get("explanation", "")]
    assert said and all("right of way at the merge" in r["explanation"] for r in said)
    # It waited for the foe: slower while yielding than its speed before it.
    first = said[0]
    before = [r["speed_mps"] for r in steps if r.get("vehicle") == first["vehicle"]
              and r["status"] == DRIVING and r["t"] < first["t"]]
    assert min(r["speed_mps"] for r in said if r["vehicle"] == first["vehicle"]) < before[-1]


def test_a_car_sumo_may_insert_behind_is_judged_before_a_sublane_change(tmp_path: Path) -> None:
    # The wheel's ramp study at 0.5 s with the sublane model, 15 % SIL (the matrix cell): SIL
    # car highway1.53, inserted at 8.8 m/s at the start of gneE2 (a source edge), began a left
    # change at once (nobody behind: nobody existed yet); straddling both lanes 1.5 s later it
    # was not seen by SUMO's insertion, which put highway1.54 at 28 m/s 12 m behind it in lane
    # 1: a rear-end collision and a teleport at 79.5 s. The rules now see the car SUMO may
    # insert at the start of the adjacent lane (``sil_sumo.plugin.insertion``) and name it.
    from sil_sumo.plugin.insertion import PHANTOM_PREFIX

    cfg = _wheel_study(tmp_path, "ramp")
    conn = import_libsumo()
    conn.start(["sumo", "-c", str(cfg), "--no-step-log", "true", "--step-length", "0.5", "--end", "300",
                "--lateral-resolution", "0.3"])
    teleported: list[str] = []
    named = 0
    try:
        fleet = SILFleet(conn, FleetSelection(fraction=0.15, seed=1))
        while conn.simulation.getTime() < 100.0:
            conn.simulationStep()
            teleported += conn.simulation.getStartingTeleportIDList()
            for st in fleet.step():
                scene = st.as_dict().get("scene", {})
                named += any(str(v["id"]).startswith(PHANTOM_PREFIX) for v in scene.values())
        ends = {vid: st.status for vid, st in fleet.finished.items()}
    finally:
        conn.close()
    assert teleported == [] and "collided" not in ends.values()
    assert named > 0
