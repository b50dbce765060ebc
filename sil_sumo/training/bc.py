"""Behaviour cloning from the extracted pairs: DNNIL (softmax MLP) and BC-MDN (mixture density).

Rare lane changes (≈1 % of pairs) are handled with per-class loss weights
w_c = (N / (C · n_c))^p, rescaled to mean 1 over the samples; p = ``class_weight_power``
(1 = fully balanced, 0.5 = the default, a compromise between recall of LLC/RLC and the
false lane changes a 25 Hz policy would make; 0 = unweighted). Vehicles (not frames) are split
into train / held-out sets, so no vehicle's frames are in both. Same seed -> same weights.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Callable

import numpy as np
import torch
from torch.nn import functional as F

from sil_sumo.core.decision import LANE_ACTIONS
from sil_sumo.policies.networks import BCMDN, DNNIL, N_ACTIONS


@dataclass(frozen=True)
class BCParams:
    """Training hyper-parameters (paper §5.1: Adam, lr 1e-4, batch 256, 128-128 hidden)."""

    epochs: int = 40
    batch_size: int = 256
    lr: float = 1e-4
    hidden: tuple[int, ...] = (128, 128)
    seed: int = 0
    #: p in the class weights (N / (C n_c))^p; see the module docstring.
    class_weight_power: float = 0.5
    #: Fraction of the vehicles held out for evaluation.
    val_fraction: float = 0.2
    #: BC-MDN only: K mixture components, softmax temperature tau, sigma floor eps, entropy bonus eta.
    n_components: int = 5
    temperature: float = 1.0
    sigma_eps: float = 0.05
    entropy_weight: float = 0.0
    #: L2 weight decay beta (Adam's weight_decay).
    weight_decay: float = 0.0


def seed_everything(seed: int) -> torch.Generator:
    """Seed torch (weights) and return a generator for batch order; single thread for repeatability."""
    torch.manual_seed(seed)
    torch.set_num_threads(1)
    g = torch.Generator()
    g.manual_seed(seed)
    return g


def split_by_vehicle(vehicle_ids: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (train, held-out): a seeded random ``val_fraction`` of the vehicles is held out."""
    uniq = np.unique(np.asarray(vehicle_ids, dtype=str))
    rng = np.random.default_rng([seed, 11])
    held = set(rng.choice(uniq, size=int(round(len(uniq) * val_fraction)), replace=False).tolist())
    mask = np.fromiter((v in held for v in np.asarray(vehicle_ids, dtype=str)), bool, len(vehicle_ids))
    return np.flatnonzero(~mask), np.flatnonzero(mask)


def class_weights(actions: np.ndarray, power: float) -> np.ndarray:
    """w_c = (N / (C n_c))^power, rescaled so the mean weight over the samples is 1 (empty class: 0)."""
    counts = np.bincount(actions, minlength=N_ACTIONS).astype(float)
    w = np.where(counts > 0, (len(actions) / (N_ACTIONS * np.maximum(counts, 1))) ** power, 0.0)
    return w / max(float((w[actions]).mean()), 1e-12)


def classification_report(y_true: np.ndarray, y_pred: np.ndarray) -> dict[str, Any]:
    """Accuracy, per-class precision/recall/F1/support (LANE_ACTIONS names) and macro F1."""
    out: dict[str, Any] = {"accuracy": float((y_true == y_pred).mean()) if len(y_true) else None}
    f1s = []
    for c, name in enumerate(LANE_ACTIONS):
        tp = int(((y_pred == c) & (y_true == c)).sum())
        fp = int(((y_pred == c) & (y_true != c)).sum())
        fn = int(((y_pred != c) & (y_true == c)).sum())
        p = tp / (tp + fp) if tp + fp else 0.0
        r = tp / (tp + fn) if tp + fn else 0.0
        f1 = 2 * p * r / (p + r) if p + r else 0.0
        f1s.append(f1)
        out[name] = {"precision": p, "recall": r, "f1": f1, "support": int((y_true == c).sum())}
    out["macro_f1"] = float(np.mean(f1s))
    return out


def _loss(model: torch.nn.Module, kind: str, x: torch.Tensor, y: torch.Tensor, w: torch.Tensor,
          cfg: BCParams) -> torch.Tensor:
    if kind == "dnnil":
        return (F.cross_entropy(model(x), y, reduction="none") * w).mean()
    nll = model.nll(x, y)
    loss = (nll * w).mean()
    if cfg.entropy_weight:
        pi = model(x).pi
        loss = loss + cfg.entropy_weight * (pi * torch.log(pi + 1e-12)).sum(-1).mean()
    return loss


def predict(model: torch.nn.Module, kind: str, states: np.ndarray, batch: int = 8192) -> np.ndarray:
    """Deterministic action codes for many states (DNNIL argmax p; BC-MDN argmax a*)."""
    out = []
    model.eval()
    with torch.no_grad():
        for i in range(0, len(states), batch):
            x = torch.as_tensor(states[i:i + batch], dtype=torch.float32)
            z = model(x) if kind == "dnnil" else model.mean_action(x)
            out.append(torch.argmax(z, -1).numpy())
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def build_model(kind: str, n_in: int, cfg: BCParams) -> torch.nn.Module:
    if kind == "dnnil":
        return DNNIL(n_in, tuple(cfg.hidden))
    if kind == "bcmdn":
        return BCMDN(n_in, tuple(cfg.hidden), cfg.n_components, cfg.temperature, cfg.sigma_eps)
    raise ValueError(f"unknown behaviour-cloning model {kind!r} (dnnil or bcmdn)")


@dataclass
class TrainResult:
    model: torch.nn.Module
    history: list[dict[str, float]]
    report: dict[str, Any]
    class_weights: list[float]
    n_train: int
    n_val: int


def fit(model: torch.nn.Module, kind: str, x_tr: torch.Tensor, y_tr: torch.Tensor, w_tr: torch.Tensor,
        cfg: BCParams, gen: torch.Generator,
        on_epoch: Callable[[int, dict[str, float]], None] | None = None,
        max_steps: int | None = None) -> list[dict[str, float]]:
    """Adam on the per-sample weighted loss (``kind`` 'dnnil': cross-entropy of logits; 'bcmdn': NLL)."""
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    history: list[dict[str, float]] = []
    steps = 0
    for epoch in range(cfg.epochs):
        model.train()
        perm = torch.randperm(len(x_tr), generator=gen)
        total, n = 0.0, 0
        for i in range(0, len(perm), cfg.batch_size):
            b = perm[i:i + cfg.batch_size]
            loss = _loss(model, kind, x_tr[b], y_tr[b], w_tr[b], cfg)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
            n += len(b)
            steps += 1
            if max_steps is not None and steps >= max_steps:
                break
        row = {"epoch": epoch + 1, "train_loss": total / max(n, 1)}
        history.append(row)
        if on_epoch is not None:
            on_epoch(epoch + 1, row)
        if max_steps is not None and steps >= max_steps:
            break
    return history


def train_bc(kind: str, states: np.ndarray, actions: np.ndarray, vehicle_ids: np.ndarray,
             cfg: BCParams = BCParams(), on_epoch: Callable[[int, dict[str, float]], None] | None = None,
             max_steps: int | None = None) -> TrainResult:
    """Train DNNIL or BC-MDN on (states, actions); held-out report on the held-out vehicles.

    ``max_steps`` stops after that many mini-batch updates (tests)."""
    gen = seed_everything(cfg.seed)
    tr, va = split_by_vehicle(vehicle_ids, cfg.val_fraction, cfg.seed)
    model = build_model(kind, states.shape[1], cfg)
    x_tr = torch.as_tensor(states[tr], dtype=torch.float32)
    y_tr = torch.as_tensor(actions[tr], dtype=torch.int64)
    weights = class_weights(actions[tr], cfg.class_weight_power)
    w_tr = torch.as_tensor(weights, dtype=torch.float32)[y_tr]
    if kind == "bcmdn":
        onehot = F.one_hot(y_tr, N_ACTIONS).float()
        model.a_mean.copy_(onehot.mean(0))
        model.a_std.copy_(onehot.std(0).clamp_min(1e-3))
    history = fit(model, kind, x_tr, y_tr, w_tr, cfg, gen, on_epoch, max_steps)
    report = classification_report(actions[va], predict(model, kind, states[va])) if len(va) else {}
    return TrainResult(model, history, report, weights.tolist(), len(tr), len(va))


def mean_loss(model: torch.nn.Module, kind: str, states: np.ndarray, actions: np.ndarray,
              cfg: BCParams) -> float:
    """The weighted training loss over a whole set (for tests and reports)."""
    w = torch.as_tensor(class_weights(actions, cfg.class_weight_power), dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.int64)
    with torch.no_grad():
        return float(_loss(model, kind, torch.as_tensor(states, dtype=torch.float32), y, w[y], cfg))


def config_dict(cfg: Any) -> dict[str, Any]:
    d = asdict(cfg)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


__all__ = ["BCParams", "TrainResult", "train_bc", "fit", "predict", "build_model", "classification_report",
           "class_weights", "split_by_vehicle", "seed_everything", "mean_loss", "config_dict"]
