"""Factories for the policies in ``sil_sumo.policies.REGISTRY`` (imported lazily)."""
from __future__ import annotations

from typing import Any

from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.decision import Policy


def make_keep(scenario: Any, **_: Any) -> Policy:
    from sil_sumo.policies.reference import KeepPolicy
    return KeepPolicy(scenario.perception, scenario.longitudinal)


def make_idm(scenario: Any, **_: Any) -> Policy:
    from sil_sumo.policies.reference import IdmPolicy
    return IdmPolicy()


def make_sil(scenario: Any, **options: Any) -> Policy:
    try:
        from sil_sumo.policies.sil import SILPolicy  # noqa: PLC0415
    except ImportError as exc:
        raise SilSumoError(f"the SIL policy is not available in this build: {exc}") from None
    return SILPolicy.from_scenario(scenario, **options)


def _make_neural(kind: str, scenario: Any, **options: Any) -> Policy:
    # Options: checkpoint (path), data_dir, stochastic; trains first when no checkpoint exists.
    from sil_sumo.policies.neural import load_neural_policy  # noqa: PLC0415
    return load_neural_policy(kind, scenario, checkpoint=options.get("checkpoint"),
                              data_dir=options.get("data_dir"), stochastic=bool(options.get("stochastic", False)))


def make_dnnil(scenario: Any, **options: Any) -> Policy:
    return _make_neural("dnnil", scenario, **options)


def make_bcmdn(scenario: Any, **options: Any) -> Policy:
    return _make_neural("bcmdn", scenario, **options)


def make_gail(scenario: Any, **options: Any) -> Policy:
    return _make_neural("gail", scenario, **options)
