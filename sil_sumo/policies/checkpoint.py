"""Checkpoint files of the neural baselines (torch); where they live: ``policies.neural.checkpoint_path``.

A checkpoint is a torch file holding ``kind`` ('dnnil', 'bcmdn', 'gail'), the model's
``state_dict``, the constructor arguments, the training config, the dataset hash it was trained
on, the feature names and scale, and the held-out report. Written to a temporary file, then renamed.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES
from sil_sumo.policies.networks import BCMDN, DNNIL, ActorCritic

#: Checkpoint kinds: the neural policies.
KINDS: tuple[str, ...] = NEURAL_POLICIES
FORMAT_VERSION = 1


def save_checkpoint(path: Path, kind: str, model: torch.nn.Module, model_args: dict[str, Any],
                    **meta: Any) -> Path:
    """Write the checkpoint atomically; ``meta`` holds config, data_hash, report, ..."""
    if kind not in KINDS:
        raise ValueError(f"unknown model kind {kind!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT_VERSION, "kind": kind, "state_dict": model.state_dict(),
               "model_args": model_args, **meta}
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def build(kind: str, model_args: dict[str, Any]) -> torch.nn.Module:
    """An untrained model of ``kind`` from its stored constructor arguments."""
    args = dict(model_args)
    if "hidden" in args:
        args["hidden"] = tuple(args["hidden"])
    if kind == "dnnil":
        return DNNIL(**args)
    if kind == "bcmdn":
        return BCMDN(**args)
    if kind == "gail":
        return ActorCritic(**args)
    raise ValueError(f"unknown model kind {kind!r}")


def load_checkpoint(path: Path) -> tuple[torch.nn.Module, dict[str, Any]]:
    """(model in eval mode, the checkpoint's other fields); a clear error on a bad file."""
    path = Path(path)
    if not path.is_file():
        raise SilSumoError(f"{path}: no such checkpoint")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a user error here
        raise SilSumoError(f"{path}: not a sil_sumo checkpoint ({type(exc).__name__}: {exc})") from None
    for key in ("kind", "state_dict", "model_args"):
        if key not in payload:
            raise SilSumoError(f"{path}: checkpoint lacks field {key!r}")
    model = build(payload["kind"], payload["model_args"])
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise SilSumoError(f"{path}: state_dict does not fit a {payload['kind']} model: {exc}") from None
    model.eval()
    return model, {k: v for k, v in payload.items() if k != "state_dict"}


__all__ = ["KINDS", "save_checkpoint", "load_checkpoint", "build"]
