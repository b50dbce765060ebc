"""Knowledge-acquisition datasets: sizes, the paper's N+/N-, noise, Popper files, consistency."""
from __future__ import annotations

import pytest

from sil_sumo.core.predicates import ALL_HEADS, HEADS, PREDICATES, ROAD_HEADS, SAFETY_HEADS
from sil_sumo.logic.knowledge import (
    NOISE_LEVELS,
    SPECS,
    flip_labels,
    is_consistent,
    make_dataset,
    scenarios,
    task_name,
)
from sil_sumo.logic.prolog import parse_program
from sil_sumo.logic.task import load_task

#: Heads whose N+/N- follow from the paper's definitions over 10 free binary predicates.
MATCHES_PAPER = ("rlc_isFatal", "llc_isFatal", "llc_isBetter", "rlc_isBetter",
                 "reachDesiredSpeed")


def test_specs_follow_heads_order_and_use_known_predicates():
    assert tuple(SPECS) == ALL_HEADS == HEADS + SAFETY_HEADS + ROAD_HEADS
    for spec in SPECS.values():
        assert len(spec.enumerated) == 10 == len(set(spec.enumerated))
        assert set(spec.enumerated) <= set(PREDICATES)


@pytest.mark.parametrize("head", ALL_HEADS)
def test_1024_scenarios_each_complete(head):
    ds = make_dataset(head)
    assert len(ds.scenarios) == 1024 == len(ds.labels)
    assert all(set(s) == set(PREDICATES) for s in ds.scenarios[:3])
    assert len({tuple(s[p] for p in ds.spec.enumerated) for s in ds.scenarios}) == 1024


@pytest.mark.parametrize("head", MATCHES_PAPER)
def test_paper_counts_where_the_definitions_imply_them(head):
    ds = make_dataset(head)
    assert (ds.n_pos, ds.n_neg) == (ds.spec.paper_pos, ds.spec.paper_neg)


def test_noise_flips_exact_fraction_deterministically():
    clean = [i % 3 == 0 for i in range(1024)]
    for f in NOISE_LEVELS:
        a, b = flip_labels(clean, f), flip_labels(clean, f)
        assert a == b
        assert sum(x != y for x, y in zip(a, clean)) == round(f * 1024)
    assert flip_labels(clean, 0.2, seed=1) != flip_labels(clean, 0.2)
    ds = make_dataset("brake", noise=0.10)
    assert sum(x != y for x, y in zip(ds.labels, ds.clean_labels)) == 102


def test_popper_files_parse_and_load(tmp_path):
    ds = make_dataset("rlc_isFatal")
    for name, text in ds.files.items():
        parse_program(text, name)
    assert "head_pred(rlc_isFatal,1)." in ds.files["bias.pl"]
    assert "body_pred(right_isBusy,1)." in ds.files["bias.pl"]
    assert "right_isFree(X):-not(right_isBusy(X)),!." in ds.files["bk.pl"]
    assert "pos(rlc_isFatal(s1))." in ds.files["exs.pl"]   # s1: left_isValid only -> fatal
    folder = ds.write(tmp_path / task_name("rlc_isFatal"))
    task = load_task(folder)
    assert task.n_examples == 1024 and task.pos.bit_count() == 768
    assert ds.sha256() == task.sha256 == make_dataset("rlc_isFatal").sha256()
    assert not task.warnings


def test_full_bias_declares_every_predicate():
    ds = make_dataset("brake", full_bias=True)
    for p in PREDICATES:
        assert f"body_pred({p},1)." in ds.files["bias.pl"]


def test_labels_are_the_expert_definitions_on_consistent_scenarios():
    # Physically possible scenarios: the labelling agrees with plain-language checks.
    for s in scenarios(SPECS["brake"], inconsistent="drop"):
        assert is_consistent(s)
        closing_in = s["front_isBusy"] and s["frontVel_isLower"] and not s["frontDist_isSafe"]
        assert SPECS["brake"].label(s) == closing_in
    kept = scenarios(SPECS["rlc_isRisky"])
    dropped = scenarios(SPECS["rlc_isRisky"], inconsistent="drop")
    assert len(kept) == 1024 and 0 < len(dropped) < 1024


def test_task_names():
    assert task_name("brake") == "brake"
    assert task_name("brake", 0.05) == "brake_noise05"
    assert task_name("brake", 0.0, True) == "brake_full"


def test_safety_datasets_label_from_their_definitions():
    """Ours (h11-h18): each label is the plain-language definition on every scenario."""
    for s in scenarios(SPECS["llcGap_isFatal"]):
        assert SPECS["llcGap_isFatal"].label(s) == (not (s["backLeftGap_isSafe"] and s["frontLeftGap_isSafe"]))
    for s in scenarios(SPECS["lc_isTooLate"]):
        assert SPECS["lc_isTooLate"].label(s) == s["backTtc_isShort"]
    for s in scenarios(SPECS["llc_isMandatory"]):
        leave = s["lane_isEnding"] and s["left_isValid"] and not s["leftLane_isEnding"]
        assert SPECS["llc_isMandatory"].label(s) == leave
    for s in scenarios(SPECS["rlc_isMandatory"]):
        left_ok = s["left_isValid"] and not s["leftLane_isEnding"]
        leave = s["lane_isEnding"] and s["right_isValid"] and not s["rightLane_isEnding"] and not left_ok
        assert SPECS["rlc_isMandatory"].label(s) == leave
    ds = make_dataset("rlc_isMandatory")
    assert (ds.n_pos, ds.n_neg) == (96, 928)      # 1/8 * (1 - 1/4 ...) of 1024, see the definition
    # Non-enumerated safety predicates take an ordinary road's values: gaps safe, no lane end.
    s0 = scenarios(SPECS["brake"])[0]
    assert all(s0[g] for g in PREDICATES if g.endswith("Gap_isSafe"))
    assert not any(s0[e] for e in PREDICATES if e.endswith("_isEnding"))
    # An invalid side with an unsafe gap or an ending lane cannot be perceived.
    bad = dict(s0, left_isValid=False, backLeftGap_isSafe=False)
    assert not is_consistent(bad)
