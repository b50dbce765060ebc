"""``experiment paper``: the paper's Table in SUMO end to end; ``report DIR``: re-render it from rows."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any, Callable

from tqdm import tqdm

from sil_sumo.cache import check_results_dir, data_dir_from
from sil_sumo.commands import help_of
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import PAPER_POLICIES, PAPER_R2L_SIGNS, PROTOCOLS, TRAFFIC_MODES
from sil_sumo.core.paths import results_root
from sil_sumo.experiments.benchmark_run import (
    BENCHMARK_POLICIES,
    BENCHMARK_SPEEDS_KMH,
    BenchmarkConfig,
    render_folder,
    run_benchmark,
)
from sil_sumo.experiments.paper import Manifest, PaperConfig, run_experiment
from sil_sumo.experiments.report import compact_store, render_report


def register(sub: argparse._SubParsersAction) -> None:
    e = sub.add_parser("experiment", help=help_of("experiment"))
    esub = e.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    p = esub.add_parser("paper", help="all policies on HighD L2R/R2L, SIL on NGSIM, per traffic mode",
                        description="Train missing neural baselines (HighD L2R), run every policy on the HighD "
                                    "scenario in both directions and SIL on NGSIM, in each traffic mode, into one "
                                    "resumable result store OUT/episodes.jsonl; then write table.md, table.csv, "
                                    "figures and report.md. Rerunning the same command resumes.")
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed and cell (paper: 100)")
    p.add_argument("--policy-episodes", nargs="+", default=[], metavar="POLICY=N",
                   help="other episodes per seed for some policies, e.g. gail=10 (slow baselines)")
    p.add_argument("--seeds", type=int, default=5, help="number of seeds: 0 .. N-1 (paper: several)")
    p.add_argument("--policies", nargs="+", default=list(PAPER_POLICIES),
                   help=f"policies (default the paper's: {' '.join(PAPER_POLICIES)}; also keep, idm)")
    p.add_argument("--modes", nargs="+", choices=TRAFFIC_MODES, default=list(TRAFFIC_MODES), help="traffic modes")
    p.add_argument("--protocol", nargs="+", choices=PROTOCOLS, default=["strict"], dest="protocols",
                   help="evaluation protocol(s), each a section of the table: strict (ours) and/or paper (the "
                        "authors' loop); e.g. --protocol strict paper (docs/protocols.md)")
    p.add_argument("--paper-r2l-sign", choices=PAPER_R2L_SIGNS, default=PAPER_R2L_SIGNS[0],
                   help="paper protocol: R2L lateral sign, fixed (ours) or as-coded (the authors': R2L lane "
                        "changes diverge and leave the road); docs/protocols.md point 7")
    p.add_argument("--highd", default="highd_25", help="HighD scenario (name or .toml path)")
    p.add_argument("--ngsim", default="ngsim_us101", help="NGSIM scenario (name or .toml path); 'none' = skip")
    p.add_argument("--workers", type=int, default=1, help="worker processes / Ray tasks in flight")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", "--ray-address", dest="address", default=None,
                   help="Ray cluster address for --backend ray (default: start a local Ray instance)")
    p.add_argument("--out", type=Path, default=results_root() / "paper",
                   help="results folder (default results/paper; $SIL_SUMO_RESULTS replaces results/)")
    p.add_argument("--data-dir", default=None, help="real dataset folder (else $SIL_SUMO_DATA, else synthetic)")
    p.add_argument("--samples", type=int, default=2,
                   help="episodes per cell (first seed) that store per-step records for the figures")
    p.add_argument("--no-train", action="store_true", help="leave out a neural baseline without a checkpoint")
    p.add_argument("--rss", action="store_true",
                   help="judge every step with RSS (ad-rss): rss_* fields and table rows; costs several x per "
                        "step (python -m sil_sumo bench --rss; docs/rss.md)")
    p.add_argument("--no-figures", action="store_true", help="table only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--desired-speed-kmh", type=float, default=None,
                   help="the AV's desired speed V_d (default each scenario's: the paper's 110; 130 is the second "
                        "standard setting); recorded in the rows' inputs when it differs")
    p.set_defaults(func=cmd_paper)

    b = esub.add_parser("benchmark", help="every policy side by side: reactive HighD and NGSIM at 110 and 130 km/h, "
                                          "with the critical suite and the ALKS set",
                        description="Run every policy on reactive HighD and NGSIM traffic at each desired speed "
                                    "(one resumable store per speed, OUT/reactive_vNNN), then write OUT/benchmark.md "
                                    "and benchmark.csv: a line per policy, mean ± 95 % CI over seeds, marks where a "
                                    "policy and SIL differ beyond them; beside them the benchmark table of a "
                                    "'suite critical' store (--suite) and the ALKS table of a 'suite alks' store "
                                    "(--alks). Rerunning the same command resumes; 'report OUT' re-renders.")
    b.add_argument("--policies", nargs="+", default=list(BENCHMARK_POLICIES), help="policies (default: all seven)")
    b.add_argument("--speeds-kmh", nargs="+", type=float, default=list(BENCHMARK_SPEEDS_KMH),
                   help="the AV's desired speeds V_d, one store each (default 110 130)")
    b.add_argument("--seeds", type=int, default=5, help="seeds 0 .. N-1 (the intervals are over seeds; >= 2)")
    b.add_argument("--episodes", type=int, default=10, help="episodes per seed and cell")
    b.add_argument("--highd", default="highd_25", help="HighD scenario (name or .toml path)")
    b.add_argument("--ngsim", default="ngsim_us101", help="NGSIM scenario (name or .toml path); 'none' = skip")
    b.add_argument("--directions", nargs="+", default=[], choices=("l2r", "r2l"),
                   help="only these travel directions (default: each scenario's)")
    b.add_argument("--suite", type=Path, default=None,
                   help="a 'suite critical' store to tabulate (default results/suite/critical_v110 if it has rows)")
    b.add_argument("--alks", type=Path, default=None,
                   help="a 'suite alks' store to tabulate (default results/suite/alks if it has rows)")
    b.add_argument("--rss", action="store_true", help="judge every highway step with RSS (ad-rss; several x per step)")
    b.add_argument("--train", action="store_true", help="train a missing neural checkpoint first (default: leave it out)")
    b.add_argument("--workers", type=int, default=1, help="worker processes")
    b.add_argument("--out", type=Path, default=results_root() / "benchmark", help="results folder")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_benchmark)

    r = sub.add_parser("report", help=help_of("report"),
                       description="Read DIR/episodes.jsonl (and DIR/experiment.json, DIR/steps/) and write "
                                   "table.md, table.csv, figures/ and report.md; runs no simulation. DIR may also "
                                   "be an 'experiment benchmark' folder (benchmark.md), a 'suite critical' store "
                                   "(suite_report.md, pass maps) or a 'suite alks' store (alks_table.md).")
    r.add_argument("dir", type=Path, help="experiment results folder")
    r.add_argument("--no-figures", action="store_true", help="table only")
    r.add_argument("--compact", action="store_true",
                   help="first shorten stored collision traces to their last decision (smaller episodes.jsonl)")
    r.set_defaults(func=cmd_report)


def cmd_paper(args: argparse.Namespace) -> int:
    """``experiment``: reproduce the paper's experiment into a result store, then its table and figures.
    ``args``: the parsed command line; returns the exit code."""
    if args.seeds < 1:
        raise SilSumoError("--seeds must be >= 1")
    if args.samples < 0:
        raise SilSumoError("--samples must be >= 0")
    check_results_dir(args.out, data_dir_from(args.data_dir))
    per: list[tuple[str, int]] = []
    for item in args.policy_episodes:
        name, _, n = item.partition("=")
        if not n.isdigit() or int(n) < 1:
            raise SilSumoError(f"--policy-episodes {item!r}: expected POLICY=N with N >= 1")
        per.append((name, int(n)))
    cfg = PaperConfig(policy_episodes=tuple(per), episodes=args.episodes, seeds=tuple(range(args.seeds)), policies=tuple(args.policies),
                      modes=tuple(args.modes), protocols=tuple(dict.fromkeys(args.protocols)), highd=args.highd,
                      paper_r2l_sign=args.paper_r2l_sign,
                      ngsim="" if args.ngsim.lower() == "none" else args.ngsim,
                      data_dir=args.data_dir or "", sample_episodes=args.samples, train=not args.no_train,
                      rss=args.rss, desired_speed_kmh=args.desired_speed_kmh)
    command = _command_line("paper")
    bar = None if args.quiet else tqdm(unit="ep", desc="paper experiment", file=sys.stderr)
    progress = _progress(bar, lambda res: f"{res.policy} {res.direction} {res.mode}")
    try:
        summary = run_experiment(cfg, args.out, workers=args.workers, backend=args.backend,
                                 ray_address=args.address, command=command, on_result=progress)
    finally:
        if bar is not None:
            bar.close()
    print(f"{summary['run']} episodes run now ({summary['planned']} planned) in {summary['wall_s']:.0f} s",
          file=sys.stderr)
    info = render_report(args.out, figures=not args.no_figures)
    print((args.out / "table.md").read_text())
    print(f"report: {args.out / 'report.md'} ({len(info['figures'])} figures)", file=sys.stderr)
    return 0


def _command_line(experiment: str) -> str:
    """The command as typed, for the run's manifest (its name when called from Python)."""
    if sys.argv[1:2] == ["experiment"]:
        return "python -m sil_sumo " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    return f"python -m sil_sumo experiment {experiment} ..."


def _progress(bar: tqdm | None, describe: Callable[[Any], str]) -> Callable[[Any], None]:
    """The per-episode callback: advance ``bar`` with ``describe(result)`` and its end, and say
    a failed episode on stderr (the batch goes on)."""
    def progress(res: Any) -> None:
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{describe(res)}: {res.end_reason or res.status}")
        if res.status == "failed":
            print(f"episode {res.key()} failed: {res.error}", file=sys.stderr)
    return progress


def _default_store(path: Path | None, default: Path) -> str:
    """``path`` (resolved), else ``default`` when it holds rows, else ''."""
    if path is not None:
        return str(path.resolve())
    has = (default / "episodes.jsonl").is_file() or (default / "episodes.jsonl.gz").is_file()
    return str(default.resolve()) if has else ""


def cmd_benchmark(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise SilSumoError("--workers must be >= 1")
    if args.episodes < 1:
        raise SilSumoError("--episodes must be >= 1")
    cfg = BenchmarkConfig(policies=tuple(dict.fromkeys(args.policies)), speeds_kmh=tuple(args.speeds_kmh),
                          highd=args.highd, ngsim="" if args.ngsim.lower() == "none" else args.ngsim,
                          directions=tuple(args.directions), seeds=args.seeds, episodes=args.episodes, rss=args.rss,
                          train=args.train,
                          suite=_default_store(args.suite, results_root() / "suite" / "critical_v110"),
                          alks=_default_store(args.alks, results_root() / "suite" / "alks"))
    command = _command_line("benchmark")
    bar = None if args.quiet else tqdm(unit="ep", desc="benchmark", file=sys.stderr)
    progress = _progress(bar, lambda res: f"{res.policy} {res.scenario} {res.direction}")

    try:
        got = run_benchmark(cfg, args.out, workers=args.workers, command=command, on_result=progress,
                            say=lambda m: print(m, file=sys.stderr))
    finally:
        if bar is not None:
            bar.close()
    print(got["report"].read_text())
    for run in got["runs"]:
        print(f"V_d {run['speed_kmh']:g} km/h: {run['episodes_run']} episodes run now ({run['planned']} planned), "
              f"wall {run['wall_s']:.0f} s, {run['workers']} worker(s)", file=sys.stderr)
    print(f"report: {got['report']}", file=sys.stderr)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``report``: re-render an experiment's table and figures from its stored rows.
    ``args``: the parsed command line; returns the exit code."""
    if args.compact:
        compact_store(args.dir)
    manifest = Manifest.read(args.dir)
    if manifest is not None and sys.argv[1:2] == ["report"]:
        cmd = "python -m sil_sumo " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        if cmd not in manifest.renders:
            manifest.renders.append(cmd)
            manifest.write(args.dir)
    info = render_folder(args.dir, figures=not args.no_figures)
    print(Path(info["main"]).read_text())
    print(f"report: {info.get('report', info['main'])} ({info['rows']} rows, {len(info['figures'])} figures)",
          file=sys.stderr)
    print("\n".join(line for line in info["code"] if line), file=sys.stderr)
    for w in info["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    for n in info["notes"]:
        print(f"note: {n}", file=sys.stderr)
    return 0
