"""Benchmark: episodes per hour per process, per policy, and the projected wall time of the paper's
full experiment on one process (4 policies x 2 directions x 500 episodes + SIL on NGSIM x 500, one
traffic mode; target < 1 h).

Measures a sample of real episodes in this process (libsumo, one simulation; the scenario's World
is built once, as in a worker), or reads the measured per-episode wall times of an existing
experiment store (``--from results/paper``). Prints measured figures and the projection.
Episodes are timed in CPU time of this process by default (``--clock cpu``; libsumo runs in the
process), which on a shared machine is what one process with a core of its own takes; ``--clock
wall`` times them by the wall clock. The first episode of each scenario (SUMO start, imports)
is run once untimed, as a worker pays it once for hundreds of episodes.

    python benchmarks/bench_experiment.py --episodes 4
    python benchmarks/bench_experiment.py --from results/paper
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TARGET_S = 3600.0          #: the issue's target for the full experiment, one process
FULL_EPISODES = 500        #: per (direction, policy) cell in the full experiment (100 x 5 seeds)


def measure(policies: list[str], highd: str, ngsim: str, episodes: int, mode: str,
            clock: str = "cpu") -> dict[str, dict]:
    """Per cell (scenario, policy): mean s per episode (``clock``: 'cpu' or 'wall') over
    ``episodes`` per direction."""
    from sil_sumo.cache import ensure_converted
    from sil_sumo.core.scenario import load_scenario
    from sil_sumo.core.spec import EpisodeSpec
    from sil_sumo.experiments.failures import run_spec

    cells: dict[str, dict] = {}
    for scen, pols in ((highd, policies), (ngsim, ["sil"] if ngsim and "sil" in policies else [])):
        if not pols:
            continue
        sc = load_scenario(scen)
        ensure_converted(sc, None, quiet=True)
        run_spec(EpisodeSpec(scen, sc.episode.directions[0], mode, pols[0], 999, 999))   # warm-up
        timer = time.process_time if clock == "cpu" else time.perf_counter
        for policy in pols:
            walls, steps, failed = [], 0, 0
            for d in sc.episode.directions:
                for e in range(episodes):
                    spec = EpisodeSpec(scen, d, mode, policy, 1000 + e, e)
                    t0 = timer()
                    res = run_spec(spec)
                    walls.append(timer() - t0)
                    steps += res.steps
                    failed += res.status != "ok"
            cells[f"{scen}:{policy}"] = {"scenario": scen, "policy": policy, "episodes": len(walls),
                                         "failed": failed, "s_per_episode": statistics.fmean(walls),
                                         "ms_per_step": 1000 * sum(walls) / max(steps, 1),
                                         "directions": len(sc.episode.directions)}
    return cells


def from_store(out: Path, mode: str) -> dict[str, dict]:
    """The same figures from the rows' measured wall_s (simulation time per episode in its worker)."""
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines() if line.strip()]
    cells: dict[str, dict] = {}
    for r in rows:
        if r["mode"] != mode or r["status"] != "ok":
            continue
        c = cells.setdefault(f"{Path(r['scenario']).stem}:{r['policy']}",
                             {"scenario": Path(r["scenario"]).stem, "policy": r["policy"], "walls": [], "steps": 0,
                              "dirs": set()})
        c["walls"].append(r["wall_s"])
        c["steps"] += r["steps"]
        c["dirs"].add(r["direction"])
    return {k: {"scenario": c["scenario"], "policy": c["policy"], "episodes": len(c["walls"]), "failed": 0,
                "s_per_episode": statistics.fmean(c["walls"]),
                "ms_per_step": 1000 * sum(c["walls"]) / max(c["steps"], 1), "directions": len(c["dirs"])}
            for k, c in cells.items()}


def project(cells: dict[str, dict], paper_policies: list[str]) -> dict:
    """Projected one-process wall time of the full experiment from per-episode times."""
    total = 0.0
    parts = {}
    for c in cells.values():
        if c["policy"] not in paper_policies:
            continue
        s = c["s_per_episode"] * FULL_EPISODES * c["directions"]
        parts[f"{c['scenario']}:{c['policy']}"] = s
        total += s
    missing = [p for p in paper_policies if not any(c["policy"] == p for c in cells.values())]
    return {"projected_s": total, "parts_s": parts, "missing_policies": missing, "target_s": TARGET_S,
            "target_met": total < TARGET_S and not missing}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policies", nargs="+", default=["sil", "dnnil", "bcmdn", "gail"])
    ap.add_argument("--highd", default="highd_25")
    ap.add_argument("--ngsim", default="ngsim_us101")
    ap.add_argument("--episodes", type=int, default=4, help="sample episodes per policy and direction")
    ap.add_argument("--mode", default="replay")
    ap.add_argument("--from", dest="store", type=Path, default=None, help="use an experiment store's wall_s instead")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu", help="time episodes in CPU or wall time")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    load = os.getloadavg()
    cells = from_store(args.store, args.mode) if args.store else measure(args.policies, args.highd, args.ngsim,
                                                                         args.episodes, args.mode, args.clock)
    proj = project(cells, [p for p in args.policies])
    if args.json:
        print(json.dumps({"cells": cells, "projection": proj, "loadavg": load}, indent=2))
        return 0
    print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (shared machine; 2 cores ~ 1)")
    print(f"source: {'stored rows of ' + str(args.store) if args.store else 'measured now, this process'}"
          f"{'' if args.store else f' ({args.clock} time)'}")
    print(f"{'cell':>24} {'episodes':>8} {'s/episode':>10} {'episodes/h':>11} {'ms/step':>8}")
    for k, c in sorted(cells.items()):
        print(f"{k:>24} {c['episodes']:>8} {c['s_per_episode']:>10.2f} {3600 / c['s_per_episode']:>11.0f} "
              f"{c['ms_per_step']:>8.2f}")
    print(f"full experiment ({len(args.policies)} policies x 2 directions x {FULL_EPISODES} + NGSIM SIL x "
          f"{FULL_EPISODES}, {args.mode}), one process: projected {proj['projected_s'] / 60:.1f} min")
    for k, s in sorted(proj["parts_s"].items(), key=lambda kv: -kv[1]):
        print(f"  {k:>24}: {s / 60:7.1f} min")
    if proj["missing_policies"]:
        print(f"  not measured: {', '.join(proj['missing_policies'])}")
    print(f"target < {TARGET_S / 60:.0f} min: {'MET' if proj['target_met'] else 'NOT MET'} "
          f"(ratio {proj['projected_s'] / TARGET_S:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
