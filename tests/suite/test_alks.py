"""The ALKS OpenSCENARIO scenarios as suite cases, and their run through libsumo (e2e)."""
from __future__ import annotations

import json
import math

import pytest

from converters import openscenario as osc
from sil_sumo.cli import main
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.scenario import load_scenario
from sil_sumo.episode.recorder import scenario_token
from sil_sumo.suite import alks
from sil_sumo.suite.case import LaneChangeAction, LaneOffsetAction, SpeedAction
from sil_sumo.suite.runtime import run_case

AV = load_scenario(alks.AlksParams().av_scenario).av
CAR_CENTRE_X_M = 1.4          # catalogs/vehicles: car and car_ego, BoundingBox Center x
CAR_LENGTH_M = 5.0


def _sc(key: str) -> alks.AlksScenario:
    return alks.load(key)


def test_catalogue_has_the_15_concrete_scenarios():
    cat = alks.catalogue()
    concrete = [s for s in cat if not s.key.endswith("ref")]
    assert len(concrete) == 15 and len({s.template for s in concrete}) == 15
    assert _sc("4.4_2").variation == _sc("4.4_1").variation   # the 4.4_1 file holds 4.4_2's sets
    assert _sc("4.3_2ref").template == _sc("4.3_2").template
    assert all(s.variation is not None for s in cat)


def test_cut_in_maps_onto_the_case_model():
    a = {"Ego_InitSpeed_Ve0_kph": "50.0", "CutInVehicle_RelativeInitSpeed_Ve0_Vo0_kph": "-20.0",
         "CutInVehicle_HeadwayDistanceTrigger_dx0_m": "20.0", "CutInVehicle_InitPosition_RelativeLaneId": "1",
         "CutInVehicle_LaneChange_MaxLateralVelocity_Vy_mps": "1.5", "CutInVehicle_Acceleration_Rate_mps2": "1.5"}
    c = alks.to_case(_sc("4.4_1"), a, 7, 3)
    assert c.ego.start.speed_mps == pytest.approx(50 / 3.6) and c.ego.desired_speed_mps == pytest.approx(50 / 3.6)
    (cut,) = c.actors
    assert cut.start.lane == c.ego.start.lane + 1          # dLane +1 = left
    assert cut.start.speed_mps == pytest.approx(30 / 3.6)
    # reference points 20 + 10 s x 20 km/h apart; both boxes' centres sit 1.4 m ahead of them
    assert cut.start.ds_m == pytest.approx(20.0 + 10 * 20 / 3.6)
    lc, acc = (m.action for m in cut.maneuvers)
    assert isinstance(lc, LaneChangeAction) and lc.relative_to == "ego" and lc.target_lane == 0
    assert lc.value == pytest.approx(1.5 * 2 / math.pi)    # peak 1.5 m/s -> the sinusoid's mean rate
    assert isinstance(acc, SpeedAction) and acc.target_mps == pytest.approx(40 / 3.6) and acc.value == 1.5
    trig = cut.maneuvers[0].trigger
    assert (trig.kind, trig.value, trig.rule, trig.of) == ("distance", 20.0, "lt", "ego")
    assert (c.stop_after, c.stop_delay_s) == ("CutInVehicle/CutInAction", 10.0)
    assert c.id == "alks/4.4_1/7" and c.seed == 3 and dict(c.params)["CutInVehicle_InitPosition_RelativeLaneId"] == 1.0


def test_lead_vehicle_at_the_time_gap_of_the_distance_action():
    c = alks.to_case(_sc("4.3_2"), {"Ego_InitSpeed_Ve0_kph": "40.0", "LeadVehicle_Init_HeadwayTime_s": "1.4",
                                    "LeadVehicle_Deceleration_Rate_mps2": "6.0"}, 1, 0)
    (lead,) = c.actors
    assert lead.start.ds_m == pytest.approx(1.4 * 40 / 3.6 + 0.5 * (AV.length_m + CAR_LENGTH_M))
    brake = lead.maneuvers[0]
    assert brake.trigger.kind == "time" and brake.trigger.value == 10.0
    assert brake.action.target_mps == 0.0 and brake.action.value == 6.0
    assert c.stop_after == "LeadVehicle/BrakeAction" and c.stop_delay_s == 10.0


def test_swerve_duration_from_the_maximum_lateral_acceleration():
    c = alks.to_case(_sc("4.1_2"), {}, 0, 0)
    offs = [m.action for m in c.actors[0].maneuvers]
    assert [o.offset_m for o in offs] == [1.5, 0.0, -1.5, 0.0] and all(isinstance(o, LaneOffsetAction) for o in offs)
    # d/2 (1 - cos(pi t/T)) peaks at d pi^2 / (2 T^2) = 0.3 m/s^2 for d = 1.5 m
    assert offs[0].value == pytest.approx(math.pi * math.sqrt(1.5 / (2 * 0.3)))
    assert [m.trigger.delay_s for m in c.actors[0].maneuvers] == [0.0, 5.0, 0.0, 5.0]


def test_crossing_pedestrian_trajectory_is_a_timed_lateral_move():
    c = alks.to_case(_sc("4.2_3"), {"Ego_InitSpeed_Ve0_kph": "30.0"}, 0, 0)
    (ped,) = c.actors
    assert ped.vclass == "ignoring" and ped.start.speed_mps == 0.0
    move = ped.maneuvers[0]
    assert move.trigger.kind == "headway" and move.trigger.value == pytest.approx(5.0 / (5 / 3.6))
    assert isinstance(move.action, LaneChangeAction) and move.action.shape == "linear"
    assert move.action.value == pytest.approx(2 * 5.0 / (5 / 3.6))
    assert move.action.target_offset_m - ped.start.offset_m == pytest.approx(10.0)


@pytest.mark.parametrize("key, assignment, reason", [
    ("4.2_3", {"Ego_InitPosition_LaneId": "4"}, "left-hand-traffic lane"),
])
def test_what_cannot_run_says_why(key, assignment, reason):
    with pytest.raises(alks.Unsupported, match=reason):
        alks.to_case(_sc(key), assignment, 0, 0)


def test_selection_is_seeded_and_counts_what_it_discards():
    a, b = alks.select(_sc("4.5_1"), seed=4), alks.select(_sc("4.5_1"), seed=4)
    assert [c.params for c in a.cases] == [c.params for c in b.cases]
    assert len(a.cases) == 1 + alks.AlksParams().sample_per_scenario
    assert a.valid + a.discarded == a.grid and a.discarded > 0
    valid = osc.expand(osc.read_variation(_sc("4.5_1").variation)).valid
    assert all(c.extra["assignment"] == valid[c.index - 1] for c in a.cases[1:])


def test_e2e_emergency_brake_runs_in_sumo_to_its_stop_trigger():
    """4.3_2 from its own file through libsumo with SIL: the lead brakes at 10 s at 9.81 m/s^2
    from 60 km/h; the file stops 10 s after the brake action completes."""
    c = alks.to_case(_sc("4.3_2"), {}, 0, 0)
    r = run_case(c, "sil")
    assert r.status == "ok" and not r.collided
    assert r.end_reason == "data_end"
    assert r.time_s == pytest.approx(10.0 + (60 / 3.6) / 9.81 + 10.0, abs=0.1)
    v = 60 / 3.6
    lead_stop_m = c.actors[0].start.ds_m + 10.0 * v + v * v / (2 * 9.81)   # from the ego's start
    # SIL either stayed behind the stopped lead or changed lanes around it
    assert r.lane_changes >= 1 or r.distance_m < lead_stop_m - 0.5 * (AV.length_m + CAR_LENGTH_M)
    assert r.lane_changes >= 1 or r.min_gap_m > 0


def test_e2e_cli_runs_one_scenario_and_resumes(tmp_path, capsys):
    out = tmp_path / "alks"
    assert main(["suite", "alks", "--policy", "sil", "--scenario", "4.6_2", "--out", str(out), "--explain"]) == 0
    traces = sorted(p.name for p in (out / "traces" / "4.6_2" / "sil" / "explanations").glob("*.jsonl"))
    # Record names carry the whole key, the suite's scenario key included.
    assert traces == [f"{scenario_token('alks/4.6_2')}__l2r_scripted_sil_s0_e{i}.jsonl" for i in (0, 1, 2)]
    assert traces[0].startswith("alks-4.6_2-")
    rows = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert {r["policy"] for r in rows} == {"sil", "cc"} and len(rows) == 2 * 3   # concrete + 2 variations
    assert all(r["scenario"] == "alks/4.6_2" and r["status"] == "ok" for r in rows)
    table = (out / "alks_table.md").read_text()
    assert "4.6_2 lateral_detection_range" in table and "time:" in capsys.readouterr().out
    assert main(["suite", "alks", "--policy", "sil", "--scenario", "4.6_2", "--out", str(out)]) == 0
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 6


def test_cli_unknown_scenario_is_one_line_exit_2(tmp_path, capsys):
    assert main(["suite", "alks", "--policy", "sil", "--scenario", "9.9_9", "--out", str(tmp_path)]) == 2
    assert "9.9_9" in capsys.readouterr().err


def test_speed_rates_respect_the_catalog_performance():
    """The truck's Performance: maxDeceleration 6, maxAcceleration 4 m/s^2 (catalogs/vehicles)."""
    c = alks.to_case(_sc("4.3_2ref"), {"LeadVehicle_Model": "truck", "LeadVehicle_Deceleration_Rate_mps2": "9.0"}, 1, 0)
    assert c.actors[0].maneuvers[0].action.value == 6.0
    car = alks.to_case(_sc("4.3_2ref"), {"LeadVehicle_Deceleration_Rate_mps2": "9.0"}, 1, 0)
    assert car.actors[0].maneuvers[0].action.value == 9.0
    up = alks.to_case(_sc("4.4_1"), {"CutInVehicle_Model": "truck", "CutInVehicle_Acceleration_Rate_mps2": "-4.5",
                                     "Ego_InitSpeed_Ve0_kph": "40", "CutInVehicle_RelativeInitSpeed_Ve0_Vo0_kph": "-20"}, 1, 0)
    assert up.actors[0].maneuvers[1].action.value == 4.0      # 20 -> 40 km/h: accelerating, capped at 4


@pytest.mark.parametrize("kind", ["dnnil", "bcmdn", "gail"])
def test_e2e_neural_policies_run_an_alks_case_when_their_checkpoint_exists(tmp_path, monkeypatch, kind):
    """No checkpoint: the ALKS run lists the policy as not run; with one (untrained, seeded
    weights here: this tests the plumbing, not the driving), it drives an ALKS case in SUMO."""
    import torch

    from sil_sumo.core.perception import FEATURE_NAMES
    from sil_sumo.experiments.alks import runnable_policies
    from sil_sumo.policies.checkpoint import save_checkpoint
    from sil_sumo.policies.networks import BCMDN, DNNIL, ActorCritic
    from sil_sumo.policies.neural import default_checkpoint

    monkeypatch.setenv("SIL_SUMO_MODELS", str(tmp_path / "models"))
    av = alks.AlksParams().av_scenario
    todo, skipped = runnable_policies([kind], av)
    assert todo == ["cc"] and kind in skipped and "no checkpoint" in skipped[kind]
    torch.manual_seed(0)
    n = len(FEATURE_NAMES)
    model = {"dnnil": DNNIL, "bcmdn": BCMDN, "gail": ActorCritic}[kind](n)
    args = {"n_in": n, "hidden": [128, 128]}
    if kind == "bcmdn":
        args.update(n_components=model.k, temperature=1.0, sigma_eps=model.sigma_eps)
    save_checkpoint(default_checkpoint(kind, load_scenario(av)), kind, model, args, data_hash="test", config={})
    assert runnable_policies([kind], av) == ([kind, "cc"], {})
    r = run_case(alks.to_case(_sc("4.6_1"), {}, 0, 0), kind)
    assert r.status == "ok" and r.policy == kind and r.steps > 0


def test_e2e_sumo_driven_ego_keeps_the_alks_set_speed():
    """'idm' (SUMO drives the AV): its desired speed is the case's V_d (the file's 60 km/h),
    not the lane's speed limit (130 km/h on the imported roads)."""
    c = alks.to_case(_sc("4.6_1"), {}, 0, 0)
    r = run_case(c, "idm")
    assert r.status == "ok" and r.mean_speed_mps <= c.ego.desired_speed_mps + 0.05
    assert r.mean_speed_mps > 0.9 * c.ego.desired_speed_mps


def test_e2e_sil_stops_for_the_crossing_pedestrian():
    """4.2_3 at 45 km/h through libsumo: the pedestrian walks from the right lane across the
    AV's. Without h21 SIL swerved left (h6) into its way and sped up (h8) once it left the front
    sector (a side swipe the cc driver avoids); with h21 it stops behind it and drives on."""
    c = alks.to_case(_sc("4.2_3"), {"Ego_InitSpeed_Ve0_kph": "45.0"}, 0, 0)
    r = run_case(c, "sil")
    assert r.status == "ok" and not r.collided, r.end_reason
    assert r.min_gap_m > 0


def _outcome(row: dict) -> dict:
    """A row without its timing (wall time) and where it ran (the code's git fields are the same)."""
    return {k: v for k, v in row.items() if k != "wall_s"}


def test_e2e_two_workers_give_the_rows_of_one(tmp_path, capsys):
    # The same cases through batch.execute on 2 worker processes (each rebuilds its cases from
    # the files: runtime.case_for -> alks.case_for_spec) and in this process: the same rows.
    args = ["suite", "alks", "--policy", "keep", "--scenario", "4.6_2", "4.3_2", "--sample", "1", "--no-rss"]
    assert main([*args, "--out", str(tmp_path / "w1")]) == 0
    assert main([*args, "--workers", "2", "--out", str(tmp_path / "w2")]) == 0
    assert "2 worker(s)" in capsys.readouterr().out
    rows = {}
    for w in ("w1", "w2"):
        got = [json.loads(x) for x in (tmp_path / w / "episodes.jsonl").read_text().splitlines()]
        rows[w] = {(r["scenario"], r["episode"], r["policy"]): _outcome(r) for r in got}
    assert len(rows["w1"]) == 2 * (2 + 2) and {k[0] for k in rows["w1"]} == {"alks/4.6_2", "alks/4.3_2"}
    assert rows["w1"] == rows["w2"]
    assert (tmp_path / "w1" / "alks_table.md").read_text() == (tmp_path / "w2" / "alks_table.md").read_text()


def test_case_for_spec_rebuilds_the_selected_case():
    sel = alks.select(_sc("4.4_1"), seed=3)
    for c in sel.cases[:3]:
        assert alks.case_for_spec("4.4_1", c.index, {}, 3) == c
    with pytest.raises(SilSumoError, match="no case"):
        alks.case_for_spec("4.4_1", sel.valid + 1, {}, 3)


def test_a_case_without_a_row_counts_as_not_run_not_as_failed():
    # A stopped run leaves cases without a row for some policy: the table says so, apart from
    # the runs that failed.
    from sil_sumo.experiments.alks import AlksReport, ScenarioFacts, alks_table, summary

    facts = ScenarioFacts("4.6_2", "lateral_detection_range", 2, 0, 2, (0, 1, 2), 0, "", "")
    ok = {"status": "ok", "collided": False, "at_fault": False, "distance_m": 100.0}
    rows = {("4.6_2", i, p): dict(ok) for i in (0, 1, 2) for p in ("keep", "cc")}
    del rows[("4.6_2", 2, "keep")]
    rows[("4.6_2", 1, "keep")] = {**ok, "status": "failed"}
    rep = AlksReport([facts], ["keep", "cc"], rows=rows)
    keep = next(r for r in summary(rep) if r["policy"] == "keep")
    assert (keep["failed"], keep["missing"]) == (1, 1)
    assert "0 (0/0), 1 failed, 1 not run" in alks_table(rep)
