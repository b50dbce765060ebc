"""``python -m sil_sumo learn``: induce rules from Popper task folders; regenerate the rule base.

  learn --task DIR [--noisy] [--json] [--max-body N] [--max-clauses N] [--timeout S]
                   [--negation auto|declared|all|none]
  learn --all --out rules/sil_rules.pl      every head (h1-h18) from freshly generated clean datasets
  learn --write-tasks DIR                   the datasets themselves (clean, noisy, full bias)
  learn --from-tracks SCENARIO              rules from recorded drivers (converted tracks)
  learn --from-outcomes HEAD --scenario S   rules from simulated outcomes (forked SUMO rollouts)
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

from sil_sumo.cache import data_dir_from, ensure_converted
from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.paths import default_rules
from sil_sumo.core.predicates import ALL_HEADS
from sil_sumo.core.scenario import load_scenario
from sil_sumo.logic.ilp import LearnResult, learn_task
from sil_sumo.logic.knowledge import SPECS, make_dataset, write_all

#: Header of the committed rule base.
RULE_BASE_HEADER = """\
% SIL rule base: the paper's h1-h10 (text order, sil_sumo.core.predicates.HEADS) and our h11-h21
% (gaps in the adjacent lanes, lanes that end; sil_sumo.core.predicates.SAFETY_HEADS), each learned by
% sil_sumo.logic.ilp (exact mode: the smallest program consistent with every example) from a
% freshly generated clean knowledge-acquisition dataset (sil_sumo.logic.knowledge).
% Regenerate with:  python -m sil_sumo learn --all --out rules/sil_rules.pl
% Read with sil_sumo.logic.rulebase.load_rule_base (one clause per line; a head's clauses are
% a disjunction).
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "learn", help="learn rules with the ILP learner (Popper task folders)",
        description="Learn the smallest program (monadic, or relational: non-recursive) from a "
                    "Popper task folder (bias.pl, bk.pl, exs.pl), or regenerate the SIL rule "
                    "base.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--task", metavar="DIR", help="a Popper task folder")
    src.add_argument("--all", action="store_true",
                     help="learn every head (h1-h21) from freshly generated clean datasets")
    src.add_argument("--write-tasks", metavar="DIR",
                     help="write the generated task folders (clean, 2-20%% noise, full bias)")
    src.add_argument("--from-tracks", metavar="SCENARIO",
                     help="learn lane-change and braking rules from a converted scenario's "
                          "recorded drivers (a scenario name or a sumo_nets/<name> folder)")
    src.add_argument("--from-outcomes", metavar="HEAD",
                     help="label states by simulated outcomes and learn HEAD (llc_isSafe, "
                          "rlc_isSafe, brake_isNeeded, or all of these three; stop_forSignal, "
                          "overtake_isSafe: from the plug-in's road studies, see --study); see --scenario")
    p.add_argument("--direction", choices=("both", "l2r", "r2l"), default="both",
                   help="with --from-tracks: only the vehicles travelling this way (default both)")
    p.add_argument("--tasks-dir", metavar="DIR",
                   help="with --from-tracks / --from-outcomes: keep the task folders (and the "
                        "labelled states.jsonl) here")
    oc = p.add_argument_group("--from-outcomes")
    oc.add_argument("--scenario", nargs="+", metavar="S", help="scenarios to sample states from")
    oc.add_argument("--mode", default="hybrid", choices=("replay", "reactive", "hybrid"),
                    help="traffic of the episodes and rollouts (default hybrid)")
    oc.add_argument("--families", nargs="+", default=[], metavar="F",
                    help="also sample states from critical-suite families (scenarios/critical/*.toml "
                         "names, e.g. lead_braking tailgater cut_in_left), SIL driving each case")
    oc.add_argument("--study", nargs="+", default=[], metavar="NAME", choices=("signals", "blocked"),
                    help="also sample states from the plug-in's road studies, SIL driving their "
                         "ego, one study run per --seeds value: signals (a netgenerate grid with "
                         "traffic lights) or blocked (a 3-lane road, a car standing in the ego's "
                         "lane); default for stop_forSignal / overtake_isSafe: its own study")
    oc.add_argument("--cases", type=int, default=12, metavar="N",
                    help="with --families: cases drawn per family (seeded; default 12)")
    oc.add_argument("--fork-chance", type=float, default=None, metavar="P",
                    help="chance that a step is forked (default 0.01; suite cases are short: 0.05)")
    oc.add_argument("--seeds", nargs="+", type=int, default=[0], metavar="N")
    oc.add_argument("--episodes", type=int, default=20, metavar="N",
                    help="episodes per seed and direction (default 20)")
    oc.add_argument("--states", type=int, default=None, metavar="N",
                    help="at most N forked states per scenario (default 300); with "
                         "--from-tracks: at most N recorded states (default 4000)")
    oc.add_argument("--horizon", type=float, default=None, metavar="S",
                    help="rollout horizon, s (default OutcomeParams.horizon_s)")
    oc.add_argument("--states-file", nargs="+", metavar="FILE",
                    help="re-learn from labelled states written before (no simulation); "
                         "several files are pooled")
    oc.add_argument("--focus", choices=("near", "closing", "side"), default="near",
                    help="states forked at the full chance: a vehicle near (default), the AV "
                         "closing on its leader (for brake_isNeeded), or a vehicle alongside / a "
                         "follower closing (side: for the lane-change heads)")
    oc.add_argument("--danger", choices=("ttc", "rss"), default="ttc",
                    help="a dangerous situation in the labels: a time to collision below 1.5 s "
                         "(ttc, default) or an RSS-dangerous situation the AV created (rss: ad-rss)")
    oc.add_argument("--objective", choices=("mdl", "fscore"), default="fscore",
                    help="fscore (best F_beta within the bounds, default) or mdl (two-part code); "
                         "--from-tracks always reports both (held-out figures: fscore)")
    oc.add_argument("--folds", type=int, default=5, metavar="K",
                    help="with --from-tracks: held-out folds over the recorded vehicles (default 5)")
    oc.add_argument("--beta", type=float, default=None,
                    help="F_beta's beta for --objective fscore (default per head: 0.25 for "
                         "*_isSafe, 2 for brake_isNeeded)")
    oc.add_argument("--rules-out", metavar="FILE",
                    help="write a SIL rule base driving with the outcome-learned heads")
    p.add_argument("--out", metavar="FILE", help="with --all: the rule base to write "
                   "(default: print it)")
    p.add_argument("--noisy", action="store_true",
                   help="labels may be wrong: minimise a two-part code length in bits (MDL) "
                        "with a significance margin per clause (docs/learner.md)")
    p.add_argument("--json", action="store_true", help="print a JSON report instead")
    p.add_argument("--max-body", type=int, metavar="N", help="maximum body literals per clause")
    p.add_argument("--max-clauses", type=int, metavar="N", help="maximum clauses")
    p.add_argument("--timeout", type=float, metavar="S", help="search time limit, s")
    p.add_argument("--negation", choices=("auto", "declared", "all", "none"), default="auto",
                   help="which not(p) literals the language has: declared = only where the bias "
                        "declares the negation (a body predicate defined as not(p)), all, none "
                        "(Popper's definite programs); auto = declared if the bias declares "
                        "any, else all (default)")
    p.add_argument("--engine", choices=("auto", "python", "clingo"), default="auto",
                   help="BK evaluation (default auto: our bitset evaluator, clingo when needed)")
    p.add_argument("--allow-unknown-constants", action="store_true",
                   help="accept examples over constants the BK never mentions (all-false)")
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    for name in ("max_body", "max_clauses"):
        v = getattr(args, name)
        if v is not None and v < 0:
            raise SilSumoError(f"--{name.replace('_', '-')} must be >= 0, got {v}")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise SilSumoError(f"--timeout must be a finite number > 0, got {args.timeout}")
    if args.out:
        safe_io.check_target(args.out)
    if args.out and not args.all:
        raise SilSumoError("--out is only used with --all")


def _learn(path: str | Path, args: argparse.Namespace, noisy: bool | None = None) -> LearnResult:
    return learn_task(path, noisy=args.noisy if noisy is None else noisy, max_body=args.max_body,
                      max_clauses=args.max_clauses, timeout_s=args.timeout, engine=args.engine,
                      allow_unknown_constants=args.allow_unknown_constants,
                      negation=args.negation)


def run(args: argparse.Namespace) -> int:
    """``learn``: learn rules with the ILP learner (Popper task folders, or ``--all`` the SIL heads).
    ``args``: the parsed command line; returns the exit code."""
    _check(args)
    if args.write_tasks:
        paths = write_all(args.write_tasks)
        print(f"wrote {len(paths)} task folders under {args.write_tasks}")
        return 0
    if args.all:
        return _run_all(args)
    if args.from_tracks:
        return _run_tracks(args)
    if args.from_outcomes:
        return _run_outcomes(args)
    res = _learn(args.task, args)
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    for w in res.limited_by:
        print(f"note: {res.status}: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(res.to_dict(), indent=2))
    elif res.hypothesis is None:
        hint = "; if labels may be wrong, try --noisy" if res.status == "no_solution" \
            and not res.noisy else ""
        why = "; ".join(res.limited_by)
        print(f"% no program found: {res.status}{' — ' + why if why else ''}{hint}")
    else:
        text = res.to_prolog()
        print(text if text else f"% {res.to_dict()['head']} is never true (empty program)")
    if res.hypothesis is None:
        return 1
    return 0


def _bound(res: LearnResult, name: str) -> str:
    """A bound as used: 'none' when neither bias.pl nor the command line set one (exact
    mode's size-ordered search needs none)."""
    b = res.stats.get("bounds", {}).get(name, getattr(res, name))
    return "none" if b is None else str(b)


def _run_all(args: argparse.Namespace) -> int:
    blocks, reports = [RULE_BASE_HEADER], []
    with tempfile.TemporaryDirectory(prefix="sil_tasks_") as tmp:
        for i, head in enumerate(ALL_HEADS, start=1):
            ds = make_dataset(head)
            folder = ds.write(Path(tmp) / head)
            res = _learn(folder, args, noisy=False)
            if res.hypothesis is None:
                raise SilSumoError(f"{head}: no consistent program ({res.status})")
            spec = SPECS[head]
            blocks.append(
                f"\n% h{i} {head} ({spec.category} / {spec.action}; paper Table 'rules' "
                f"{spec.table_label})\n"
                f"% dataset sha256={ds.sha256()} examples={len(ds.labels)} "
                f"(+{ds.n_pos}/-{ds.n_neg}) bias={res.stats['literals'] // 2} body predicates\n"
                f"% settings: exact max_body={_bound(res, 'max_body')} "
                f"max_clauses={_bound(res, 'max_clauses')} "
                f"| size={res.hypothesis.size} status={res.status} tp={res.tp} fp={res.fp} "
                f"tn={res.tn} fn={res.fn} | learned in {res.time_s:.3f} s\n"
                + res.to_prolog() + "\n")
            reports.append(res.to_dict() | {"sha256": ds.sha256()})
    text = "".join(blocks)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        safe_io.write_text(out, text)
    if args.json:
        print(json.dumps(reports, indent=2))
    elif not args.out:
        print(text, end="")
    else:
        total = sum(r["time_s"] for r in reports)
        print(f"wrote {args.out}: {len(reports)} rules, learned in {total:.3f} s total")
    return 0


def _scenario_folder(arg: str) -> Path:
    """A converted scenario folder from a path or a scenario name (converting if needed)."""
    path = Path(arg)
    if (path / "tracks.parquet").is_file():
        return path
    scenario = load_scenario(arg)
    return ensure_converted(scenario, data_dir_from(None)).root


def _run_tracks(args: argparse.Namespace) -> int:
    # --from-tracks only: demonstrations imports numpy and pandas (via core.perception and the
    # track reader), 0.2 s that learn --task must not pay at start-up
    from sil_sumo.logic.demonstrations import (  # noqa: PLC0415  # lazy: numpy/pandas
        DEMO_HEADS,
        DemoParams,
        HeldOutParams,
        extract_demonstrations,
        heldout_evaluation,
        learn_from_tracks,
    )

    folder = _scenario_folder(args.from_tracks)
    if args.states is not None and args.states < 1:
        raise SilSumoError(f"--states must be >= 1, got {args.states}")
    if args.folds < 2:
        raise SilSumoError(f"--folds must be >= 2, got {args.folds}")
    params = DemoParams(**{k: v for k, v in (("max_body", args.max_body),
                                             ("max_clauses", args.max_clauses),
                                             ("timeout_s", args.timeout),
                                             ("max_samples", args.states)) if v is not None})
    demo = extract_demonstrations(folder, params)
    if args.direction != "both":   # one carriageway's vehicles (highD records two)
        demo = demo.of_direction(args.direction)
        if not demo.samples:
            raise SilSumoError(f"--from-tracks {args.from_tracks}: no recorded vehicle travels "
                               f"{args.direction}")
    with tempfile.TemporaryDirectory(prefix="sil_demo_") as tmp:
        results, info = learn_from_tracks(folder, args.tasks_dir or tmp, params, demo)
        held = heldout_evaluation(demo, Path(args.tasks_dir or tmp) / "heldout",
                                  HeldOutParams(folds=args.folds))
    if args.json:
        print(json.dumps({"info": info, "results": [r.to_dict() for r in results],
                          "heldout": held}, indent=2))
        return 0
    print(f"% rules from demonstrations: {info['scenario']} ({info['samples']} states of "
          f"{info['vehicles']} recorded vehicles{', SYNTHETIC data' if info['synthetic'] else ''}"
          + (f"; direction {args.direction}" if args.direction != "both" else "") + ")")
    for r in results:
        d, lr = r.to_dict(), r.learned
        print(f"\n% {r.head}: {r.n_pos} positive / {r.n_neg} negative states; MDL cost {lr.cost}"
              f" ({lr.status}); agreement with the recorded actions: precision "
              f"{lr.precision:.2f} recall {lr.recall:.2f}")
        print(f"% the paper's rules ({DEMO_HEADS[r.head]}) on the same states: precision "
              f"{d['paper_precision']:.2f} recall {d['paper_recall']:.2f}")
        text = lr.to_prolog()
        print(text if text else f"% (empty program: no rule pays for itself; {r.head} is "
                                f"predicted false everywhere)")
    print(f"\n% held out: best-F1 rules (<= 2 clauses of <= 3 literals, learned thresholds) "
          f"learned on the vehicles of {held['folds'] - 1} folds, scored on the other fold's "
          f"vehicles ({held['vehicles']} vehicles); mean +- 95 % CI over {held['folds']} folds")
    print("% head        | rule from        | precision     | recall        | F1            | accuracy")
    for head, h in held["heads"].items():
        if "skipped" in h:
            print(f"% {head:11s} | skipped: {h['skipped']}")
            continue
        for name, label in (("learned", "learned (F1)"), ("paper", "h1-h10"), ("majority", "majority class")):
            c = h[name]
            print(f"% {head:11s} | {label:16s} | " + " | ".join(
                f"{c[m]['mean']:.2f} +- {c[m]['ci95']:.2f}" for m in ("precision", "recall", "f1", "accuracy")))
        print(f"%   {head} from every vehicle ({h['n_pos']} positive of {h['n']}):")
        print("\n".join(f"%     threshold {t}" for t in h["thresholds"]))
        print(h["rule"] if h["rule"] else f"% (empty program for {head})")
    for s in info.get("skipped", []):
        print(f"% skipped {s}")
    return 0


def _run_outcomes(args: argparse.Namespace) -> int:
    """``--from-outcomes``: label states by simulation (or read them), learn, report."""
    # lazy: the labeller imports libsumo, numpy and the episode loop; learn --task must not
    from sil_sumo.episode.outcomes import OUTCOME_HEADS, OutcomeParams  # noqa: PLC0415  # lazy: libsumo/numpy
    from sil_sumo.experiments.outcome_rules import (  # noqa: PLC0415  # lazy: libsumo/numpy
        LEARNABLE_HEADS,
        REPLACES,
        OutcomeLearnParams,
        collect_states,
        disagreements,
        learn_head,
        read_states,
        write_outcome_rule_base,
    )
    from sil_sumo.plugin.outcomes import ROAD_OUTCOME_HEADS, RoadOutcomeParams  # noqa: PLC0415  # lazy: libsumo

    heads = list(OUTCOME_HEADS) if args.from_outcomes == "all" else [args.from_outcomes]
    for h in heads:
        if h not in LEARNABLE_HEADS:
            raise SilSumoError(f"--from-outcomes: unknown head {h!r} (one of "
                               f"{', '.join(LEARNABLE_HEADS)}, or all)")
    studies = list(dict.fromkeys(args.study))
    if args.states_file is None and not args.scenario and not args.families and not studies:
        studies = [ROAD_OUTCOME_HEADS[h] for h in heads if h in ROAD_OUTCOME_HEADS]
    if args.states_file is None and not args.scenario and not args.families and not studies:
        raise SilSumoError("--from-outcomes needs --scenario S [S ...], --families F [F ...], "
                           "--study NAME [NAME ...] or --states-file FILE")
    if args.cases < 1:
        raise SilSumoError(f"--cases must be >= 1, got {args.cases}")
    if args.states is None:
        args.states = 300
    if args.episodes < 1 or args.states < 1:
        raise SilSumoError("--episodes and --states must be >= 1")
    if args.horizon is not None and args.horizon <= 0:
        raise SilSumoError(f"--horizon must be > 0, got {args.horizon}")
    root = Path(args.tasks_dir) if args.tasks_dir else Path(tempfile.mkdtemp(prefix="sil_outcomes_"))
    if args.states_file:
        states, info = [], {"scenarios": {}, "mode": set(), "files": args.states_file}
        for f in args.states_file:
            st, inf = read_states(Path(f))
            states.extend(st)
            for k, v in inf.get("scenarios", {}).items():
                info["scenarios"][f"{k} ({Path(f).name})"] = v
            info["mode"].add(inf.get("mode", "?"))
        info["mode"] = "+".join(sorted(info["mode"]))
        label_s = 0.0
    else:
        if args.fork_chance is not None and not 0 < args.fork_chance <= 1:
            raise SilSumoError(f"--fork-chance must be in (0, 1], got {args.fork_chance}")
        params = OutcomeParams(focus=args.focus, danger_by=args.danger,
                               **({} if args.horizon is None else {"horizon_s": args.horizon}),
                               **({} if args.fork_chance is None else {"fork_probability": args.fork_chance}))
        road = RoadOutcomeParams(**({} if args.horizon is None else {"horizon_s": args.horizon}),
                                 **({} if args.fork_chance is None else {"fork_probability": args.fork_chance}))
        for sc in args.scenario or ():
            _scenario_folder(sc)          # converted on demand, as --from-tracks does
        t0 = time.perf_counter()
        states, info = collect_states(args.scenario or (), args.mode, args.seeds, args.episodes,
                                      args.states, params, root / "states.jsonl", args.families,
                                      args.cases, studies, road)
        label_s = time.perf_counter() - t0
    if not states:
        raise SilSumoError("no state could be forked (more episodes, or a longer recording)")
    lp = OutcomeLearnParams(objective=args.objective, beta=args.beta,
                            **{k: v for k, v in (("max_body", args.max_body),
                                                 ("max_clauses", args.max_clauses),
                                                 ("timeout_s", args.timeout)) if v is not None})
    results, skipped = {}, {}
    for h in heads:
        try:
            results[h] = learn_head(h, states, root / h, lp)
        except SilSumoError as exc:   # with 'all': a head whose labels are all alike is skipped
            if len(heads) == 1:
                raise
            skipped[h] = str(exc)
    if not results:
        raise SilSumoError("; ".join(skipped.values()))
    states_src = ", ".join(args.states_file) if args.states_file else str(root / "states.jsonl")
    report = {"info": info, "labelling_s": round(label_s, 1), "states_file": states_src,
              "results": [{k: v for k, v in r.items() if k != "hypothesis"} for r in results.values()],
              "skipped": skipped}
    if args.rules_out:   # the heads a SIL rule base drives with (a road head's rule is reported)
        write_outcome_rule_base({h: r for h, r in results.items() if h in REPLACES}, default_rules(),
                                Path(args.rules_out))
        report["disagreements"] = disagreements(states, default_rules(), Path(args.rules_out))
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"% rules from simulated outcomes: {len(states)} states "
          f"({', '.join(k + ': ' + str(v['states']) for k, v in info['scenarios'].items())}; "
          f"mode {info['mode']}), " + (f"labelled in {label_s:.0f} s; states: " if not args.states_file
                                        else "read from ") + report["states_file"])
    for r in results.values():
        print(f"\n% {r['head']}: +{r['n_pos']}/-{r['n_neg']} ({r['objective']}, {r['status']}, "
              f"learned in {r['learn_s']} s; {len(r['kept'])} of {r['candidates']} candidates kept)")
        for t in r["thresholds"]:
            print(f"%   threshold {t}")
        print(r["rule"] if r["rule"] else f"% (empty program: {r['head']} never holds)")
        for name in ("learned", "hand", "majority"):
            c = r[f"{name}_vs_outcome"]
            print(f"%   {name:8s} vs outcome labels: precision {c['precision']:.2f} recall "
                  f"{c['recall']:.2f} F1 {c['f1']:.2f} accuracy {c['accuracy']:.2f}")
        print(f"%   agreement learned/hand rule on the same states: {r['agreement_learned_hand']:.2f}")
    for h, why in skipped.items():
        print(f"\n% {h}: skipped ({why})")
    if args.rules_out:
        dis = report["disagreements"]
        print(f"\n% wrote {args.rules_out}; where it and the hand rule base decide differently "
              f"on these {dis['states']} states:")
        for name, c in dis["decisions"].items():
            print(f"%   {name}: {c['disagree']} states; the simulated outcome supports the hand "
                  f"rules on {c['outcome_supports_hand']}, the learned on {c['outcome_supports_learned']}")
        for ex in dis["examples"][:6]:
            print(f"%   e.g. {ex['decision']} at {ex['where']}: hand {ex['hand']} ({ex['hand_why']}) / "
                  f"learned {ex['learned']} ({ex['learned_why']}); outcome {ex['outcome_label']}")
    return 0
