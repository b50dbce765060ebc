"""Benchmark: the neural baselines — extraction, training time, held-out accuracy, evaluation rows.

1. Extracts the L2R state-action pairs of the scenario's recording from scratch (timed; pairs,
   pairs/s, class balance).
2. Trains DNNIL, BC-MDN (targets < 5 min each) and GAIL+PPO (target < 30 min) with
   ``python -m sil_sumo train`` in child processes, writing checkpoints to ``--models``
   (default the repository's models/, which ``run`` then loads), and prints their held-out
   accuracy and per-class precision / recall / F1.
3. Evaluates each with ``python -m sil_sumo run --policy P --episodes N --seeds ...`` on L2R and
   R2L and prints SR_c, SR_d, T, V, N_LC per direction next to the paper's figures.

    python benchmarks/bench_training.py [--scenario highd_25] [--episodes 10] [--seeds 0 1]
        [--gail-iterations 150] [--epochs 40] [--policies dnnil bcmdn gail] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = {"dnnil": 300.0, "bcmdn": 300.0, "gail": 1800.0}


def _cli(args: list[str], models: Path) -> tuple[subprocess.CompletedProcess, float]:
    env = os.environ.copy()
    env["SIL_SUMO_MODELS"] = str(models)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "sil_sumo", *args], capture_output=True, text=True,
                       env=env, cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(f"failed: python -m sil_sumo {' '.join(args)}\n{r.stderr[-3000:]}")
    return r, time.perf_counter() - t


def bench_extraction(scenario: str) -> dict:
    """Extract the pairs from scratch into a temporary folder (what ``train`` caches)."""
    from sil_sumo.cache import ensure_converted  # noqa: PLC0415
    from sil_sumo.core.scenario import load_scenario  # noqa: PLC0415
    from sil_sumo.core.schema import ScenarioMeta  # noqa: PLC0415
    from sil_sumo.training.dataset import ExtractionParams, load_or_extract  # noqa: PLC0415

    sc = load_scenario(scenario)
    files = ensure_converted(sc, None, quiet=True)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        ds = load_or_extract(files, sc.perception, ExtractionParams(), out_dir=Path(tmp))
        dt = time.perf_counter() - t
    duration = ScenarioMeta.read(files).synthetic_generator.get("duration_s")
    return {"scenario_folder": files.name, "pairs": len(ds.table), "extract_s": dt,
            "pairs_per_s": len(ds.table) / dt, "class_balance": ds.class_balance(),
            "recording_s": duration}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="highd_25")
    ap.add_argument("--policies", nargs="+", default=["dnnil", "bcmdn", "gail"])
    ap.add_argument("--episodes", type=int, default=10, help="evaluation episodes per seed and direction")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--epochs", type=int, default=None, help="dnnil/bcmdn epochs (default: train's)")
    ap.add_argument("--gail-iterations", type=int, default=None, help="GAIL iterations (default: train's)")
    ap.add_argument("--models", type=Path, default=ROOT / "models")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "runs" / "bench_training")
    ap.add_argument("--skip-eval", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from sil_sumo.experiments.paper_results import PAPER_RESULTS  # noqa: PLC0415
    from sil_sumo.metrics import aggregate  # noqa: PLC0415

    figures: dict = {"extraction": bench_extraction(args.scenario), "baselines": {}}
    ex = figures["extraction"]
    print(f"extraction: {ex['pairs']} L2R pairs from {ex['scenario_folder']} "
          f"({ex['recording_s']} s recording) in {ex['extract_s']:.1f} s = {ex['pairs_per_s']:.0f} pairs/s; "
          f"class balance {ex['class_balance']}", flush=True)
    for pol in args.policies:
        targs = ["train", "--policy", pol, "--scenario", args.scenario, "--json", "--quiet"]
        if pol == "gail" and args.gail_iterations:
            targs += ["--iterations", str(args.gail_iterations)]
        if pol != "gail" and args.epochs:
            targs += ["--epochs", str(args.epochs)]
        r, wall = _cli(targs, args.models)
        s = json.loads(r.stdout)
        rep = s["report"]
        fig = {"train_s": s["train_s"], "wall_s": wall, "target_s": TARGET_S[pol],
               "ratio_to_target": s["train_s"] / TARGET_S[pol], "config": s.get("config"),
               "accuracy": rep["accuracy"], "macro_f1": rep["macro_f1"],
               **{f"{a}_{m}": rep[a][m] for a in ("LK", "LLC", "RLC") for m in ("precision", "recall", "f1")},
               "checkpoint": s["checkpoint"]}
        figures["baselines"][pol] = fig
        print(f"{pol}: trained in {s['train_s']:.1f} s (target < {TARGET_S[pol]:.0f} s, ratio "
              f"{fig['ratio_to_target']:.2f}); held-out accuracy {rep['accuracy']:.4f}, macro F1 "
              f"{rep['macro_f1']:.3f}; " + ", ".join(
                  f"{a} P/R/F1 {rep[a]['precision']:.3f}/{rep[a]['recall']:.3f}/{rep[a]['f1']:.3f}"
                  for a in ("LK", "LLC", "RLC")), flush=True)
        if args.skip_eval:
            continue
        out = args.out / pol
        shutil.rmtree(out, ignore_errors=True)   # run resumes finished episodes: start clean
        rargs = ["run", "--scenario", args.scenario, "--policy", pol, "--episodes", str(args.episodes),
                 "--seeds", *map(str, args.seeds), "--direction", "both", "--out", str(out), "--quiet"]
        _, wall = _cli(rargs, args.models)
        rows = [json.loads(l) for l in (out / "episodes.jsonl").read_text().splitlines() if l.strip()]
        rows = [r for r in rows if r["policy"] == pol and r["seed"] in args.seeds
                and r["episode"] < args.episodes]
        fig["eval_wall_s"] = wall
        for a in aggregate(rows):
            d = a["direction"]
            fig[d] = {k: a[k] for k in ("SR_c", "SR_d", "T_s", "V_kmh", "N_LC", "collisions", "at_fault",
                                        "episodes", "seeds")}
            paper = PAPER_RESULTS.get((d, pol), {})
            print(f"  {d.upper()}: SR_c {a['SR_c']:.1f} % (paper {paper.get('SR_c', '-')}), SR_d {a['SR_d']:.1f} % "
                  f"(paper {paper.get('SR_d', '-')}), T {a['T_s']:.2f} s (paper {paper.get('T_s', '-')}), "
                  f"V {a['V_kmh']:.2f} km/h (paper {paper.get('V_kmh', '-')}), N_LC {a['N_LC']:.1f} "
                  f"(paper {paper.get('N_LC', '-')}) per {a['episodes'] // max(a['seeds'], 1)} episodes; "
                  f"collisions {a['collisions']:.1f} (at fault {a['at_fault']:.1f}) per seed", flush=True)
    if args.json:
        print(json.dumps(figures, indent=2, default=float))


if __name__ == "__main__":
    main()
