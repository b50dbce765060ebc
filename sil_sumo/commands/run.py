"""``run``: batches of headless episodes with the paper's metrics; ``bench``: step-time benchmark."""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from sil_sumo.cache import check_results_dir, data_dir_from, ensure_converted, read_meta
from sil_sumo.commands import help_of
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES, PAPER_R2L_SIGNS, PROTOCOLS, TRAFFIC_MODES
from sil_sumo.core.params import KMH
from sil_sumo.core.paths import results_root
from sil_sumo.core.provenance import compared
from sil_sumo.core.scenario import Scenario, load_scenario
from sil_sumo.core.schema import DIRECTIONS, ScenarioFiles, ScenarioMeta
from sil_sumo.core.spec import EpisodeSpec, spec_inputs
from sil_sumo.episode.episode import run_episode
from sil_sumo.episode.protocol import DESIRED_SPEED_INPUT, start_window_note
from sil_sumo.experiments.batch import execute, plan
from sil_sumo.experiments.bench import format_breakdown, run_bench
from sil_sumo.experiments.failures import CAUSE_EPISODE
from sil_sumo.experiments.inputs import canonical_scenario, row_inputs, run_inputs
from sil_sumo.experiments.store import ResultStore
from sil_sumo.experiments.tables import run_table
from sil_sumo.metrics import EpisodeResult
from sil_sumo.policies import policy_names
from sil_sumo.policies.neural import default_checkpoint
from sil_sumo.policies.registry import check_policy
from sil_sumo.policies.sil import DEFAULT_RULES, read_rules_file

DIRECTION_CHOICES = (*DIRECTIONS, "both")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help=help_of("run"),
                       description="Run headless episodes of one AV among recorded traffic (libsumo) and "
                                   "print SR_c, SR_d, T, V and N_LC per direction and seed. Rows are "
                                   "appended to OUT/episodes.jsonl as episodes finish; rerunning the same "
                                   "command resumes and skips finished episodes.")
    p.add_argument("--scenario", required=True, help="scenario name (scenarios/NAME.toml, or highd_NN) or a .toml path")
    p.add_argument("--policy", required=True, choices=policy_names(), help="driving policy of the AV")
    p.add_argument("--episodes", type=int, default=10, help="episodes per seed and direction (paper: 100)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds (paper: >= 5, e.g. 0 1 2 3 4)")
    p.add_argument("--direction", choices=DIRECTION_CHOICES, default="both",
                   help="driving direction; 'both' = the scenario's directions")
    p.add_argument("--mode", choices=TRAFFIC_MODES, default="replay", help="traffic mode")
    p.add_argument("--protocol", choices=PROTOCOLS, default="strict",
                   help="evaluation protocol: strict (ours: random start time, free-gap entry, every collision "
                        "counts) or paper (the authors' loop: frame 1, blind laps, no check in the first "
                        "200 px); see docs/protocols.md")
    p.add_argument("--paper-r2l-sign", choices=PAPER_R2L_SIGNS, default=PAPER_R2L_SIGNS[0],
                   help="paper protocol: R2L lateral sign, fixed (ours) or as-coded (the authors': R2L lane "
                        "changes diverge and leave the road); docs/protocols.md point 7")
    p.add_argument("--workers", type=int, default=1, help="worker processes (one simulation each)")
    p.add_argument("--desired-speed-kmh", type=float, default=None,
                   help="the AV's desired speed V_d (default the scenario's: the paper's 110; 130 is the "
                        "second standard setting); recorded in the rows' inputs when it differs")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", default=None, help="Ray cluster address for --backend ray")
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (default results/runs/SCENARIO_POLICY_MODE; "
                        "$SIL_SUMO_RESULTS replaces results/)")
    p.add_argument("--data-dir", default=None, help="real dataset folder (else $SIL_SUMO_DATA, else synthetic)")
    p.add_argument("--gui", action="store_true", help="watch in sumo-gui (through traci; runs in this process)")
    p.add_argument("--fcd", action="store_true", help="write SUMO FCD output per episode into OUT/")
    p.add_argument("--explain", action="store_true",
                   help="store each step's decision and explanation in OUT/explanations/")
    p.add_argument("--rules", default=None, help="SIL rule base file (default rules/sil_rules.pl)")
    p.add_argument("--rss", action="store_true",
                   help="judge every step with RSS (ad-rss): rss_* fields in the rows; costs several x per step "
                        "(python -m sil_sumo bench --rss; docs/rss.md)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--retry-failed", action="store_true",
                   help="rerun the episodes stored as failed (e.g. after repairing a corrupt cache)")
    p.add_argument("--accept-failed-replay", action="store_true",
                   help="run on a scenario whose replay check failed (recorded in the rows' inputs)")
    p.set_defaults(func=cmd_run)

    b = sub.add_parser("bench", help=help_of("bench"),
                       description="Measures, in one run, ms per simulation step of (a) bare replay with "
                                   "no AV and (b) the full loop (perception, policy, controls), "
                                   "episodes per minute per process, and µs per step of each stage "
                                   "(SUMO step, replay moves, neighbour gather, perception, decision, "
                                   "controls, collision check, recording), for each scenario and policy.")
    b.add_argument("--scenario", nargs="+", default=["highd_25", "ngsim_us101"])
    b.add_argument("--policy", nargs="+", default=["keep", "sil", "dnnil"], choices=policy_names(),
                   help="policies (a neural one only on scenarios with a checkpoint: it is never trained here)")
    b.add_argument("--episodes", type=int, default=4, help="episodes to time (each also as bare replay)")
    b.add_argument("--mode", choices=TRAFFIC_MODES, default="replay")
    b.add_argument("--data-dir", default=None)
    b.add_argument("--json", action="store_true", help="print the figures as JSON")
    b.add_argument("--rss", action="store_true",
                   help="also run each episode with the RSS judge on and report its cost per step (docs/rss.md)")
    b.set_defaults(func=cmd_bench)


def _prepare(args: argparse.Namespace) -> tuple[Scenario, ScenarioFiles]:
    scenario = load_scenario(args.scenario)
    data_dir = data_dir_from(args.data_dir)
    files = ensure_converted(scenario, data_dir)
    return scenario, files


#: Most episodes one ``run`` plans (its plan and its store live in memory: ~2 KB per episode).
MAX_EPISODES_PER_RUN = 1_000_000

#: Seeds accepted by ``--seeds``: SUMO's --seed is a signed 32-bit integer.
SEED_RANGE: tuple[int, int] = (0, 2**31 - 1)


def _check_scenario_use(args: argparse.Namespace, scenario: Scenario, files: ScenarioFiles,
                        meta: ScenarioMeta) -> None:
    """Refuse a scenario whose replay check failed (unless accepted) or whose start window lies
    beyond its recording; warn about one never checked."""
    fig = meta.replay_fidelity
    if fig is None:
        print(f"warning: {files.root} was converted without its replay check "
              f"(python -m sil_sumo check-replay {files.root} --write-meta)", file=sys.stderr)
    elif not fig.get("passed"):
        if not args.accept_failed_replay:
            raise SilSumoError(f"{files.root}: its replay check FAILED (max position error "
                               f"{fig.get('max_position_error_m', '?')} m, lane agreement "
                               f"{fig.get('lane_agreement', '?')}); fix the data and reconvert, or "
                               f"pass --accept-failed-replay to run on it anyway")
        print(f"warning: running on {files.root}, whose replay check FAILED (--accept-failed-replay)",
              file=sys.stderr)
    duration = meta.duration_s
    start = scenario.episode.start_time_min_s
    if start >= duration:
        raise SilSumoError(f"{scenario.source or scenario.name}: [episode] start_time_min_s: {start:g} s "
                           f"is beyond the recording ({duration:g} s)")


#: Accepted desired speeds, km/h.
DESIRED_SPEED_RANGE_KMH: tuple[float, float] = (30.0, 180.0)


def desired_speed_inputs(scenario: Scenario, kmh: float | None) -> dict[str, float]:
    """The row input of ``--desired-speed-kmh`` (``episode.protocol.DESIRED_SPEED_INPUT``): empty
    when not given or equal to the scenario's own V_d (so earlier stores still resume)."""
    if kmh is None:
        return {}
    lo, hi = DESIRED_SPEED_RANGE_KMH
    if not lo <= kmh <= hi:
        raise SilSumoError(f"--desired-speed-kmh: {kmh:g} is outside [{lo:g}, {hi:g}]")
    if abs(kmh * KMH - scenario.longitudinal.desired_speed_mps) < 1e-9:
        return {}
    return {DESIRED_SPEED_INPUT: float(kmh)}


def _run_batch(args: argparse.Namespace, specs: list[EpisodeSpec], store: ResultStore, label: str,
               desc: str) -> None:
    """Run the episodes of ``specs`` not yet in ``store`` (``execute``), saying how many and
    showing progress (``desc``: the bar's); ``--gui`` runs them in this process."""
    bars: list[Any] = []

    def planned(todo: list[EpisodeSpec], dropped: int) -> None:
        if args.retry_failed:
            print(f"--retry-failed: {dropped} failed episode(s) will run again", file=sys.stderr)
        print(f"{label}; {len(specs)} episodes ({len(specs) - len(todo)} already done) -> {store.path}",
              file=sys.stderr)
        if not args.quiet and not args.gui and todo:
            bars.append(tqdm(total=len(todo), unit="ep", desc=desc, file=sys.stderr))

    def progress(res: EpisodeResult) -> None:
        for bar in bars:
            bar.update(1)
            bar.set_postfix_str(f"last: {res.end_reason or res.status}")
        if res.status == "failed":
            print(f"episode {res.key()} failed: {res.error}", file=sys.stderr)

    try:
        execute(specs, store, workers=args.workers, backend=args.backend, on_result=progress,
                ray_address=args.ray_address, retry_failed=args.retry_failed, on_plan=planned,
                in_process=_run_in_gui if args.gui else None)
    finally:
        for bar in bars:
            bar.close()


def _policy_options(args: argparse.Namespace) -> tuple[dict[str, Any], bytes]:
    """The policy options the run's rows record (the rule file's path, a neural policy's data
    folder), and the SIL rule file's bytes, read once per run (b'' for another policy)."""
    options: dict[str, Any] = {}
    if args.rules:
        options["rules"] = os.path.abspath(args.rules)   # not resolved: /dev/stdin stays itself
    rules_bytes = b""
    if args.policy == "sil":
        rules_bytes = read_rules_file(options.get("rules") or DEFAULT_RULES)
    if args.data_dir and args.policy in NEURAL_POLICIES:
        options["data_dir"] = str(Path(args.data_dir).resolve())  # the checkpoint of that data
    return options, rules_bytes


def _run_in_gui(spec: EpisodeSpec) -> EpisodeResult:
    """One episode in this process, watched in sumo-gui (``--gui``)."""
    return run_episode(spec, gui=True)


def cmd_run(args: argparse.Namespace) -> int:
    """``run``: run episodes of one policy on a scenario into a result store and print the paper's metrics.
    ``args``: the parsed command line; returns the exit code."""
    if args.episodes < 1:
        raise SilSumoError("--episodes must be >= 1")
    if args.workers < 1:
        raise SilSumoError("--workers must be >= 1")
    total = args.episodes * len(args.seeds) * 2
    if total > MAX_EPISODES_PER_RUN:
        raise SilSumoError(f"--episodes {args.episodes} x {len(args.seeds)} seed(s) x 2 directions = {total} "
                           f"episodes: more than {MAX_EPISODES_PER_RUN} in one run; split it")
    bad = [s for s in args.seeds if not SEED_RANGE[0] <= s <= SEED_RANGE[1]]
    if bad:
        raise SilSumoError(f"--seeds: {bad[0]} is out of range (each must be in "
                           f"[{SEED_RANGE[0]}, {SEED_RANGE[1]}])")
    if args.out is not None:
        check_results_dir(args.out, data_dir_from(args.data_dir))
    scenario, files = _prepare(args)
    meta = read_meta(files)
    _check_scenario_use(args, scenario, files, meta)
    directions = list(scenario.episode.directions) if args.direction == "both" else [args.direction]
    suffix = "" if args.protocol == "strict" else f"_{args.protocol}"
    if args.protocol == "paper" and args.paper_r2l_sign != PAPER_R2L_SIGNS[0]:
        suffix += f"_r2l_{args.paper_r2l_sign}"
    if desired_speed_inputs(scenario, args.desired_speed_kmh):
        suffix += f"_v{args.desired_speed_kmh:g}"
    out = args.out or results_root() / "runs" / f"{scenario.name}_{args.policy}_{args.mode}{suffix}"
    options, rules_bytes = _policy_options(args)
    options_build: dict[str, Any] = {"rules_bytes": rules_bytes} if args.policy == "sil" else {}
    if args.policy in NEURAL_POLICIES:
        from sil_sumo.training.trainer import ensure_checkpoint  # lazy: torch, only for a neural policy

        ensure_checkpoint(args.policy, scenario, options.get("data_dir"), quiet=args.quiet)
    # Fail early (in this process) on bad policy inputs, e.g. a bad rule file; workers build it.
    checked = check_policy(args.policy, scenario, **options, **options_build)
    if checked.missing_heads:
        print(f"warning: {options.get('rules') or DEFAULT_RULES} has no rule for {', '.join(checked.missing_heads)} "
              f"(our safety heads h11-h18): they are never true, as in the paper's SIL", file=sys.stderr)
    inputs = run_inputs(scenario, meta, args.policy, options, checked.checkpoint)
    inputs.update(desired_speed_inputs(scenario, args.desired_speed_kmh))
    if rules_bytes:
        inputs["rules_sha256"] = hashlib.sha256(rules_bytes).hexdigest()   # of the bytes the run uses
    specs = plan(canonical_scenario(args.scenario, scenario), args.policy, directions, args.mode,
                 args.seeds, args.episodes,
                 policy_options=tuple(sorted(options.items())),
                 data_dir=str(Path(args.data_dir).resolve()) if args.data_dir else "",
                 record_dir=str(out.resolve()) if (args.fcd or args.explain) else "",
                 fcd=args.fcd, explain=args.explain, protocol=args.protocol,
                 inputs=tuple(sorted(inputs.items())), paper_r2l_sign=args.paper_r2l_sign, rss=args.rss,
                 rules_bytes=rules_bytes)
    note = start_window_note(scenario, meta.duration_s, args.protocol)
    if note:
        print(f"note: {note}", file=sys.stderr)
    store = ResultStore(out)
    synthetic = meta.synthetic
    label = "SYNTHETIC traffic (no real data configured)" if synthetic else f"real data: {files.root}"
    _run_batch(args, specs, store, f"{scenario.name}: {label}", f"{scenario.name} {args.policy} {args.mode}")
    # The table: this policy, mode and protocol, made from this command's inputs (rows of other
    # inputs can only be other episodes: ResultStore.check_inputs refuses a mix).
    want = {k: v for k, v in compared(spec_inputs(specs[0])).items() if k != "scenario_sha256"}
    rows = [r for r in store.all_rows()
            if (r["policy"], r["mode"], r.get("protocol", "strict")) == (args.policy, args.mode, args.protocol)
            and all(row_inputs(r).get(k) == v for k, v in want.items())]
    store.write_parquet()
    header = f"## {scenario.name} — policy {args.policy}, {args.mode} traffic, {args.protocol} protocol"
    if any(r.get("synthetic") for r in rows) or (not rows and synthetic):
        header += " — SYNTHETIC recording (stand-in for the real dataset)"
    print(header)
    print(run_table(rows))
    keys = {s.key() for s in specs}
    failed = [r for k, r in store.rows.items() if k in keys and r["status"] == "failed"]
    if failed:
        outside = [r for r in failed if (r.get("extra") or {}).get("cause", CAUSE_EPISODE) != CAUSE_EPISODE]
        print(f"\n{len(failed)} of {len(specs)} episode(s) failed ({len(outside)} for reasons outside "
              f"the policy: cache, I/O, lost worker); first: {failed[0]['error']}\n"
              f"fix the cause, then rerun with --retry-failed")
        return 1
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``bench``: ms per step of bare replay vs the full AV loop, and the SIL decision time (µs).
    ``args``: the parsed command line; returns the exit code."""
    figures = []
    for name in args.scenario:
        scenario = load_scenario(name)
        files = ensure_converted(scenario, data_dir_from(args.data_dir))
        for policy in args.policy:
            if policy in NEURAL_POLICIES and not default_checkpoint(policy, scenario, args.data_dir).is_file():
                print(f"bench: no {policy} checkpoint for {scenario.name}: left out (train it with "
                      f"python -m sil_sumo train --policy {policy} --scenario {scenario.name})", file=sys.stderr)
                continue
            figures.append(run_bench(scenario, files, policy, args.mode, args.episodes,
                                     data_dir=args.data_dir or "", rss=args.rss))
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print(f"{args.mode} traffic, {args.episodes} episodes per row; ms per step; stages in µs per step "
          f"(target: full loop / bare replay <= 1.3)")
    print(format_breakdown(figures))
    for f in figures:
        print(f"{f['scenario']} {f['policy']}: {f['episodes_per_minute_per_process']:.0f} episodes/min/process, "
              f"overhead {f['overhead_us_per_step']:.0f} µs/step, ends {f['end_reasons']}")
        if "ratio_rss_over_full" in f:
            print(f"  with RSS (--rss): {f['full_loop_rss_ms_per_step']:.3f} ms/step, "
                  f"{f['ratio_rss_over_full']:.2f} x the full loop")
    return 0
