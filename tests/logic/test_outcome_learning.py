"""Learning from outcome labels: learned thresholds, the relevance filter, the best-F-score
objective on a rare-positive task, threshold predicates in a SIL rule base."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest

from sil_sumo.core.features import FEATURE_INDEX, FEATURES, Threshold, feature_vector, parse_threshold
from sil_sumo.core.perception import Ego, Neighbours, perceive
from sil_sumo.core.predicates import ALL_HEADS, PREDICATES
from sil_sumo.logic.ilp import learn
from sil_sumo.logic.knowledge import write_task
from sil_sumo.logic.task import load_task
from sil_sumo.logic.thresholds import (
    FScoreParams,
    ThresholdParams,
    build_task,
    entropy_bits,
    f_beta,
    holds_on,
    learn_fscore,
    learn_thresholds,
    mutual_information_bits,
    relevance_filter,
)

GAP = FEATURE_INDEX["frontGap_m"]


def _data(n: int, boundary_m: float, noise: float, seed: int, busy_too: bool = True):
    """States with random features and predicates; label = front gap below ``boundary_m``
    (and front_isBusy if ``busy_too``), each label flipped with probability ``noise``."""
    rng = random.Random(seed)
    samples, values, labels = [], [], []
    for _ in range(n):
        v = [rng.uniform(0.0, 100.0) for _ in FEATURES]
        s = {p: rng.random() < 0.5 for p in PREDICATES}
        y = v[GAP] < boundary_m and (s["front_isBusy"] or not busy_too)
        if rng.random() < noise:
            y = not y
        samples.append(s)
        values.append(v)
        labels.append(y)
    return samples, values, labels


def test_threshold_name_round_trip_and_units():
    for t in (Threshold("frontGap_m", "lt", 23.5), Threshold("backDv_mps", "ge", -1.2),
              Threshold("frontTtc_s", "lt", 3.0), Threshold("ego_speed_mps", "ge", 30.8)):
        assert parse_threshold(t.name) == t
        assert t.negation.negation == t
    assert Threshold("frontGap_m", "lt", 23.5).name == "frontGap_m_lt_23p5"
    assert "m" in Threshold("frontGap_m", "lt", 23.5).describe()
    assert parse_threshold("front_isBusy") is None and parse_threshold("fooGap_m_lt_3") is None


def test_threshold_learned_at_the_generating_boundary():
    boundary = 23.4
    _, values, labels = _data(3000, boundary, 0.02, seed=1, busy_too=False)
    cuts = learn_thresholds(values, labels, ThresholdParams(cuts_per_feature=1))
    best, gain = max(cuts, key=lambda c: c[1])
    assert best.feature == "frontGap_m"
    assert abs(best.value - boundary) <= ThresholdParams().grid_m
    # the chosen cut's gain is the entropy drop computed directly
    below = [y for v, y in zip(values, labels) if v[GAP] < best.value]
    above = [y for v, y in zip(values, labels) if v[GAP] >= best.value]
    n = len(labels)
    direct = entropy_bits(sum(labels), n) - len(below) / n * entropy_bits(sum(below), len(below)) \
        - len(above) / n * entropy_bits(sum(above), len(above))
    assert gain == pytest.approx(direct)


def test_relevance_filter_keeps_the_informative_and_drops_noise_columns():
    rng = random.Random(3)
    n = 2000
    labels = [rng.random() < 0.3 for _ in range(n)]
    columns = {"signal": [y if rng.random() < 0.9 else not y for y in labels]}
    for j in range(30):
        columns[f"noise{j}"] = [rng.random() < 0.5 for _ in range(n)]
    columns["constant"] = [True] * n
    kept = dict(relevance_filter(columns, labels))
    assert "signal" in kept and "constant" not in kept
    assert not any(k.startswith("noise") for k in kept)
    assert kept["signal"] == pytest.approx(mutual_information_bits(columns["signal"], labels))
    # MI of the label with itself is its entropy
    assert mutual_information_bits(labels, labels) == pytest.approx(entropy_bits(sum(labels), n))


def test_build_task_learns_the_threshold_rule(tmp_path):
    samples, values, labels = _data(2000, 23.4, 0.0, seed=5)
    files, bias = build_task("h", samples, values, labels, "test")
    res = learn(load_task(write_task(tmp_path / "t", files)), noisy=True, max_body=3, max_clauses=2,
                timeout_s=30)
    lits = {(l.predicate, l.positive) for c in res.hypothesis.clauses for l in c}
    assert ("front_isBusy", True) in lits
    thr = [parse_threshold(p) for p, _ in lits if parse_threshold(p)]
    assert thr and all(t.feature == "frontGap_m" and abs(t.value - 23.4) <= 0.5 for t in thr)
    assert res.fp + res.fn <= 0.01 * len(labels)
    # holds_on evaluates the learned program on the states as the learner counted it
    pred = [holds_on(res.hypothesis, s, v) for s, v in zip(samples, values)]
    assert sum(p and y for p, y in zip(pred, labels)) == res.tp
    assert bias.describe([p for p, _ in lits])


def test_fscore_objective_learns_a_rare_rule_mdl_leaves_out(tmp_path):
    """2 % positives (a conjunction) with label noise: the MDL optimum is the empty program or
    weaker; the best-F1 program within 3 x 3 recovers the conjunction; the majority baseline
    predicts 'never' and scores F1 = 0."""
    rng = random.Random(11)
    n = 3000
    samples, values, labels = [], [], []
    for _ in range(n):
        s = {p: rng.random() < 0.5 for p in PREDICATES}
        s["frontLeft_isBusy"] = rng.random() < 0.2
        s["backLeft_isBusy"] = rng.random() < 0.2
        y = s["frontLeft_isBusy"] and s["backLeft_isBusy"] and s["left_isBusy"]
        if rng.random() < 0.01:
            y = not y
        samples.append(s)
        values.append([0.0] * len(FEATURES))
        labels.append(y)
    pos = sum(labels)
    assert pos < 0.05 * n
    files, _ = build_task("rare", samples, values, labels, "test")
    task = load_task(write_task(tmp_path / "rare", files))
    res = learn_fscore(task, FScoreParams(beta=1.0, max_body=3, max_clauses=3))
    learned = {(l.predicate, l.positive) for c in res.hypothesis.clauses for l in c}
    assert {("frontLeft_isBusy", True), ("backLeft_isBusy", True), ("left_isBusy", True)} <= learned
    assert f_beta(res.tp, res.fp, res.fn, 1.0) > 0.6
    assert f_beta(0, 0, pos, 1.0) == 0.0      # the majority baseline ('never')
    assert res.stats["f_beta"] == pytest.approx(f_beta(res.tp, res.fp, res.fn, 1.0), abs=1e-4)


def test_feature_vector_and_rule_base_with_thresholds(tmp_path):
    from sil_sumo.core.paths import default_rules
    from sil_sumo.policies.sil import RuleBase

    nb = Neighbours.of_arrays(np.array([20.0]), np.array([0.0]), np.array([0], dtype=np.intp), np.array([25.0]),
                              np.array([4.5]), np.array([1.9]), ("lead",))
    perc = perceive(Ego(30.0, 4.5, 1.9, True, True), nb)
    f = feature_vector(perc)
    gap = f[FEATURE_INDEX["frontGap_m"]]
    assert gap == pytest.approx(20.0 - 4.5, abs=0.01)
    assert f[FEATURE_INDEX["frontDv_mps"]] == pytest.approx(-5.0)
    assert f[FEATURE_INDEX["frontTtc_s"]] == pytest.approx(gap / 5.0)
    assert f[FEATURE_INDEX["backTtc_s"]] == 99.0 and f[FEATURE_INDEX["ego_speed_mps"]] == 30.0
    # a rule base whose brake rule is a learned threshold on the front TTC
    text = default_rules().read_text().replace(
        "brake(S) :- front_isBusy(S), frontVel_isLower(S), not(frontDist_isSafe(S)).",
        "brake(S) :- frontTtc_s_lt_4(S).")
    path = tmp_path / "r.pl"
    path.write_text(text)
    rb = RuleBase.load(path)
    assert [t.name for t in rb.thresholds] == ["frontTtc_s_lt_4"]
    truth = dict(zip(ALL_HEADS,
                     rb.evaluate(rb.vector(perc))))
    assert truth["brake"] == (gap / 5.0 < 4.0)
    assert math.isfinite(gap)


def test_from_outcomes_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    from sil_sumo.cli import main as cli_main

    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"info": {}}\n{"predicates": {}}\n')
    for argv, needle in ((["--from-outcomes", "all", "--states-file", str(tmp_path / "none.jsonl")], "no such states file"),
                         (["--from-outcomes", "all", "--states-file", str(bad)], f"{bad}:2: a state without field"),
                         (["--from-outcomes", "foo", "--states-file", str(bad)], "unknown head 'foo'"),
                         (["--from-outcomes", "all"], "needs --scenario"),
                         (["--from-outcomes", "all", "--families", "lead_braking", "--cases", "0"],
                          "--cases must be >= 1"),
                         (["--from-outcomes", "all", "--families", "lead_braking", "--fork-chance", "2"],
                          "--fork-chance must be in (0, 1]"),
                         (["--from-outcomes", "all", "--families", "no_such_family"], "no critical family")):
        assert cli_main(["learn", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err


def test_heldout_evaluation_by_vehicle(tmp_path):
    """Folds split vehicles, never states of one vehicle; a rule learned with a threshold beats
    the majority class (F1 0) on held-out vehicles, and the figures are the mean over folds."""
    from sil_sumo.logic.demonstrations import Demonstrations, HeldOutParams, heldout_evaluation, vehicle_folds

    rng = random.Random(7)
    samples, feats, owners, labels = [], [], [], {"llc_taken": [], "rlc_taken": [], "brake_taken": []}
    for k in range(3000):
        v = [rng.uniform(0.0, 100.0) for _ in FEATURES]
        s = {p: rng.random() < 0.5 for p in PREDICATES}
        samples.append(s)
        feats.append(v)
        owners.append(f"veh{k // 10}")
        labels["brake_taken"].append(v[GAP] < 8.0 and s["front_isBusy"])
        labels["llc_taken"].append(rng.random() < 0.02)
        labels["rlc_taken"].append(False)
    folds = vehicle_folds(owners, 5, 42)
    assert set(folds) == set(owners) and set(folds.values()) == set(range(5))
    demo = Demonstrations(samples, feats, owners, labels, {"scenario": "synthetic test"})
    out = heldout_evaluation(demo, tmp_path, HeldOutParams(folds=5))
    brake = out["heads"]["brake_taken"]
    assert brake["learned"]["f1"]["mean"] > 0.8 and brake["majority"]["f1"]["mean"] == 0.0
    assert brake["rule"] and "frontGap_m_lt_" in brake["rule"]
    assert out["heads"]["rlc_taken"]["skipped"] == "no positive example"


def test_severe_negatives_cost_more_in_fscore(tmp_path):
    """Two candidate rules for 'safe': A (right_isFree) is the better F_beta on counts, but covers
    the negatives that were collisions; B (frontRight_isFree) covers only mild negatives. With
    every error alike A wins; with collisions at 10 false positives each, B."""
    rng = random.Random(3)
    samples, values, labels, severe = [], [], [], []
    for _ in range(400):
        s = {p: rng.random() < 0.5 for p in PREDICATES}
        a, b = not s["right_isBusy"], not s["frontRight_isBusy"]
        y = (a and rng.random() < 0.95) or (b and rng.random() < 0.75)
        crash = a and not y            # A's negatives are the collisions
        samples.append(s)
        values.append([0.0] * len(FEATURES))
        labels.append(y)
        severe.append(crash)
    files, _ = build_task("safe", samples, values, labels, "test")
    task = load_task(write_task(tmp_path / "safe", files))
    mask = sum(1 << i for i, c in enumerate(severe) if c)

    def rule(cost: float) -> set[tuple[str, bool]]:
        res = learn_fscore(task, FScoreParams(beta=0.25, max_body=1, max_clauses=1, severe_cost=cost),
                           severe=mask)
        return {(l.predicate, l.positive) for c in res.hypothesis.clauses for l in c}

    assert mask and rule(1.0) == {("right_isBusy", False)}
    assert rule(10.0) != {("right_isBusy", False)}


def test_action_head_is_learned_on_its_precondition(tmp_path):
    """rlc_isSafe is learned on the states with a right lane and the rule carries the
    precondition: laneless states (always unsafe) no longer drown the car alongside, which the
    relevance filter keeps and the rule tests (the issue-26 side swipes)."""
    from sil_sumo.experiments.outcome_rules import OutcomeLearnParams, learn_head

    rng = random.Random(5)
    states = []
    for _ in range(300):
        s = {p: rng.random() < 0.5 for p in PREDICATES}
        s["right_isValid"] = rng.random() < 0.35
        s["right_isBusy"] = s["right_isValid"] and rng.random() < 0.2
        y = s["right_isValid"] and not s["right_isBusy"] and rng.random() < 0.9
        crash = s["right_isBusy"] and rng.random() < 0.5
        states.append({"predicates": s, "features": [0.0] * len(FEATURES), "hand": {"rlc_isSafe": False},
                       "labels": {"rlc_isSafe": y},
                       "rollouts": {"lk": {"collided": False}, "rlc": {"collided": crash, "at_fault": crash}}})
    r = learn_head("rlc_isSafe", states, tmp_path / "rlc", OutcomeLearnParams(max_clauses=1))
    assert r["domain"] == "right_isValid" and r["domain_states"] == sum(s["predicates"]["right_isValid"] for s in states)
    assert all(c[0] == ("right_isValid", True) for c in r["hypothesis"].clauses)
    assert ("right_isBusy", False) in {tuple(l) for c in r["hypothesis"].clauses for l in c}
    assert r["severe_negatives"] > 0 and r["severe_covered"] == 0
    assert r["learned_vs_outcome"]["tp"] + r["learned_vs_outcome"]["fn"] == sum(s["labels"]["rlc_isSafe"] for s in states)


def test_demonstrations_of_one_direction():
    """``of_direction`` keeps exactly the states of the vehicles travelling that way, with their
    features, owners and labels aligned (the per-carriageway held-out figures)."""
    from sil_sumo.logic.demonstrations import Demonstrations

    dirs = ["l2r", "r2l", "r2l", "l2r", "r2l"]
    demo = Demonstrations([{"front_isBusy": i % 2 == 0} for i in range(5)], [[float(i)] for i in range(5)],
                          [f"v{i // 2}" for i in range(5)], {"brake_taken": [i == 2 for i in range(5)]},
                          {"scenario": "t", "samples": 5, "vehicles": 3}, dirs)
    r = demo.of_direction("r2l")
    assert r.features == [[1.0], [2.0], [4.0]] and r.vehicles == ["v0", "v1", "v2"]
    assert r.labels["brake_taken"] == [False, True, False] and r.directions == ["r2l"] * 3
    assert r.info["samples"] == 3 and r.info["vehicles"] == 3 and r.info["direction"] == "r2l"
    assert demo.of_direction("up").samples == []


def test_from_outcomes_all_skips_a_head_whose_labels_are_alike(tmp_path, capsys):
    """``--from-outcomes all`` learns the heads it can and reports a head labelled alike
    everywhere (e.g. brake_isNeeded with the RSS label) as skipped, exit 0."""
    import json

    from sil_sumo.cli import main as cli_main

    rng = random.Random(9)
    lines = [json.dumps({"info": {"scenarios": {"t": {"states": 120}}, "mode": "scripted"}})]
    for _ in range(120):
        s = {p: rng.random() < 0.5 for p in PREDICATES}
        y = s["right_isValid"] and not s["frontRight_isBusy"]
        lab = {"llc_isSafe": s["left_isValid"] and not s["left_isBusy"], "rlc_isSafe": y, "brake_isNeeded": False}
        lines.append(json.dumps({"predicates": s, "features": [0.0] * len(FEATURES), "labels": lab, "hand": lab,
                                 "rollouts": {"lk": {"collided": False}}}))
    path = tmp_path / "states.jsonl"
    path.write_text("\n".join(lines) + "\n")
    assert cli_main(["learn", "--from-outcomes", "all", "--states-file", str(path), "--tasks-dir",
                     str(tmp_path / "t")]) == 0
    out = capsys.readouterr().out
    assert "% brake_isNeeded: skipped (brake_isNeeded: every one of the 120 states is labelled False" in out
    assert "rlc_isSafe(S) :- right_isValid(S)" in out
    assert cli_main(["learn", "--from-outcomes", "brake_isNeeded", "--states-file", str(path)]) == 2


def test_old_states_files_read_with_the_signal_features_empty(tmp_path):
    import json

    from sil_sumo.core.errors import SilSumoError
    from sil_sumo.core.features import SIGNAL_EMPTY_M, TTC_CAP_S
    from sil_sumo.experiments.outcome_rules import read_states

    row = {"predicates": {p: False for p in PREDICATES}, "features": [1.0] * (len(FEATURES) - 2),
           "labels": {"brake_isNeeded": False}, "hand": {"brake_isNeeded": False}, "rollouts": {}}
    path = tmp_path / "old.jsonl"
    path.write_text(json.dumps({"info": {}}) + "\n" + json.dumps(row) + "\n")
    states, _ = read_states(path)
    assert states[0]["features"][-2:] == [SIGNAL_EMPTY_M, TTC_CAP_S]
    row["features"] = [1.0] * 5
    path.write_text(json.dumps({"info": {}}) + "\n" + json.dumps(row) + "\n")
    with pytest.raises(SilSumoError, match=r"old.jsonl:2: field 'features' has 5 values"):
        read_states(path)
