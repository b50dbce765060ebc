"""``train``: fit a neural baseline (DNNIL, BC-MDN, GAIL+PPO) on a scenario's recorded L2R traffic."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from sil_sumo.commands import help_of
from sil_sumo.core import safe_io
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES
from sil_sumo.core.scenario import SEED_RANGE
from sil_sumo.training.trainer import fmt_accuracy, train_baseline


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help=help_of("train"),
                       description="Extract state-action pairs of every recorded L2R vehicle (cached as "
                                   "parquet under models/data/), train the baseline and write its checkpoint "
                                   "(state_dict + config + data hash) to models/SCENARIO/POLICY.pt, which "
                                   "'run --policy POLICY' loads. GAIL trains its PPO policy by rollouts in "
                                   "sil_sumo/HighwayReplay-v0 (libsumo).")
    p.add_argument("--policy", required=True, choices=NEURAL_POLICIES, help="baseline to train")
    p.add_argument("--scenario", required=True, help="scenario name (scenarios/NAME.toml, or highd_NN) or a .toml path")
    p.add_argument("--epochs", type=int, default=None, help="dnnil/bcmdn: epochs (default 40)")
    p.add_argument("--iterations", type=int, default=None, help="gail: PPO iterations (default 150)")
    p.add_argument("--steps-per-iteration", type=int, default=None, help="gail: env steps per iteration (default 2048)")
    p.add_argument("--seed", type=int, default=0, help="seed of weights, batch order, split and rollouts")
    p.add_argument("--horizon", type=float, default=None,
                   help="label horizon H, s: action = lane at t+H vs lane at t (default 1.0)")
    p.add_argument("--class-weight-power", type=float, default=None,
                   help="class weights (N/(C n_c))^p against rare lane changes (default 0.5; 0 = none)")
    p.add_argument("--out", type=Path, default=None, help="checkpoint path (default models/SCENARIO/POLICY.pt)")
    p.add_argument("--data-dir", default=None, help="real dataset folder (else $SIL_SUMO_DATA, else synthetic)")
    p.add_argument("--json", action="store_true", help="print the summary (class balance, held-out report) as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_train)


#: Largest --horizon, s (the look-ahead that labels a lane change; the default is a few seconds).
MAX_HORIZON_S = 60.0
#: Largest --class-weight-power (1 = inverse class frequency; beyond 4 one class owns the loss).
MAX_CLASS_WEIGHT_POWER = 4.0


def cmd_train(args: argparse.Namespace) -> int:
    """``train``: train a neural imitation baseline (dnnil, bcmdn, gail) from the recordings.
    ``args``: the parsed command line; returns the exit code."""
    for name in ("epochs", "iterations", "steps_per_iteration"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise SilSumoError(f"--{name.replace('_', '-')} must be >= 1")
    if args.horizon is not None and not (math.isfinite(args.horizon) and 0 < args.horizon <= MAX_HORIZON_S):
        raise SilSumoError(f"--horizon must be a number in (0, {MAX_HORIZON_S:g}] s, got {args.horizon}")
    if args.class_weight_power is not None and not (math.isfinite(args.class_weight_power)
                                                    and 0 <= args.class_weight_power <= MAX_CLASS_WEIGHT_POWER):
        raise SilSumoError(f"--class-weight-power must be a number in [0, {MAX_CLASS_WEIGHT_POWER:g}], "
                           f"got {args.class_weight_power}")
    if not SEED_RANGE[0] <= args.seed <= SEED_RANGE[1]:
        raise SilSumoError(f"--seed must be in [{SEED_RANGE[0]}, {SEED_RANGE[1]}], got {args.seed}")
    if args.out is not None:
        safe_io.check_target(args.out)
    path, summary = train_baseline(args.policy, args.scenario, args.data_dir, seed=args.seed,
                                   epochs=args.epochs, iterations=args.iterations,
                                   steps_per_iteration=args.steps_per_iteration, out=args.out,
                                   horizon_s=args.horizon, class_weight_power=args.class_weight_power,
                                   quiet=args.quiet)
    if args.json:
        print(json.dumps({k: v for k, v in summary.items() if k != "history"} | {"checkpoint": str(path)},
                         indent=2, default=float))
    else:
        rep = summary["report"]
        print(f"{args.policy} checkpoint: {path}")
        print(f"pairs: {summary['n_pairs']}  class balance: {summary['class_balance']}")
        print(f"train time: {summary['train_s']:.1f} s  held-out accuracy: {fmt_accuracy(rep)}  "
              f"macro F1: {rep.get('macro_f1', 0):.3f}")
        for a in ("LK", "LLC", "RLC"):
            if a in rep:
                r = rep[a]
                print(f"  {a:>3}: precision {r['precision']:.3f} recall {r['recall']:.3f} "
                      f"F1 {r['f1']:.3f} (n={r['support']})")
    return 0
