"""The policy registry: every name in ``core.names.POLICY_NAMES`` and the factory that builds it.

``make_policy(name, scenario, **options)`` only builds: it never trains and never converts. A
neural policy needs its checkpoint (``python -m sil_sumo train``; ``run`` and ``experiment``
train a missing one first, and say so).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from sil_sumo.core.decision import Policy
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES, POLICY_NAMES
from sil_sumo.core.scenario import Scenario
from sil_sumo.policies.authors import AuthorsPolicy
from sil_sumo.policies.cc import CCPolicy
from sil_sumo.policies.neural import checkpoint_of, load_neural_policy
from sil_sumo.policies.reference import IdmPolicy, KeepPolicy
from sil_sumo.policies.sil import DEFAULT_RULES, RuleBase, SILPolicy


def _keep(scenario: Scenario, **_: Any) -> Policy:
    return KeepPolicy(scenario.perception, scenario.longitudinal)


def _idm(scenario: Scenario, **_: Any) -> Policy:
    return IdmPolicy()


def _authors(scenario: Scenario, **_: Any) -> Policy:
    return AuthorsPolicy.from_scenario(scenario)


def _cc(scenario: Scenario, **_: Any) -> Policy:
    return CCPolicy(scenario.longitudinal)


def _sil(scenario: Scenario, **options: Any) -> Policy:
    return SILPolicy.from_scenario(scenario, **options)


def _neural(kind: str) -> Callable[..., Policy]:
    def make(scenario: Scenario, **options: Any) -> Policy:
        # Options: checkpoint (path), data_dir, stochastic.
        return load_neural_policy(kind, scenario, checkpoint=options.get("checkpoint"),
                                  data_dir=options.get("data_dir"),
                                  stochastic=bool(options.get("stochastic", False)))
    return make


#: name -> factory(scenario, **options) -> Policy, for every name in ``POLICY_NAMES``.
REGISTRY: dict[str, Callable[..., Policy]] = {
    "keep": _keep, "idm": _idm, "sil": _sil, "authors": _authors, **{kind: _neural(kind) for kind in NEURAL_POLICIES},
    "cc": _cc}


def policy_names() -> list[str]:
    return list(POLICY_NAMES)


def _known(name: str) -> None:
    if name not in REGISTRY:
        raise SilSumoError(f"unknown policy {name!r} (known: {', '.join(REGISTRY)})")


def make_policy(name: str, scenario: Scenario, **options: Any) -> Policy:
    """Build the policy ``name`` (a ``REGISTRY`` key) for ``scenario``; nothing else happens.

    ``options`` are policy-specific: ``rules`` (a rule file, SIL), ``checkpoint`` (a neural
    policy's weights; missing is an error naming ``python -m sil_sumo train``), ...
    """
    _known(name)
    return REGISTRY[name](scenario, **options)


@dataclass(frozen=True)
class PolicyCheck:
    """What a batch's parent needs to know about a policy's inputs, found without building the
    policy (its workers build it): the checkpoint a neural policy loads, and the optional heads
    a SIL rule file has no rule for (``RuleBase.missing``)."""

    checkpoint: Path | None = None
    missing_heads: tuple[str, ...] = ()


def check_policy(name: str, scenario: Scenario, **options: Any) -> PolicyCheck:
    """Check the inputs of policy ``name`` (the options ``make_policy`` takes) before a batch
    starts, so a bad one is one error here rather than a failed row per episode: the rule file
    parses (SIL; ``rules_bytes``: its content as the run read it), the checkpoint exists (neural)."""
    _known(name)
    if name == "sil":
        path = options.get("rules") or DEFAULT_RULES
        data = options.get("rules_bytes")
        rules = RuleBase.load(path) if data is None else RuleBase.from_bytes(data, path)
        return PolicyCheck(missing_heads=tuple(rules.missing))
    if name in NEURAL_POLICIES:
        return PolicyCheck(checkpoint=checkpoint_of(name, scenario, options.get("checkpoint"),
                                                    options.get("data_dir")))
    return PolicyCheck()


__all__ = ["REGISTRY", "PolicyCheck", "check_policy", "make_policy", "policy_names"]
