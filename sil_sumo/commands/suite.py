"""``suite critical``: the critical-scenario suite with one or more policies, and its report;
``suite alks``: the UN R157 ALKS scenarios (``sil_sumo.commands.suite_alks``)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sil_sumo.commands import help_of
from sil_sumo.commands.suite_alks import register_alks
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES
from sil_sumo.core.paths import results_root
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments.batch import cpu_s, execute
from sil_sumo.experiments.benchmark import suite_section
from sil_sumo.experiments.store import ResultStore
from sil_sumo.experiments.suite import REFERENCE_POLICY, classify, render_suite_report, suite_specs, summary_table
from sil_sumo.metrics import EpisodeResult
from sil_sumo.policies import policy_names
from sil_sumo.policies.registry import check_policy
from sil_sumo.suite.case import DESIRED_SPEED_KMH
from sil_sumo.suite.critical import expand, families
from sil_sumo.suite.runtime import case_scenario, run_case, run_spec

#: Accepted desired speeds, km/h.
DESIRED_SPEED_RANGE_KMH: tuple[float, float] = (30.0, 180.0)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("suite", help=help_of("suite"),
                       description="Run a scenario suite: every case of every family in scenarios/critical/*.toml "
                                   "(or one --family / --case) with each --policy, into OUT/episodes.jsonl "
                                   "(resumable, as run); the cc driver classifies each case as preventable "
                                   "or not; then OUT/suite_report.md, suite_summary.csv and the pass maps.")
    ssub = p.add_subparsers(dest="suite", required=True, metavar="SUITE")
    c = ssub.add_parser("critical", help="critical scenarios: cut-in, cut-out, lead braking, gap acceptance, "
                                         "merge at a lane drop, tailgater")
    c.add_argument("--policy", nargs="+", default=["sil"], choices=policy_names(), help="policies to run")
    c.add_argument("--workers", type=int, default=1, help="worker processes (one simulation each)")
    c.add_argument("--out", type=Path, default=None,
                   help="results folder (default results/suite/critical_vNNN, NNN = the desired speed)")
    c.add_argument("--family", nargs="+", default=None, help="only these families (file [family] name)")
    c.add_argument("--case", default=None, help="only this case, e.g. cut_in_left/017 (its row's case id)")
    c.add_argument("--gui", action="store_true", help="with --case: watch it in sumo-gui")
    c.add_argument("--desired-speed-kmh", type=float, default=DESIRED_SPEED_KMH,
                   help="the AV's desired speed V_d (the paper's 110; 130 is the second standard setting)")
    c.add_argument("--rules", default=None, help="SIL rule base file (default rules/sil_rules.pl)")
    c.add_argument("--explain", action="store_true", help="store each step's decision in OUT/explanations/")
    c.add_argument("--no-rss", action="store_true", help="without the RSS judge (on by default in the suite)")
    c.add_argument("--no-classify", action="store_true", help="do not run the cc driver (no preventable split)")
    c.add_argument("--no-figures", action="store_true", help="no pass maps")
    c.add_argument("--retry-failed", action="store_true", help="rerun the cases stored as failed")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=cmd_suite)
    register_alks(ssub)


def _run_cases(args: argparse.Namespace, store: ResultStore, specs: list[EpisodeSpec], pol: str,
               gui_case: Any) -> int:
    """Run the cases of ``specs`` not yet in ``store`` with policy ``pol`` (a progress bar; with
    ``--gui``, ``gui_case`` in sumo-gui in this process); how many ran."""
    todo: list[EpisodeSpec] = []
    bars: list[Any] = []

    def planned(left: list[EpisodeSpec], dropped: int) -> None:
        todo.extend(left)
        if not args.gui:
            bars.append(tqdm(total=len(left), unit="case", desc=f"critical {pol}", file=sys.stderr,
                             disable=args.quiet or not left))

    def progress(res: EpisodeResult) -> None:
        for bar in bars:
            bar.update(1)
        if res.status == "failed":
            print(f"case {res.scenario}/{res.episode} failed: {res.error}", file=sys.stderr)

    def in_gui(spec: EpisodeSpec) -> EpisodeResult:
        return run_case(gui_case, pol, spec=spec, gui=True)

    try:
        execute(specs, store, workers=args.workers, on_result=progress, runner=run_spec,
                retry_failed=args.retry_failed, on_plan=planned, in_process=in_gui if args.gui else None)
    finally:
        for bar in bars:
            bar.close()
    return len(todo)


def cmd_suite(args: argparse.Namespace) -> int:
    """``suite``: run a scenario suite (cut-in, cut-out, braking, merge...) and write its pass maps.
    ``args``: the parsed command line; returns the exit code."""
    if args.workers < 1:
        raise SilSumoError("--workers must be >= 1")
    lo, hi = DESIRED_SPEED_RANGE_KMH
    if not lo <= args.desired_speed_kmh <= hi:
        raise SilSumoError(f"--desired-speed-kmh: {args.desired_speed_kmh:g} is outside [{lo:g}, {hi:g}]")
    if args.gui and not args.case:
        raise SilSumoError("--gui needs --case ID (one case to watch)")
    fams = families()
    if args.case:
        name, _, idx = args.case.partition("/")
        fams = [f for f in fams if f.name == name]
        if not fams or not idx.isdigit():
            raise SilSumoError(f"--case {args.case}: expected FAMILY/INDEX with a known family "
                               f"({', '.join(f.name for f in families())})")
    elif args.family:
        unknown = set(args.family) - {f.name for f in fams}
        if unknown:
            raise SilSumoError(f"--family: unknown {', '.join(sorted(unknown))} "
                               f"(known: {', '.join(f.name for f in fams)})")
        fams = [f for f in fams if f.name in args.family]
    vd = float(args.desired_speed_kmh)
    cases = {f.name: expand(f, vd) for f in fams}
    if args.case:
        index = int(args.case.partition("/")[2])
        if index >= len(cases[fams[0].name]):
            raise SilSumoError(f"--case {args.case}: {fams[0].name} has {len(cases[fams[0].name])} cases")
        cases = {fams[0].name: [cases[fams[0].name][index]]}
    out = args.out or results_root() / "suite" / f"critical_v{vd:g}"
    store = ResultStore(out)
    store.lock()
    policies = list(dict.fromkeys(args.policy))
    if not args.no_classify and REFERENCE_POLICY not in policies:
        policies.insert(0, REFERENCE_POLICY)    # the preventable / unpreventable split
    n_cases = sum(len(v) for v in cases.values())
    print(f"critical suite: {len(fams)} families, {n_cases} cases, policies {' '.join(policies)}, "
          f"V_d {vd:g} km/h -> {store.path}", file=sys.stderr)
    any_case = next(iter(cases.values()))[0]
    for pol in policies:
        options: dict[str, Any] = {}
        if args.rules and pol == "sil":
            options["rules"] = str(Path(args.rules).resolve())
        scenario = case_scenario(any_case)
        if pol in NEURAL_POLICIES:
            from sil_sumo.training.trainer import ensure_checkpoint  # lazy: torch, only for a neural policy

            ensure_checkpoint(pol, scenario, None, quiet=args.quiet)
        checked = check_policy(pol, scenario, **options)      # fail early on a bad rule file
        specs = suite_specs(fams, cases, pol, vd, options, checked.checkpoint,
                            record_dir=str(Path(out).resolve()) if args.explain else "", explain=args.explain,
                            rss=not args.no_rss)
        t0, w0 = cpu_s(), time.perf_counter()
        n_run = _run_cases(args, store, specs, pol, cases[fams[0].name][0])
        cpu, wall = cpu_s() - t0, time.perf_counter() - w0
        print(f"{pol}: {n_run} cases run now ({len(specs) - n_run} already stored), CPU time "
              f"{cpu:.1f} s, wall {wall:.1f} s, {args.workers} worker(s)")
    rows = store.all_rows()
    store.write_parquet()
    report = render_suite_report(Path(out), rows, fams, figures=not args.no_figures,
                                 benchmark=suite_section(rows))
    print(summary_table([r for r in rows if r["scenario"].startswith("critical/")],
                        classify([r for r in rows if r["scenario"].startswith("critical/")])))
    print(f"report: {report}")
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        print(f"{len(failed)} case(s) failed; first: {failed[0]['error']}; rerun with --retry-failed")
        return 1
    return 0
