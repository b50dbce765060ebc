"""Driving policies behind one ``Policy`` interface (``sil_sumo.core.decision``), made by name
with ``make_policy`` (``sil_sumo.policies.registry``)."""
from __future__ import annotations

from sil_sumo.core.decision import Decision, EgoState, Policy
from sil_sumo.policies.registry import REGISTRY, make_policy, policy_names

__all__ = ["Decision", "EgoState", "Policy", "make_policy", "policy_names", "REGISTRY"]
