"""Road outcome heads end to end through libsumo and the learner: states approaching a signal
(stop_forSignal) and behind a standing car (overtake_isSafe) are forked in the plug-in's studies,
labelled by SUMO rollouts, and learned; plus the label functions on hand-made rollouts."""
from __future__ import annotations

import json

from sil_sumo.cli import main as cli_main
from sil_sumo.core.features import FEATURE_INDEX
from sil_sumo.core.params import PerceptionParams
from sil_sumo.episode.outcomes import FORK_SUMO_ARGS, Rollout
from sil_sumo.experiments.outcome_rules import learn_head, read_states
from sil_sumo.plugin.attach import wait_for_departure
from sil_sumo.plugin.controller import SILController
from sil_sumo.plugin.outcomes import (
    RoadFork,
    RoadOutcomeParams,
    RoadSampler,
    blocked_study,
    pass_safe,
    run_road_rollout,
    signal_label,
)
from sil_sumo.sim.session import import_libsumo


def test_signal_label_needs_a_broken_light_and_a_possible_stop():
    go_red = Rollout("go", signal_crossed="r")
    go_green = Rollout("go", signal_crossed="g")
    go_yellow_late = Rollout("go", signal_crossed="y", stoppable_at_yellow=False)
    go_yellow_early = Rollout("go", signal_crossed="y", stoppable_at_yellow=True)
    stop_ok = Rollout("stop", ego_decel_needed_mps2=2.0)
    stop_hard = Rollout("stop", ego_decel_needed_mps2=6.0)
    stop_hit = Rollout("stop", ego_decel_needed_mps2=2.0, collided=True)
    assert signal_label({"go": go_red, "stop": stop_ok}, 4.5)
    assert signal_label({"go": go_yellow_early, "stop": stop_ok}, 4.5)
    assert not signal_label({"go": go_yellow_late, "stop": stop_ok}, 4.5)
    assert not signal_label({"go": go_green, "stop": stop_ok}, 4.5)
    assert not signal_label({"go": go_red, "stop": stop_hard}, 4.5)      # cannot stop: go on
    assert not signal_label({"go": go_red, "stop": stop_hit}, 4.5)
    assert not signal_label({"go": Rollout("go"), "stop": stop_ok}, 4.5)   # the line not reached


def test_pass_safe_weighs_collisions_braking_ttc_and_progress():
    p = RoadOutcomeParams()
    lk = Rollout("lk", progress_m=20.0, min_accel={"a": -1.0}, min_front_ttc_s=1.0)
    good = Rollout("llc", progress_m=60.0, min_accel={"a": -1.0, "b": -2.0})
    assert pass_safe({"lk": lk, "llc": good}, "llc", True, p)
    assert not pass_safe({"lk": lk, "llc": good}, "llc", False, p)          # no lane
    assert not pass_safe({"lk": lk, "llc": Rollout("llc", progress_m=60.0, collided=True)}, "llc", True, p)
    assert not pass_safe({"lk": lk, "llc": Rollout("llc", progress_m=60.0, min_accel={"b": -4.0})}, "llc", True, p)
    assert not pass_safe({"lk": lk, "llc": Rollout("llc", progress_m=60.0, min_back_ttc_s=0.8)}, "llc", True, p)
    assert not pass_safe({"lk": lk, "llc": Rollout("llc", progress_m=22.0)}, "llc", True, p)   # no gain


def test_road_fork_restores_the_study_exactly(tmp_path):
    """A fresh load at the saved state reproduces a rollout exactly (a pass, SUMO's RNG included)."""
    st = blocked_study(tmp_path, seed=3)
    conn = import_libsumo()
    args = ["-c", str(st.sumocfg), *FORK_SUMO_ARGS, "--no-step-log", "true", "--no-warnings", "true"]
    conn.start(["sumo", *args])
    try:
        wait_for_departure(conn, "ego", None)
        ctl = SILController(conn, "ego")
        for _ in range(40):
            ctl.step()
            conn.simulationStep()
        fork = RoadFork(conn, ctl, str(tmp_path / "fork.xml"), args)
        p = RoadOutcomeParams(horizon_s=3.0)
        side = "llc" if conn.vehicle.getLaneIndex("ego") < 2 else "rlc"
        runs = []
        for _ in range(2):
            fork.restore()
            r = run_road_rollout(conn, "ego", side, p, PerceptionParams())
            runs.append((r.steps, r.progress_m, r.min_accel, conn.vehicle.getPosition("ego")))
        assert runs[0][0] == 30 and runs[0][1] > 0 and runs[0] == runs[1]
        fork.restore()
        fork.restore_controller()
        assert ctl.step().status == "driving"
    finally:
        conn.close()


def _mixed(sampler: RoadSampler, seeds: list[int], head: str, least: int, most: int) -> list:
    states = []
    for st in sampler.states(seeds, most):
        states.append(st)
        labels = [s.labels[head] for s in states]
        if len(states) >= least and any(labels) and not all(labels):
            break
    return states


def test_stop_for_signal_states_labels_and_rule(tmp_path, capsys):
    """The grid study: states approaching a light, rollouts go / stop, the label recomputed from
    them, SIL's loop continuing past each fork; then the CLI learns the rule from the file."""
    sampler = RoadSampler("signals", RoadOutcomeParams(fork_probability=0.5, green_factor=0.3))
    states = _mixed(sampler, [1], "stop_forSignal", 8, 30)
    assert len(states) >= 8
    labels = [s.labels["stop_forSignal"] for s in states]
    assert any(labels) and not all(labels)
    times = [s.time_s for s in states]
    assert times == sorted(times) and len({round(s.features[FEATURE_INDEX["signalDist_m"]]) for s in states}) > 3
    for s in states:
        assert set(s.rollouts) == {"go", "stop"} and s.rollouts["go"].signal_state in ("r", "y", "g")
        assert s.features[FEATURE_INDEX["signalDist_m"]] <= 80.0 + 1e-6
        assert s.labels["stop_forSignal"] == signal_label(s.rollouts, 4.5)
        pr = s.predicates
        h19 = pr["signal_isRed"] or (pr["signal_isYellow"] and pr["signalDist_isStoppable"])
        assert s.hand["stop_forSignal"] == h19
        if s.labels["stop_forSignal"]:   # going on broke the light, the stop held before the line
            assert s.rollouts["go"].signal_crossed in ("r", "y") and not s.rollouts["stop"].signal_crossed
    path = tmp_path / "states.jsonl"
    path.write_text("\n".join([json.dumps({"info": {"scenarios": {"study/signals": {"states": len(states)}},
                                                    "mode": "plugin"}})]
                              + [json.dumps(s.as_dict()) for s in states]) + "\n")
    back, _ = read_states(path)
    res = learn_head("stop_forSignal", back, tmp_path / "task")
    assert res["states"] == len(states) and res["n_pos"] == sum(labels)
    for f in ("bk.pl", "exs.pl", "bias.pl"):
        assert (tmp_path / "task" / f).is_file()
    assert 0.0 <= res["agreement_learned_hand"] <= 1.0
    assert cli_main(["learn", "--from-outcomes", "stop_forSignal", "--states-file", str(path),
                     "--tasks-dir", str(tmp_path / "cli")]) == 0
    out = capsys.readouterr().out
    assert "% stop_forSignal: +" in out and "agreement learned/hand rule" in out


def test_overtake_states_labels_and_rule(tmp_path):
    """The blocked road: states behind a standing car, rollouts wait / pass left / pass right,
    the label recomputed from them, and a rule learned on front_isStopped's states."""
    p = RoadOutcomeParams(fork_probability=0.5)
    sampler = RoadSampler("blocked", p)
    states = _mixed(sampler, list(range(1, 9)), "overtake_isSafe", 8, 40)
    labels = [s.labels["overtake_isSafe"] for s in states]
    assert len(states) >= 8 and any(labels) and not all(labels)
    for s in states:
        assert s.predicates["front_isStopped"] and set(s.rollouts) == {"lk", "llc", "rlc"}
        for side, valid in (("llc", "left_isValid"), ("rlc", "right_isValid")):
            assert (s.rollouts[side].censored == "no lane") == (not s.predicates[valid])
        want = pass_safe(s.rollouts, "llc", s.predicates["left_isValid"], p) or \
            pass_safe(s.rollouts, "rlc", s.predicates["right_isValid"], p)
        assert s.labels["overtake_isSafe"] == want
        if want:
            best = max(s.rollouts[k].progress_m for k in ("llc", "rlc") if not s.rollouts[k].censored)
            assert best >= s.rollouts["lk"].progress_m + p.progress_gain_m
    res = learn_head("overtake_isSafe", [s.as_dict() for s in states], tmp_path / "task")
    assert res["domain"] == "front_isStopped" and res["states"] == len(states)
    assert not res["rule"] or res["rule"].count("front_isStopped(S)") == res["rule"].count(":-")

