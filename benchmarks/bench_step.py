"""Step-time benchmark of the co-simulation core and the SIL decision.

Prints, measured side by side in one process, the same table as ``python -m sil_sumo bench``:
ms (CPU) per step of bare replay vs the full loop for 'keep', 'sil' and a neural policy on highd_25
and ngsim_us101, the ratio (target <= 1.3) and µs per step of each stage (SUMO step, replay
moves, neighbour gather, perception, decision, controls, collision check, recording); then the
SIL decision time per step (rule evaluation + aggregation + controllers; target <= 20 us) and
the neural decision time (features + numpy network + phase; target <= 100 us).

    python benchmarks/bench_step.py [--scenario highd_25 ngsim_us101] [--policy keep sil dnnil] [--episodes 4]
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def random_scenes(scenario, n: int = 200):
    """``n`` perceptions of random scenes (0-11 vehicles within 90 m, seeded) and one ego state."""
    from sil_sumo.core.decision import EgoState
    from sil_sumo.core.perception import Ego, Neighbours, perceive

    rng = np.random.default_rng(0)
    percs = []
    for _ in range(n):
        k = int(rng.integers(0, 12))
        nb = Neighbours(rng.uniform(-90, 90, k), np.zeros(k), rng.integers(-1, 2, k), rng.uniform(15, 40, k),
                        np.full(k, 4.5), np.full(k, 1.9))
        percs.append(perceive(Ego(30.0, 4.5, 1.9, True, True), nb, scenario.perception))
    return percs, EgoState(30.0, 1, 3, False, 1, 1, 0.0, 0.0)


def decision_us(scenario, n: int = 20000) -> float:
    """Mean time of SILPolicy.decide + both controllers on perceptions of random scenes, us."""
    from sil_sumo.policies import make_policy
    from sil_sumo.sim.controllers import LateralController, LongitudinalController

    pol = make_policy("sil", scenario)
    lon, lat = LongitudinalController(scenario.longitudinal), LateralController(scenario.lateral)
    percs, ego = random_scenes(scenario)
    t = time.perf_counter()
    for i in range(n):
        d = pol.decide(percs[i % 200], ego)
        lon.step(d.accel_mps2, 30.0, 0.04)
        lat.step(0.1, 0.04)
    return 1e6 * (time.perf_counter() - t) / n


def neural_decision_us(scenario, kind: str = "dnnil", n: int = 5000) -> float:
    """Mean time of a neural policy's decide (features + numpy network + rule phase), us."""
    from sil_sumo.policies import make_policy

    pol = make_policy(kind, scenario)
    percs, ego = random_scenes(scenario)
    t = time.perf_counter()
    for i in range(n):
        pol.decide(percs[i % 200], ego)
    return 1e6 * (time.perf_counter() - t) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", default=["highd_25", "ngsim_us101"])
    ap.add_argument("--policy", nargs="+", default=["keep", "sil", "dnnil"])
    ap.add_argument("--episodes", type=int, default=4)
    args = ap.parse_args()
    from sil_sumo.cache import ensure_converted
    from sil_sumo.core.names import NEURAL_POLICIES
    from sil_sumo.core.scenario import load_scenario
    from sil_sumo.experiments.bench import format_breakdown, run_bench
    from sil_sumo.policies.neural import default_checkpoint

    figures = []
    for name in args.scenario:
        scenario = load_scenario(name)
        files = ensure_converted(scenario, None)
        for policy in args.policy:
            if policy in NEURAL_POLICIES and not default_checkpoint(policy, scenario).is_file():
                print(f"no {policy} checkpoint for {scenario.name}: left out (never trained here)")
                continue
            figures.append(run_bench(scenario, files, policy, "replay", args.episodes))
    print(format_breakdown(figures))
    for f in figures:
        print(f"{f['scenario']} {f['policy']}: ratio {f['ratio_full_over_bare']:.2f} (target <= 1.3), "
              f"overhead {f['overhead_us_per_step']:.0f} us/step, {f['episodes_per_minute_per_process']:.0f} "
              f"episodes/min/process")
    highd = load_scenario(args.scenario[0])
    print(f"  sil decision (rules + aggregation + controllers): {decision_us(highd):.1f} us/step (target <= 20)")
    neural = [p for p in args.policy if p in ("dnnil", "bcmdn", "gail")]
    for kind in neural:
        print(f"  {kind} decision (features + numpy network + phase): {neural_decision_us(highd, kind):.1f} "
              f"us/step (target <= 100)")


if __name__ == "__main__":
    main()
