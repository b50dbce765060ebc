"""The baselines' trained networks evaluated in plain numpy: no torch on the simulation's hot path.

Torch pays ~0.2-0.9 ms of dispatch per forward pass on one state (three small linear layers);
the same float32 arithmetic in numpy costs a few µs. The weights are copied out of the torch
modules once at load time (``sil_sumo.policies.networks.*.to_numpy``); deterministic inference
(argmax) gives the same actions as torch, which ``tests/policies/test_neural.py`` checks on a held-out
batch. Stochastic inference keeps torch's seeded generator (see ``NeuralPolicy``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NumpyMLP:
    """ReLU MLP: ``weights[i]`` is (n_out, n_in) as in torch's ``nn.Linear``; no output activation."""

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Outputs (..., n_out) of inputs (..., n_in), float32."""
        h = np.asarray(x, dtype=np.float32)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = h @ w.T
            h += b
            if i < last:
                np.maximum(h, 0.0, out=h)
        return h

    def one(self, x: np.ndarray) -> np.ndarray:
        """Outputs (n_out,) of one state (n_in,): the hot path, a few µs."""
        h = x
        for w, b in self._hidden:
            h = w @ h
            h += b
            np.maximum(h, 0.0, out=h)
        w, b = self._out
        h = w @ h
        h += b
        return h

    def __post_init__(self) -> None:
        # Layer pairs precomputed once: the hot path builds no tuples.
        object.__setattr__(self, "_hidden", tuple(zip(self.weights[:-1], self.biases[:-1])))
        object.__setattr__(self, "_out", (self.weights[-1], self.biases[-1]))


def softmax(z: np.ndarray) -> np.ndarray:
    """Softmax over the last axis, shifted by the max for stability (float32)."""
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


@dataclass(frozen=True)
class NumpyClassifier:
    """DNNIL and GAIL's actor: action = argmax of the logits; output = softmax probabilities."""

    net: NumpyMLP

    def act(self, state: np.ndarray) -> tuple[int, np.ndarray]:
        z = self.net.one(np.asarray(state, dtype=np.float32).ravel())
        e = np.exp(z - z.max())
        p = e / e.sum()
        return int(p.argmax()), p


@dataclass(frozen=True)
class NumpyMDN:
    """BC-MDN's deterministic inference a* = sum_k pi_k mu_k (de-standardised); action = argmax a*."""

    encoder: NumpyMLP
    head_weight: np.ndarray
    head_bias: np.ndarray
    n_components: int
    n_actions: int
    temperature: float
    a_mean: np.ndarray
    a_std: np.ndarray

    def mean_action(self, x: np.ndarray) -> np.ndarray:
        """a* for a batch of states (B, n_in) -> (B, n_actions)."""
        h = np.maximum(self.encoder(x), 0.0)
        z = h @ self.head_weight.T + self.head_bias
        k, d = self.n_components, self.n_actions
        pi = softmax(z[:, :k] / np.float32(self.temperature))
        mu = z[:, k:k + k * d].reshape(-1, k, d)
        return (pi[..., None] * mu).sum(1) * self.a_std + self.a_mean

    def act(self, state: np.ndarray) -> tuple[int, np.ndarray]:
        h = self.encoder.one(np.asarray(state, dtype=np.float32).ravel())
        np.maximum(h, 0.0, out=h)
        z = self.head_weight @ h
        z += self.head_bias
        k, d = self.n_components, self.n_actions
        zp = z[:k] / np.float32(self.temperature)
        e = np.exp(zp - zp.max())
        pi = e / e.sum()
        a = (pi @ z[k:k + k * d].reshape(k, d)) * self.a_std + self.a_mean
        return int(a.argmax()), a


def _mlp_from_sequential(seq: object) -> NumpyMLP:
    """Copy the Linear layers of a torch ``nn.Sequential`` of Linear/ReLU (``policies.networks.mlp``)."""
    linears = [m for m in seq if hasattr(m, "weight")]  # type: ignore[attr-defined]
    return NumpyMLP(tuple(_array(m.weight) for m in linears), tuple(_array(m.bias) for m in linears))


def _array(t: object) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy().astype(np.float32))  # type: ignore[attr-defined]


def export(model: object) -> "NumpyClassifier | NumpyMDN":
    """The numpy twin of a trained ``DNNIL``, ``ActorCritic`` (its actor) or ``BCMDN`` module."""
    if hasattr(model, "encoder") and hasattr(model, "head"):  # BCMDN
        m = model
        return NumpyMDN(_mlp_from_sequential(m.encoder), _array(m.head.weight), _array(m.head.bias),  # type: ignore[attr-defined]
                        int(m.k), int(m.d), float(m.temperature), _array(m.a_mean), _array(m.a_std))  # type: ignore[attr-defined]
    seq = getattr(model, "actor", None) or getattr(model, "net", None)
    if seq is None:
        raise TypeError(f"no numpy export for {type(model).__name__}")
    return NumpyClassifier(_mlp_from_sequential(seq))


__all__ = ["NumpyMLP", "NumpyClassifier", "NumpyMDN", "softmax", "export"]
