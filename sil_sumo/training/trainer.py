"""Train a baseline for a scenario end to end: extract pairs, train, evaluate, write the checkpoint.

``train_baseline('dnnil', 'highd_25')`` is what ``python -m sil_sumo train`` calls, and
``ensure_checkpoint`` what ``run`` and ``experiment`` call for a neural policy without a
checkpoint (visibly: they say that they train first). Trained on L2R vehicles only, as in the paper.
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from sil_sumo.cache import data_dir_from, ensure_converted
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.perception import FEATURE_NAMES, FeatureScale
from sil_sumo.core.scenario import Scenario, load_scenario
from sil_sumo.envs.highway import HighwayReplayEnv
from sil_sumo.policies.checkpoint import KINDS, save_checkpoint
from sil_sumo.policies.neural import checkpoint_path, default_checkpoint
from sil_sumo.training.bc import BCParams, classification_report, config_dict, split_by_vehicle, train_bc
from sil_sumo.training.dataset import ExtractionParams, load_or_extract
from sil_sumo.training.gail import GAILParams, train_gail

#: The paper trains every baseline on left-to-right traffic only.
TRAIN_DIRECTIONS = ("l2r",)


def _say(quiet: bool, msg: str) -> None:
    if not quiet:
        print(msg, file=sys.stderr)


def _bar(quiet: bool, total: int, desc: str, unit: str) -> Any:
    if quiet:
        return None

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr)


def train_baseline(kind: str, scenario: str, data_dir: str | None = None, *, seed: int = 0,
                   epochs: int | None = None, iterations: int | None = None,
                   steps_per_iteration: int | None = None, out: Path | None = None,
                   horizon_s: float | None = None, class_weight_power: float | None = None,
                   quiet: bool = False) -> tuple[Path, dict[str, Any]]:
    """Train ``kind`` ('dnnil', 'bcmdn', 'gail') on ``scenario``; (checkpoint path, summary)."""
    if kind not in KINDS:
        raise SilSumoError(f"unknown baseline {kind!r} (known: {', '.join(KINDS)})")
    sc = load_scenario(scenario)
    files = ensure_converted(sc, data_dir_from(data_dir), quiet=quiet)
    params = ExtractionParams(directions=TRAIN_DIRECTIONS)
    if horizon_s is not None:
        params = replace(params, horizon_s=float(horizon_s))
    scale = FeatureScale()
    t0 = time.perf_counter()
    ds = load_or_extract(files, sc.perception, params, scale, quiet=quiet)
    t_extract = time.perf_counter() - t0
    balance = ds.class_balance()
    n = sum(balance.values())
    _say(quiet, f"{len(ds.table)} state-action pairs (L2R) from {files.tracks} "
                f"[sha256 {ds.source_sha256[:12]}] -> {ds.path}; class balance "
                + ", ".join(f"{a} {c} ({100 * c / max(n, 1):.2f} %)" for a, c in balance.items()))
    states = ds.states
    actions = ds.actions
    vehicles = ds.table["vehicle_id"].to_numpy(dtype=object)
    t1 = time.perf_counter()
    if kind in ("dnnil", "bcmdn"):
        cfg = BCParams(seed=seed)
        if epochs is not None:
            cfg = replace(cfg, epochs=int(epochs))
        if class_weight_power is not None:
            cfg = replace(cfg, class_weight_power=float(class_weight_power))
        bar = _bar(quiet, cfg.epochs, f"train {kind}", "epoch")

        def on_epoch(epoch: int, row: dict[str, float]) -> None:
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"loss {row['train_loss']:.4f}")

        try:
            res = train_bc(kind, states, actions, vehicles, cfg, on_epoch=on_epoch)
        finally:
            if bar is not None:
                bar.close()
        model, report, history = res.model, res.report, res.history
        model_args: dict[str, Any] = {"n_in": states.shape[1], "hidden": list(cfg.hidden)}
        if kind == "bcmdn":
            model_args.update(n_components=cfg.n_components, temperature=cfg.temperature,
                              sigma_eps=cfg.sigma_eps)
        config = config_dict(cfg)
        extra: dict[str, Any] = {"class_weights": res.class_weights}
    else:
        gcfg = GAILParams(seed=seed)
        if iterations is not None:
            gcfg = replace(gcfg, iterations=int(iterations))
        if steps_per_iteration is not None:
            gcfg = replace(gcfg, steps_per_iteration=int(steps_per_iteration))
        if class_weight_power is not None:
            gcfg = replace(gcfg, class_weight_power=float(class_weight_power))
        tr, va = split_by_vehicle(vehicles, BCParams().val_fraction, seed)
        env = HighwayReplayEnv(scenario=scenario, mode=gcfg.mode, direction=gcfg.direction,
                               seed=seed, data_dir=str(Path(data_dir).resolve()) if data_dir else "")
        bar = _bar(quiet, gcfg.iterations, "train gail", "iter")

        def on_iteration(it: int, row: dict[str, float]) -> None:
            if bar is not None:
                bar.update(1)
                bar.set_postfix_str(f"D(exp) {row['d_expert']:.2f} D(pol) {row['d_policy']:.2f} "
                                    f"eps {row['episodes']} coll {row['collisions']} lc {row['lc_rate']:.3f}")

        try:
            gres = train_gail(env, states[tr], actions[tr], gcfg, on_iteration=on_iteration)
        finally:
            env.close()
            if bar is not None:
                bar.close()
        model, history = gres.policy, gres.history
        import torch  # lazy: torch (~1.8 s to import): only neural policies and training use it

        with torch.no_grad():
            logits = model.actor(torch.as_tensor(states[va]))
        report = classification_report(actions[va], np.asarray(torch.argmax(logits, -1).numpy()))
        model_args = {"n_in": states.shape[1], "hidden": list(gcfg.hidden)}
        config = config_dict(gcfg)
        extra = {"discriminator_state_dict": gres.discriminator.state_dict()}
    t_train = time.perf_counter() - t1
    path = Path(out) if out is not None else checkpoint_path(files.name, kind)
    summary = {"kind": kind, "scenario": sc.name, "scenario_folder": files.name,
               "data_hash": ds.data_hash, "source_sha256": ds.source_sha256, "dataset": str(ds.path),
               "n_pairs": int(len(ds.table)), "class_balance": balance,
               "extraction": config_dict(params), "train_directions": list(TRAIN_DIRECTIONS),
               "feature_names": list(FEATURE_NAMES), "feature_scale": config_dict(scale),
               "report": report, "history": history, "extract_s": t_extract, "train_s": t_train}
    summary["config"] = config
    save_checkpoint(path, kind, model, model_args, **{k: v for k, v in summary.items() if k != "kind"},
                    **extra)
    _say(quiet, f"{kind}: trained in {t_train:.1f} s; held-out accuracy {fmt_accuracy(report)}, "
                "F1 " + ", ".join(f"{a} {report[a]['f1']:.3f}" for a in ("LK", "LLC", "RLC") if a in report)
                + f" -> {path}")
    return path, summary




def fmt_accuracy(report: dict[str, Any]) -> str:
    """The held-out accuracy as printed ('n/a' when it was not measured: no held-out pairs)."""
    acc = report.get("accuracy")
    return "n/a (no held-out pairs)" if acc is None else f"{acc:.4f}"


def ensure_checkpoint(kind: str, scenario: Scenario, data_dir: str | None = None, quiet: bool = False) -> Path:
    """``kind``'s default checkpoint for ``scenario``; trained first, saying so, when missing."""
    path = default_checkpoint(kind, scenario, data_dir)
    if not path.is_file():
        print(f"no {kind} checkpoint for scenario {scenario.name} at {path}: training one first "
              f"(same as: python -m sil_sumo train --policy {kind} --scenario {scenario.name}; "
              f"{'~10-15 min of libsumo rollouts' if kind == 'gail' else '~1-2 min'} on one core)",
              file=sys.stderr)
        source = str(scenario.source) if scenario.source is not None else scenario.name
        train_baseline(kind, source, data_dir, out=path, quiet=quiet)
    return path


__all__ = ["ensure_checkpoint", "train_baseline", "TRAIN_DIRECTIONS"]
