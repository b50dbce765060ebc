"""``python -m sil_sumo learn``: induce rules from Popper task folders; regenerate the rule base.

  learn --task DIR [--noisy] [--json] [--max-body N] [--max-clauses N] [--timeout S]
                   [--negation auto|declared|all|none]
  learn --all --out rules/sil_rules.pl      every head (h1-h18) from freshly generated clean datasets
  learn --write-tasks DIR                   the datasets themselves (clean, noisy, full bias)
  learn --from-tracks SCENARIO              rules from recorded drivers (converted tracks)
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

from sil_sumo.cache import data_dir_from, ensure_converted
from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.predicates import ALL_HEADS
from sil_sumo.core.scenario import load_scenario
from sil_sumo.logic.ilp import LearnResult, learn_task
from sil_sumo.logic.knowledge import SPECS, make_dataset, write_all

#: Header of the committed rule base.
RULE_BASE_HEADER = """\
% SIL rule base: the paper's h1-h10 (text order, sil_sumo.core.predicates.HEADS) and our h11-h18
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
                     help="learn every head (h1-h18) from freshly generated clean datasets")
    src.add_argument("--write-tasks", metavar="DIR",
                     help="write the generated task folders (clean, 2-20%% noise, full bias)")
    src.add_argument("--from-tracks", metavar="SCENARIO",
                     help="learn lane-change and braking rules from a converted scenario's "
                          "recorded drivers (a scenario name or a sumo_nets/<name> folder)")
    p.add_argument("--tasks-dir", metavar="DIR",
                   help="with --from-tracks: keep the demonstration task folders here")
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
    _check(args)
    if args.write_tasks:
        paths = write_all(args.write_tasks)
        print(f"wrote {len(paths)} task folders under {args.write_tasks}")
        return 0
    if args.all:
        return _run_all(args)
    if args.from_tracks:
        return _run_tracks(args)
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
    from sil_sumo.logic.demonstrations import DEMO_HEADS, DemoParams, learn_from_tracks  # noqa: PLC0415, E501  # lazy: numpy/pandas

    folder = _scenario_folder(args.from_tracks)
    params = DemoParams(**{k: v for k, v in (("max_body", args.max_body),
                                             ("max_clauses", args.max_clauses),
                                             ("timeout_s", args.timeout)) if v is not None})
    with tempfile.TemporaryDirectory(prefix="sil_demo_") as tmp:
        results, info = learn_from_tracks(folder, args.tasks_dir or tmp, params)
    if args.json:
        print(json.dumps({"info": info, "results": [r.to_dict() for r in results]}, indent=2))
        return 0
    print(f"% rules from demonstrations: {info['scenario']} ({info['samples']} states of "
          f"{info['vehicles']} recorded vehicles{', SYNTHETIC data' if info['synthetic'] else ''})")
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
    for s in info.get("skipped", []):
        print(f"% skipped {s}")
    return 0
