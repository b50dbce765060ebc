"""Checkpoint files of the neural baselines (torch); where they live: ``policies.neural.checkpoint_path``.

A checkpoint is a torch file holding ``kind`` ('dnnil', 'bcmdn', 'gail'), the model's
``state_dict``, the constructor arguments, the training config, the dataset hash it was trained
on, the feature names and scale, and the held-out report. Written to a temporary file, then renamed.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from sil_sumo.core import safe_io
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
    bad = [name for name, t in model.state_dict().items()
           if torch.is_floating_point(t) and not bool(torch.isfinite(t).all())]
    if bad:
        raise SilSumoError(f"{path}: training produced non-finite weights ({', '.join(bad[:3])}"
                           f"{' ...' if len(bad) > 3 else ''}); nothing was saved")
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"format": FORMAT_VERSION, "kind": kind, "state_dict": model.state_dict(),
               "model_args": model_args, **meta}
    with safe_io.atomic_path(path) as tmp:
        torch.save(payload, tmp)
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
    if not isinstance(payload, dict):
        raise SilSumoError(f"{path}: not a sil_sumo checkpoint (holds a {type(payload).__name__}, not a dict)")
    for key, kind_of in (("kind", str), ("state_dict", dict), ("model_args", dict)):
        if key not in payload:
            raise SilSumoError(f"{path}: checkpoint lacks field {key!r}")
        if not isinstance(payload[key], kind_of):
            raise SilSumoError(f"{path}: field {key!r}: expected {kind_of.__name__}, got "
                               f"{type(payload[key]).__name__}")
    if payload["kind"] not in KINDS:
        raise SilSumoError(f"{path}: field 'kind': unknown model kind {payload['kind']!r} (known: {', '.join(KINDS)})")
    try:
        model = build(payload["kind"], payload["model_args"])
    except (TypeError, ValueError) as exc:
        raise SilSumoError(f"{path}: field 'model_args': does not build a {payload['kind']} model ({exc})") from None
    try:
        model.load_state_dict(payload["state_dict"])
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise SilSumoError(f"{path}: field 'state_dict': does not fit a {payload['kind']} model: {exc}") from None
    bad = [n for n, t in model.state_dict().items() if torch.is_floating_point(t) and not bool(torch.isfinite(t).all())]
    if bad:
        raise SilSumoError(f"{path}: field 'state_dict': non-finite weights in {', '.join(bad[:3])}")
    model.eval()
    return model, {k: v for k, v in payload.items() if k != "state_dict"}


__all__ = ["KINDS", "save_checkpoint", "load_checkpoint", "build"]
