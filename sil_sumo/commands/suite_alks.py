"""``suite alks``: ASAM's OpenSCENARIO ALKS scenarios (UN R157 test scenarios) with a policy.

Runs the 15 concrete scenarios from their own files and a seeded sample of each variation grid
(``--full-grid``: every valid combination), with the policies asked and the cc reference driver,
which classifies each collision as preventable or unpreventable; prints and writes the ALKS
table (``OUT/alks_table.md``, ``OUT/alks_summary.json``) beside the rows
(``OUT/episodes.jsonl``, the store of ``run``: a rerun resumes). See docs/alks.md.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import POLICY_NAMES
from sil_sumo.core.paths import results_root
from sil_sumo.experiments.alks import alks_table, run_alks, write_outputs
from sil_sumo.experiments.batch import cpu_s
from sil_sumo.suite.alks import AlksParams, catalogue


def register_alks(sub: argparse._SubParsersAction) -> None:
    """Add ``alks`` to the ``suite`` command's sub-commands."""
    p = sub.add_parser("alks", help="ASAM's OpenSCENARIO ALKS scenarios (UN R157), classified by cc",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    p.add_argument("--policy", nargs="+", required=True, choices=POLICY_NAMES,
                   help="policies to run (cc always runs too: it classifies the cases)")
    p.add_argument("--full-grid", action="store_true",
                   help="every valid combination of each variation file (default: a seeded sample)")
    p.add_argument("--sample", type=int, default=AlksParams().sample_per_scenario,
                   help="variations drawn per scenario (default %(default)s)")
    p.add_argument("--scenario", nargs="+", default=None, metavar="KEY",
                   help="only these scenarios (" + ", ".join(s.key for s in catalogue()) + ")")
    p.add_argument("--seed", type=int, default=0, help="seed of the sample and of the cases")
    p.add_argument("--out", type=Path, default=None, help="results folder (default results/suite/alks)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes (one simulation each)")
    p.add_argument("--no-rss", action="store_true", help="do not judge every step with RSS (ad-rss; on by default)")
    p.add_argument("--explain", action="store_true",
                   help="store each step's decision in OUT/traces/KEY/POLICY/explanations/ (read them with "
                        "'explain --run OUT/traces/KEY/POLICY --episode INDEX --time T')")
    p.set_defaults(func=cmd_alks)


def cmd_alks(args: argparse.Namespace) -> int:
    """``suite alks``: run the UN R157 ALKS scenarios. ``args``: the parsed command line; returns the exit code."""
    out = args.out or results_root() / "suite" / "alks"
    known = [s.key for s in catalogue()]
    bad = [k for k in args.scenario or () if k not in known]
    if bad:
        raise SilSumoError(f"--scenario {' '.join(bad)}: no such ALKS scenario (known: {', '.join(known)})")
    if args.workers < 1:
        raise SilSumoError("--workers must be >= 1")
    params = AlksParams(sample_per_scenario=args.sample)
    t0, c0 = time.perf_counter(), cpu_s()
    report = run_alks(args.policy, out, seed=args.seed, full_grid=args.full_grid, keys=args.scenario,
                      params=params, progress=lambda msg: print(msg, flush=True), explain=args.explain,
                      rss=not args.no_rss, workers=args.workers)
    table, summary = write_outputs(report, out)
    print(alks_table(report), end="")
    print(f"rows: {out / 'episodes.jsonl'}; table: {table}; summary: {summary}")
    print(f"time: {time.perf_counter() - t0:.1f} s wall, {cpu_s() - c0:.1f} s CPU (this process and its workers), "
          f"{args.workers} worker(s)")
    return 0
