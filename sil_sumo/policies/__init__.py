"""Driving policies behind one ``Policy`` interface, made by name with ``make_policy``."""
from __future__ import annotations

import importlib
from typing import Any, Callable

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.decision import Decision, EgoState, Policy

#: name -> "module:factory"; a factory takes (scenario, **options) and returns a Policy.
REGISTRY: dict[str, str] = {
    "keep": "sil_sumo.policies.registry:make_keep",
    "idm": "sil_sumo.policies.registry:make_idm",
    "sil": "sil_sumo.policies.registry:make_sil",
    "dnnil": "sil_sumo.policies.registry:make_dnnil",
    "bcmdn": "sil_sumo.policies.registry:make_bcmdn",
    "gail": "sil_sumo.policies.registry:make_gail",
}


def policy_names() -> list[str]:
    return list(REGISTRY)


def make_policy(name: str, scenario: Any, **options: Any) -> Policy:
    """Build the policy ``name`` for ``scenario`` (options are policy-specific, e.g. rules=...)."""
    if name not in REGISTRY:
        raise SilSumoError(f"unknown policy {name!r} (known: {', '.join(REGISTRY)})")
    module, factory = REGISTRY[name].split(":")
    fn: Callable[..., Policy] = getattr(importlib.import_module(module), factory)
    return fn(scenario, **options)


__all__ = ["Decision", "EgoState", "Policy", "make_policy", "policy_names", "REGISTRY"]
