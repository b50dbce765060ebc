"""Outcome labelling end to end through libsumo: a forked state restores exactly, states are labelled by
simulated rollouts, a rule is learned from them, and the outcome rule base drives SIL."""
from __future__ import annotations

import json

import pytest

from sil_sumo.cli import main as cli_main
from sil_sumo.core.features import FEATURE_INDEX
from sil_sumo.core.predicates import ALL_HEADS, PREDICATES
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.episode.episode import Episode, World
from sil_sumo.episode.outcomes import FORK_SUMO_ARGS, Fork, OutcomeParams, Sampler, label_state
from sil_sumo.episode.protocol import protocol_scenario
from sil_sumo.experiments.outcome_rules import learn_head, read_states
from sil_sumo.logic.thresholds import holds_on
from sil_sumo.policies import make_policy
from sil_sumo.policies.sil import RuleBase


def _trace(ep: Episode, policy, n: int) -> list[tuple]:
    out = []
    obs = ep._obs
    for _ in range(n):
        ep.act(policy.decide(obs.perception, obs.ego))
        obs = ep.observe()
        if obs is None:
            break
        out.append((ep.av.x, ep.av.y, ep.av.speed, tuple(obs.perception.gap_m.tolist()),
                    tuple(obs.perception.predicates.tolist())))
    return out


@pytest.mark.parametrize("mode", ["hybrid", "reactive"])
def test_fork_restores_the_episode_exactly(small_highd, tmp_path, mode):
    world = World.get(str(small_highd))
    policy = make_policy("sil", protocol_scenario(world.scenario, "strict"))
    ep = Episode(world, EpisodeSpec(str(small_highd), "l2r", mode, "sil", 3, 1), policy)
    ep.sumo_extra = FORK_SUMO_ARGS
    obs = ep.start()
    for _ in range(150):
        ep.act(policy.decide(obs.perception, obs.ego))
        obs = ep.observe()
        assert obs is not None
    fork = Fork(ep, str(tmp_path))
    first = _trace(ep, policy, 60)
    fork.restore()
    again = _trace(ep, policy, 60)
    assert len(first) == 60 and first == again


def test_states_labelled_by_rollouts_and_a_rule_learned(small_highd, tmp_path, capsys):
    p = OutcomeParams(horizon_s=2.0, fork_probability=0.3, min_spacing_s=0.4, focus_factor=1.0)
    sampler = Sampler(str(small_highd), "hybrid", p)
    states = [s for s in sampler.states([5], 2, ("l2r", "r2l"), max_states=16)]
    assert len(states) >= 8
    n_h = round(p.horizon_s / 0.04)
    for st in states:
        for name, r in st.rollouts.items():
            assert r.steps == n_h or r.collided or r.censored, (name, r)
        if not st.predicates["left_isValid"]:
            assert st.labels["llc_isSafe"] is False and st.rollouts["llc"].censored == "no lane"
        assert label_state(st.predicates, st.rollouts, p) == st.labels
    # write them as the command does, re-learn through the command from the file
    path = tmp_path / "states.jsonl"
    path.write_text(json.dumps({"info": {"scenarios": {"t": {"states": len(states)}}, "mode": "hybrid"}})
                    + "\n" + "\n".join(json.dumps(s.as_dict()) for s in states) + "\n")
    dicts, _ = read_states(path)
    both = [h for h in ("llc_isSafe", "rlc_isSafe") if 0 < sum(s["labels"][h] for s in dicts) < len(dicts)]
    assert both, "the sampled states should include safe and unsafe lane changes"
    r = learn_head(both[0], dicts, tmp_path / both[0])
    c = r["learned_vs_outcome"]
    assert c["tp"] + c["fp"] + c["tn"] + c["fn"] == len(dicts)
    assert (tmp_path / both[0] / "bias.pl").is_file() and r["rule"].startswith(both[0]) or not r["rule"]
    out = tmp_path / "rules.pl"
    code = cli_main(["learn", "--from-outcomes", both[0], "--states-file", str(path),
                     "--tasks-dir", str(tmp_path / "cli"), "--rules-out", str(out)])
    assert code == 0
    assert f"% {both[0]}:" in capsys.readouterr().out
    rb = RuleBase.load(out)
    target = "llc_isFatal" if both[0] == "llc_isSafe" else "rlc_isFatal"
    hyp = r["hypothesis"]
    for s in dicts:
        vec = [s["predicates"][n] for n in PREDICATES]
        vec += [t.holds(s["features"][FEATURE_INDEX[t.feature]]) for t in rb.thresholds]
        truth = dict(zip(ALL_HEADS, rb.evaluate(vec)))
        assert truth[target] == (not holds_on(hyp, s["predicates"], s["features"]))


def test_side_focus_and_rss_labels(small_highd):
    """``focus='side'`` with no out-of-focus chance forks only states with a vehicle alongside
    or a follower closing; ``danger_by='rss'`` judges every rollout with ad-rss (a count of
    the RSS-dangerous situations the AV created) and the labels follow from it."""
    p = OutcomeParams(horizon_s=2.0, fork_probability=0.5, min_spacing_s=0.4, focus_factor=0.0,
                      focus="side", danger_by="rss")
    states = list(Sampler(str(small_highd), "replay", p).states([5], 2, ("l2r", "r2l"), max_states=6))
    assert len(states) >= 3
    for st in states:
        n = st.neighbours
        assert st.predicates["right_isBusy"] or st.predicates["left_isBusy"] or st.predicates["back_isBusy"], n
        for name, r in st.rollouts.items():
            assert r.censored == "no lane" or isinstance(r.rss_created, int), (name, r)
        assert label_state(st.predicates, st.rollouts, p) == st.labels
    with pytest.raises(ValueError, match="danger_by"):
        OutcomeParams(danger_by="ssam")


def test_states_from_a_critical_family_case(tmp_path):
    """A critical-suite case (scripted cut-in, no recording) forks and restores exactly, and
    its states are labelled like a recording's (``case_episodes`` / ``Sampler.states_of``)."""
    from sil_sumo.experiments.outcome_rules import case_episodes

    ep = next(case_episodes("cut_in_right", 1, 0))
    ep.sumo_extra = FORK_SUMO_ARGS
    obs = ep.start()
    for _ in range(25):
        ep.act(ep.policy.decide(obs.perception, obs.ego))
        obs = ep.observe()
        assert obs is not None
    fork = Fork(ep, str(tmp_path))
    first = _trace(ep, ep.policy, 50)
    fork.restore()
    again = _trace(ep, ep.policy, 50)
    assert len(first) > 10 and first == again
    ep.finish()
    p = OutcomeParams(horizon_s=2.0, fork_probability=0.2, min_spacing_s=0.5, warmup_s=0.5)
    states = list(Sampler("critical/cut_in_right", "scripted", p).states_of(case_episodes("cut_in_right", 2, 0), 6))
    assert states and all(s.scenario == "critical/cut_in_right" and s.mode == "scripted" for s in states)
    for st in states:
        assert label_state(st.predicates, st.rollouts, p) == st.labels
