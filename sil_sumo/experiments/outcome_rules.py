"""Rules learned from simulated outcomes: labelled states -> Popper tasks with built
biases -> our learner -> a rule per head, its thresholds, and its agreement with the hand rule;
and the SIL rule base that drives with them (``write_outcome_rule_base``).

States come from ``sil_sumo.episode.outcomes`` (forked closed-loop episodes); they are kept in
``states.jsonl`` (one state a line: where, the predicates, the numeric features, every rollout's
outcome, the outcome labels and the hand rule's verdict) so that a run can be inspected and the
tasks re-learned without simulating again.
"""
from __future__ import annotations

import gzip
import json
import os
import random
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.features import FEATURE_INDEX, FEATURES, SIGNAL_EMPTY_M, TTC_CAP_S
from sil_sumo.core.params import PerceptionParams
from sil_sumo.core.predicates import ALL_HEADS, BLOCKED, PREDICATES, SIGNAL
from sil_sumo.episode.episode import Episode
from sil_sumo.episode.outcomes import OUTCOME_HEADS, LabelledState, OutcomeParams, Sampler
from sil_sumo.logic.ilp import learn
from sil_sumo.logic.knowledge import _derived, files_sha256, write_task
from sil_sumo.logic.prolog import Literal, parse_program
from sil_sumo.logic.result import Hypothesis
from sil_sumo.logic.task import load_task
from sil_sumo.logic.thresholds import FScoreParams, ThresholdParams, build_task, holds_on, learn_fscore, scores
from sil_sumo.plugin.outcomes import ROAD_OUTCOME_HEADS, RoadOutcomeParams, RoadSampler
from sil_sumo.policies import make_policy
from sil_sumo.policies.sil import RuleBase
from sil_sumo.suite.critical import case_of, find_family
from sil_sumo.suite.runtime import CaseEpisode, case_scenario, case_spec

#: The SIL heads an outcome head replaces (module ``write_outcome_rule_base``): the outcome rule
#: judges the whole safety of its action, so the hand-written fatal / gap / risky rules of that
#: action are switched off; ``llc_isFatal :- not(llc_isSafe)``; ``brake :- brake_isNeeded``.
REPLACES: dict[str, tuple[str, tuple[str, ...]]] = {
    "llc_isSafe": ("llc_isFatal", ("llcGap_isFatal", "llc_isRisky")),
    "rlc_isSafe": ("rlc_isFatal", ("rlcGap_isFatal", "rlc_isRisky")),
    "brake_isNeeded": ("brake", ()),
}
#: A literal pair that never holds: the body of a switched-off head (the rule loader needs every
#: one of the paper's heads to be defined).
NEVER = {"llc_isRisky": "left_isBusy", "rlc_isRisky": "right_isBusy",
         "llcGap_isFatal": "left_isBusy", "rlcGap_isFatal": "right_isBusy"}


#: Cost-sensitive defaults of F_beta per head: a lane change called safe that is not (a false
#: positive of ``*_isSafe``) is the costly error, so precision weighs 4x (beta 0.25). For
#: ``brake_isNeeded`` both errors cost: a missed brake risks the leader, a needless one (SIL's
#: brake phase overrides gap keeping) costs progress and brakes the traffic behind; beta 1.
#: (Measured on the 802 states of results/outcomes: beta 2 bought recall with a clause that
#: brakes on an empty road above 105 km/h, precision 0.33; beta 1 gives frontTtc_s < 5.2 s,
#: precision 0.87.)
DEFAULT_BETA: dict[str, float] = {"llc_isSafe": 0.25, "rlc_isSafe": 0.25, "brake_isNeeded": 1.0,
                                  # the road heads (``sil_sumo.plugin.outcomes``): a missed
                                  # signal stop runs a light, a needless one costs progress and
                                  # brakes the follower - both errors cost, beta 1; a pass called
                                  # safe that is not is the costly error, as for a lane change.
                                  "stop_forSignal": 1.0, "overtake_isSafe": 0.25}
#: Every head ``learn_head`` labels: the highway heads and the road heads.
LEARNABLE_HEADS: tuple[str, ...] = OUTCOME_HEADS + tuple(ROAD_OUTCOME_HEADS)
#: Optionally, per head, each clause must also be right with confidence: the Wilson 95 % lower
#: bound of its training precision at least this (``FScoreParams.min_precision_lb``). Off by
#: default: on the 276 states of results/outcomes no clause of llc_isSafe reaches 0.7, none of
#: rlc_isSafe 0.8 (docs/learner.md), so the bound would give the empty program.
SAFE_CLAUSE_PRECISION_LB: dict[str, float] = {}
#: The precondition of each action head: the label is False wherever it fails (no lane, no
#: action), so it is part of the label's definition, not knowledge to learn. The head is learned
#: on the states where it holds (the relevance filter then measures what matters *given* a lane:
#: over all states, the 69 laneless ones drowned the car alongside) and the rule is
#: ``head :- precondition, body``.
DOMAIN: dict[str, str] = {"llc_isSafe": "left_isValid", "rlc_isSafe": "right_isValid",
                          "overtake_isSafe": "front_isStopped"}
#: The rollout each safety head's label judges: its negatives that are a collision are the
#: severe ones (calling that action 'safe' is the costly error). brake_isNeeded has none: its
#: costly error is a missed brake, a false negative, which its beta of 2 already weighs.
ACTION_ROLLOUT: dict[str, str] = {"llc_isSafe": "llc", "rlc_isSafe": "rlc"}
#: A negative whose action led to a collision costs this many false positives in F_beta
#: (``FScoreParams.severe_cost``): a rule that calls a side swipe 'safe' must pay for it more than
#: one that calls a neighbour's hard braking 'safe'. Ten: a collision is rarer and far worse than
#: a harsh brake (the safety target is zero at-fault collisions, not zero harsh brakes).
SEVERE_COST: float = 10.0


@dataclass(frozen=True)
class OutcomeLearnParams:
    """How an outcome head is learned."""

    #: 'fscore' (best F_beta within a size bound) or 'mdl' (the noisy learner, two-part code).
    objective: str = "fscore"
    #: F_beta's beta; None = the head's own (``DEFAULT_BETA``).
    beta: float | None = None
    max_body: int = 3
    max_clauses: int = 3
    timeout_s: float = 60.0
    thresholds: ThresholdParams = ThresholdParams()
    #: Per head: the clause precision lower bound (``SAFE_CLAUSE_PRECISION_LB``); {} = none.
    precision_lb: dict[str, float] = field(default_factory=lambda: dict(SAFE_CLAUSE_PRECISION_LB))
    #: Cost of a severe false positive (``SEVERE_COST``; 1 = all errors alike).
    severe_cost: float = SEVERE_COST
    #: Learn an action head on its precondition's states only (``DOMAIN``).
    restrict_domain: bool = True


# ----------------------------------------------------------------------------- states
def case_episodes(family: str, cases: int, seed: int) -> Iterator[Episode]:
    """SIL episodes (not started) on ``cases`` cases of a critical-suite family, drawn without
    replacement from its grid with a generator seeded by (``seed``, family)."""
    fam = find_family(family)
    rng = random.Random(f"{seed}/{family}")
    for i in sorted(rng.sample(range(fam.size), min(cases, fam.size))):
        case = case_of(fam, i)
        sc = case_scenario(case)
        yield CaseEpisode(case, case_spec(case, "sil"), make_policy("sil", sc), sc)


def collect_states(scenarios: Sequence[str], mode: str, seeds: list[int], episodes: int,
                   max_states: int, params: OutcomeParams, out: Path, families: Sequence[str] = (),
                   cases: int = 12, studies: Sequence[str] = (),
                   road: RoadOutcomeParams | None = None) -> tuple[list[dict], dict]:
    """Fork and label up to ``max_states`` states per scenario, per critical-suite family
    (``cases`` of its cases, ``case_episodes``) and per road study (``studies``, one run per
    seed, ``sil_sumo.plugin.outcomes``); write them to ``out`` (a temporary file renamed into
    place); (states, info with timings)."""
    states: list[dict] = []
    info: dict[str, Any] = {"params": asdict(params),
                            "mode": "+".join([mode] * bool(scenarios) + ["scripted"] * bool(families)
                                             + ["plugin"] * bool(studies)),
                            "seeds": seeds,
                            "episodes": episodes, "scenarios": {}, "families": list(families),
                            "cases_per_family": cases if families else 0, "studies": list(studies)}
    road = road or RoadOutcomeParams()
    if studies:
        info["road_params"] = asdict(road)
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")   # states as they come (inspectable while running)
    sources: list[tuple[str, Sampler | RoadSampler, Iterator[LabelledState]]] = []
    for sc in scenarios:
        sampler = Sampler(sc, mode, params)
        sources.append((sc, sampler, sampler.states(seeds, episodes, ("l2r", "r2l"), max_states)))
    for fam in families:
        sampler = Sampler(f"critical/{fam}", "scripted", params)
        sources.append((f"critical/{fam}", sampler,
                        sampler.states_of(case_episodes(fam, cases, params.seed), max_states)))
    for study in studies:
        road_sampler = RoadSampler(study, road)
        sources.append((f"study/{study}", road_sampler, road_sampler.states(seeds, max_states)))
    with part.open("w", encoding="utf-8") as fh:
        for sc, sampler, it in sources:
            t0 = time.perf_counter()
            c0 = time.process_time()
            n0 = len(states)
            for st in it:
                states.append(st.as_dict())
                fh.write(json.dumps(states[-1]) + "\n")
                fh.flush()
            info["scenarios"][sc] = {"states": len(states) - n0,
                                     "wall_s": round(time.perf_counter() - t0, 1),
                                     "cpu_s": round(time.process_time() - c0, 1),
                                     "timing_s": {k: round(v, 1) for k, v in sampler.timing.items()}}
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    os.fchmod(fd, 0o644)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(json.dumps({"info": info}) + "\n")
        for s in states:
            fh.write(json.dumps(s) + "\n")
    os.replace(tmp, out)
    part.unlink(missing_ok=True)
    return states, info


def read_states(path: Path) -> tuple[list[dict], dict]:
    """States and info from a ``states.jsonl`` (or ``.jsonl.gz``) written by ``collect_states``;
    a missing or malformed file is a ``SilSumoError`` naming the file and line."""
    if not path.is_file():
        raise SilSumoError(f"{path}: no such states file")
    raw = path.read_bytes()
    try:
        lines = (gzip.decompress(raw) if path.suffix == ".gz" else raw).decode("utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise SilSumoError(f"{path}: not a states file ({exc})") from None
    if not lines:
        raise SilSumoError(f"{path}: empty states file")
    states = []
    for no, line in enumerate(lines, start=1):
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise SilSumoError(f"{path}:{no}: not JSON ({exc.msg})") from None
        if no == 1:
            if "info" not in obj:
                raise SilSumoError(f"{path}:1: the first line must be the {{\"info\": ...}} header")
            info = obj["info"]
            continue
        for key in ("predicates", "features", "labels", "hand", "rollouts"):
            if key not in obj:
                raise SilSumoError(f"{path}:{no}: a state without field {key!r}")
        missing = [n for n in PREDICATES if n not in obj["predicates"]]
        if missing:   # written before the catalogue grew (signals, stopped vehicles: h19/h20)
            bad = [n for n in missing if n not in LATER_PREDICATES]
            if bad:
                raise SilSumoError(f"{path}:{no}: a state without predicate {bad[0]!r}")
            obj["predicates"] = {**obj["predicates"], **{n: False for n in missing}}
            if "front_isStopped" in missing and obj["predicates"]["front_isBusy"]:   # from the features
                v = obj["features"][FEATURE_INDEX["ego_speed_mps"]] + obj["features"][FEATURE_INDEX["frontDv_mps"]]
                obj["predicates"]["front_isStopped"] = v < PerceptionParams().stopped_speed_mps
            info.setdefault("predicates_taken_false", sorted(missing))
        if len(obj["features"]) == len(FEATURES) - 2:   # written before the signal features: none
            obj["features"] = list(obj["features"]) + [SIGNAL_EMPTY_M, TTC_CAP_S]
        if len(obj["features"]) != len(FEATURES):
            raise SilSumoError(f"{path}:{no}: field 'features' has {len(obj['features'])} values, "
                               f"expected {len(FEATURES)}")
        states.append(obj)
    return states, info


#: Catalogue predicates added after the first states files were written: a state without them
#: was sampled on a road without signals (each signal predicate false); ``front_isStopped`` is
#: recomputed from the stored leader speed (ego speed + frontDv < ``stopped_speed_mps``).
LATER_PREDICATES: frozenset[str] = frozenset(SIGNAL + BLOCKED)


# ----------------------------------------------------------------------------- learning
def severe_negative(state: dict, head: str) -> bool:
    """Whether the rollout a head judges ended in a collision the action caused (at fault, or
    one lane keeping did not have): the negatives that cost ``SEVERE_COST``."""
    if head not in ACTION_ROLLOUT:
        return False
    r = state["rollouts"].get(ACTION_ROLLOUT[head], {})
    base = state["rollouts"].get("lk", {})
    return bool(r.get("collided")) and (bool(r.get("at_fault")) or not base.get("collided"))


def _counts(pred: Iterable[bool], truth: Iterable[bool]) -> dict[str, float]:
    """``scores`` rounded for the report."""
    return {k: round(v, 3) for k, v in scores(list(pred), list(truth)).items()}


def learn_head(head: str, states: list[dict], folder: Path, p: OutcomeLearnParams = OutcomeLearnParams()
               ) -> dict[str, Any]:
    """Build the task of ``head`` from the states, learn it, compare with the hand rule."""
    if head not in LEARNABLE_HEADS:
        raise SilSumoError(f"unknown outcome head {head!r}; expected one of {', '.join(LEARNABLE_HEADS)}")
    t0 = time.perf_counter()
    states = [s for s in states if head in s["labels"]]   # a road head: its own study's states
    pre = DOMAIN.get(head) if p.restrict_domain else None
    dom = [s for s in states if pre is None or s["predicates"][pre]]
    samples = [s["predicates"] for s in dom]
    values = [s["features"] for s in dom]
    labels = [bool(s["labels"][head]) for s in dom]
    if not any(labels) or all(labels):
        raise SilSumoError(f"{head}: every one of the {len(labels)} states"
                           + (f" where {pre} holds" if pre else "") + " is labelled "
                           f"{labels[0] if labels else '-'}; sample more states (--episodes, --states)")
    files, bias = build_task(head, samples, values, labels, "simulated outcomes", p.thresholds)
    path = write_task(folder, files)
    task = load_task(path)
    severe = sum(1 << i for i, s in enumerate(dom) if not labels[i] and severe_negative(s, head))
    if p.objective == "fscore":
        beta = DEFAULT_BETA[head] if p.beta is None else p.beta
        res = learn_fscore(task, FScoreParams(beta=beta, max_body=p.max_body, max_clauses=p.max_clauses,
                                              min_precision_lb=p.precision_lb.get(head),
                                              severe_cost=p.severe_cost),
                           timeout_s=p.timeout_s, severe=severe)
    elif p.objective == "mdl":
        res = learn(task, noisy=True, max_body=p.max_body, max_clauses=p.max_clauses,
                    timeout_s=p.timeout_s)
    else:
        raise SilSumoError(f"objective must be 'mdl' or 'fscore', got {p.objective!r}")
    h = res.hypothesis
    if h is not None and pre is not None:
        h = Hypothesis(h.head, tuple((Literal(pre),) + c for c in h.clauses))
    samples = [s["predicates"] for s in states]
    values = [s["features"] for s in states]
    labels = [bool(s["labels"][head]) for s in states]
    learned = [holds_on(h, s, v) for s, v in zip(samples, values)]
    hand = [bool(s["hand"][head]) for s in states]
    majority = sum(labels) * 2 >= len(labels)
    used = sorted({l.predicate for c in (h.clauses if h else ()) for l in c})
    return {"head": head, "states": len(states), "n_pos": sum(labels), "n_neg": len(labels) - sum(labels),
            "dataset_sha256": files_sha256(files), "task": str(path),
            "rule": h.to_prolog() if h else "", "status": res.status,
            "domain": pre, "domain_states": len(dom), "severe_negatives": severe.bit_count(),
            "severe_cost": p.severe_cost if p.objective == "fscore" else None,
            "severe_covered": sum(1 for x, y, st in zip(learned, labels, states)
                                  if x and not y and severe_negative(st, head)),
            "objective": p.objective + (f" beta={DEFAULT_BETA[head] if p.beta is None else p.beta:g}"
                                        if p.objective == "fscore" else ""),
            "thresholds": bias.describe(used),
            "candidates": bias.n_candidates, "kept": [n for n, _ in bias.kept],
            "learned_vs_outcome": _counts(learned, labels),
            "hand_vs_outcome": _counts(hand, labels),
            "majority_vs_outcome": _counts([majority] * len(labels), labels) | {"predicts": majority},
            "agreement_learned_hand": round(sum(a == b for a, b in zip(learned, hand)) / max(1, len(hand)), 3),
            "learn_s": round(time.perf_counter() - t0, 2), "limited_by": res.limited_by,
            "hypothesis": h}


# ----------------------------------------------------------------------------- the rule base
def _helpers(h: Hypothesis | None) -> list[tuple[str, str]]:
    """(derived name, base) of the catalogue's derived negations a learned rule uses (the rule
    loader knows the base predicates; ``_ge_`` thresholds it evaluates itself)."""
    out: dict[str, str] = {}
    derived = {d[0]: d[1] for d in map(_derived, PREDICATES) if d}
    for c in (h.clauses if h else ()):
        for l in c:
            if l.predicate in derived:
                out[l.predicate] = derived[l.predicate]
    return list(out.items())


def write_outcome_rule_base(learned: dict[str, dict[str, Any]], hand_rules: Path, out: Path) -> Path:
    """A SIL rule base: the hand rule base with the heads each outcome head replaces
    (``REPLACES``) defined through it; written to a temporary file and renamed."""
    replaced = {REPLACES[h][0] for h in learned} | {x for h in learned for x in REPLACES[h][1]}
    text = hand_rules.read_text(encoding="utf-8")
    prog = parse_program(text, str(hand_rules))
    lines = text.splitlines()
    keep = [lines[c.line - 1] for c in prog.clauses if c.head.predicate not in replaced]
    blocks = ["% SIL rule base with outcome-learned heads, written by",
              "% python -m sil_sumo learn --from-outcomes ... --rules-out FILE.",
              f"% The hand rules of {hand_rules.name} except: "
              + "; ".join(f"{REPLACES[h][0]} := not {h}" if REPLACES[h][0] != "brake" else f"brake := {h}"
                          for h in learned)
              + (f"; switched off (the outcome rule judges the action): {', '.join(sorted(x for h in learned for x in REPLACES[h][1]))}."
                 if any(REPLACES[h][1] for h in learned) else "."), ""]
    for head, r in learned.items():
        blocks.append(f"% {head}: {r['states']} states (+{r['n_pos']}/-{r['n_neg']}), dataset sha256="
                      f"{r['dataset_sha256']}, objective {r['objective']}, {r['status']}")
        for t in r["thresholds"]:
            blocks.append(f"%   threshold {t}")
        blocks.append(r["rule"] if r["rule"] else f"% (empty program: {head} never holds)")
        for name, base in _helpers(r["hypothesis"]):
            blocks.append(f"{name}(S) :- not({base}(S)).")
        target, off = REPLACES[head]
        if target == "brake":
            blocks.append(f"brake(S) :- {head}(S).")
        else:
            blocks.append(f"{target}(S) :- not({head}(S)).")
        for o in off:
            blocks.append(f"{o}(S) :- {NEVER[o]}(S), not({NEVER[o]}(S)).   % never true (switched off)")
        if not r["rule"]:   # an empty program: the head is never true, say so to the loader
            blocks.append(f"{head}(S) :- front_isBusy(S), not(front_isBusy(S)).   % never true (empty program)")
        blocks.append("")
    blocks.append("% The hand-labelled rules kept:")
    blocks.extend(keep)
    body = "\n".join(blocks) + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    os.fchmod(fd, 0o644)   # a rule file others read, like the shipped one
    with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(body)
    os.replace(tmp, out)
    return out




# ----------------------------------------------------------------------------- disagreements
#: What each compared decision is made of: (label, heads whose truth removes / chooses it).
DECISIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("LLC removed", ("llc_isFatal", "llcGap_isFatal", "llc_isRisky", "llcLaneEnd_isRisky", "lc_isTooLate")),
    ("RLC removed", ("rlc_isFatal", "rlcGap_isFatal", "rlc_isRisky", "rlcLaneEnd_isRisky", "lc_isTooLate")),
    ("brake", ("brake",)),
)
#: The outcome label that says whether each decision was right (True = it should hold).
DECISION_LABEL = {"LLC removed": ("llc_isSafe", False), "RLC removed": ("rlc_isSafe", False),
                  "brake": ("brake_isNeeded", True)}


def _vector(rb: Any, state: dict) -> list[bool]:
    """A rule base's evaluation vector from a stored state (predicates, then its thresholds)."""
    vec = [bool(state["predicates"][n]) for n in PREDICATES]
    return vec + [t.holds(float(state["features"][FEATURE_INDEX[t.feature]])) for t in rb.thresholds]


def _why(rb: Any, heads: Sequence[str], vec: list[bool]) -> str:
    """The heads that fired and the clause that made each fire (SIL's explanation style)."""
    parts = []
    for h in heads:
        conj = rb.rules[h].fired_clause(vec)
        if conj is not None:
            parts.append(f"{h}: " + (" ∧ ".join(l.predicate if l.positive else f"¬{l.predicate}"
                                                for l in conj) or "true"))
    return "; ".join(parts) or "no rule fired"


def disagreements(states: list[dict], hand_rules: Path, outcome_rules: Path) -> dict[str, Any]:
    """Where the two rule bases decide differently on the same states: per decision (LLC / RLC
    removed, brake) the count, which one the simulated outcome supports, and each state with
    both explanations and its rollouts."""
    a, b = RuleBase.load(hand_rules), RuleBase.load(outcome_rules)
    out: dict[str, Any] = {"states": len(states), "decisions": {}, "examples": []}
    for name, heads in DECISIONS:
        label, want = DECISION_LABEL[name]
        rows = {"disagree": 0, "outcome_supports_hand": 0, "outcome_supports_learned": 0}
        for i, s in enumerate(states):
            va, vb = _vector(a, s), _vector(b, s)
            ta = dict(zip(ALL_HEADS, a.evaluate(va)))
            tb = dict(zip(ALL_HEADS, b.evaluate(vb)))
            da, db = any(ta[h] for h in heads), any(tb[h] for h in heads)
            if da == db:
                continue
            rows["disagree"] += 1
            right = s["labels"][label] == want   # the decision should hold
            rows["outcome_supports_hand" if da == right else "outcome_supports_learned"] += 1
            out["examples"].append({
                "state": i, "decision": name, "where": f"{s['scenario']} {s['mode']} {s['direction']} "
                f"seed {s['seed']} episode {s['episode']} t={s['time_s']:.2f} s",
                "hand": da, "learned": db, "outcome_label": {label: s["labels"][label]},
                "hand_why": _why(a, heads, va), "learned_why": _why(b, heads, vb),
                "neighbours": s["neighbours"],
                "rollouts": {k: {x: r[x] for x in ("collided", "at_fault", "collision_class",
                                                   "min_front_ttc_s", "min_back_ttc_s", "censored")}
                             for k, r in s["rollouts"].items()}})
        out["decisions"][name] = rows
    return out
