"""The neural baselines as driving policies: DNNIL, BC-MDN and GAIL (paper §5.1).

Each step the network reads ``Perception.features()`` (the DNNIL state, same code as its
training data) and picks the lane action; the longitudinal phase and a_x come from the paper's
rules (``paper_phase`` / ``phase_decision``), as in the paper. Inference is deterministic by
default (DNNIL/GAIL: argmax; BC-MDN: argmax of a* = sum_k pi_k mu_k) and runs on the weights
copied into numpy at load time (``numpy_nets``: µs per step instead of torch's ~0.9 ms dispatch);
``stochastic=True`` samples with torch (BC-MDN: k ~ Cat(pi), a ~ N(mu_k, sigma_k^2)), seeded by
``reset(seed)``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sil_sumo.cache import data_dir_from, scenario_dir
from sil_sumo.core.decision import LANE_ACTIONS, Decision, EgoState, Policy
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES
from sil_sumo.core.params import LongitudinalParams, PerceptionParams
from sil_sumo.core.paths import models_root
from sil_sumo.core.perception import FEATURE_NAMES, FeatureScale, Perception
from sil_sumo.core.scenario import Scenario
from sil_sumo.policies.numpy_nets import export
from sil_sumo.policies.reference import paper_phase, phase_decision


class NeuralPolicy(Policy):
    """A lane-decision network + the paper's rule-based velocity control."""

    def __init__(self, kind: str, model: Any, perception_params: PerceptionParams,
                 longitudinal: LongitudinalParams, scale: FeatureScale = FeatureScale(),
                 stochastic: bool = False, checkpoint: str = "") -> None:
        import torch  # lazy: torch (~1.8 s to import): only neural policies and training use it

        # One state per step: torch's intra-op threads only spin against the simulation here
        # (measured: ~1 ms per linear layer with the default threads on 2 loaded cores, ~10 us
        # with one).
        torch.set_num_threads(1)
        self.name = kind
        self.model = model
        self.pp, self.lon, self.scale = perception_params, longitudinal, scale
        self.stochastic = stochastic
        self.checkpoint = checkpoint
        self._gen = torch.Generator()
        self._gen.manual_seed(0)
        #: Deterministic inference in numpy (same actions as torch; see numpy_nets).
        self._numpy = None if stochastic else export(model)

    def reset(self, seed: int) -> None:
        self._gen.manual_seed(int(seed))

    def action(self, features: np.ndarray) -> tuple[int, np.ndarray]:
        """Action code (LANE_ACTIONS index) and the network's output for one state."""
        if self._numpy is not None:
            return self._numpy.act(features)
        return self.model.act(features, self.stochastic, self._gen)

    def decide(self, perception: Perception, ego: EgoState) -> Decision:
        a, out = self.action(perception.features(self.scale))
        return phase_decision(LANE_ACTIONS[a], paper_phase(perception, self.pp), perception, ego,
                              self.lon, info={"output": [round(float(v), 4) for v in out]})


def checkpoint_path(scenario_folder: str, kind: str) -> Path:
    """Default checkpoint of ``kind`` for a converted scenario folder name (e.g. 'highd_25-synthetic')."""
    if kind not in NEURAL_POLICIES:
        raise SilSumoError(f"unknown neural policy {kind!r} (known: {', '.join(NEURAL_POLICIES)})")
    return models_root() / scenario_folder / f"{kind}.pt"


def default_checkpoint(kind: str, scenario: Scenario, data_dir: str | None = None) -> Path:
    """Where ``kind``'s checkpoint for ``scenario`` lives: models/<converted folder>/<kind>.pt."""
    return checkpoint_path(scenario_dir(scenario, data_dir_from(data_dir)).name, kind)


def checkpoint_of(kind: str, scenario: Scenario, checkpoint: str | None = None,
                  data_dir: str | None = None) -> Path:
    """The checkpoint file ``kind``'s policy for ``scenario`` loads: ``checkpoint``, else
    ``default_checkpoint`` (which must exist: else a ``SilSumoError`` naming ``train``)."""
    path = Path(checkpoint) if checkpoint else default_checkpoint(kind, scenario, data_dir)
    if not checkpoint and not path.is_file():
        raise SilSumoError(f"no {kind} checkpoint at {path}: run "
                           f"python -m sil_sumo train --policy {kind} --scenario {scenario.name}")
    return path


def load_neural_policy(kind: str, scenario: Scenario, checkpoint: str | None = None, data_dir: str | None = None,
                       stochastic: bool = False) -> NeuralPolicy:
    """The ``kind`` policy for ``scenario`` from its checkpoint (default ``default_checkpoint``).

    Never trains: without a checkpoint it says which command makes one (``train``; ``run`` and
    ``experiment`` train a missing one first, and say so)."""
    path = checkpoint_of(kind, scenario, checkpoint, data_dir)
    from sil_sumo.policies.checkpoint import load_checkpoint  # lazy: torch, only when a checkpoint is read

    model, meta = load_checkpoint(path)
    if meta["kind"] != kind:
        raise SilSumoError(f"{path}: a {meta['kind']} checkpoint, not {kind}")
    if tuple(meta.get("feature_names", FEATURE_NAMES)) != FEATURE_NAMES:
        raise SilSumoError(f"{path}: trained on other features than {len(FEATURE_NAMES)} FEATURE_NAMES")
    scale = FeatureScale(**meta["feature_scale"]) if "feature_scale" in meta else FeatureScale()
    return NeuralPolicy(kind, model, scenario.perception, scenario.longitudinal, scale,
                        stochastic=bool(stochastic), checkpoint=str(path))


__all__ = ["NeuralPolicy", "checkpoint_of", "checkpoint_path", "default_checkpoint", "load_neural_policy"]
