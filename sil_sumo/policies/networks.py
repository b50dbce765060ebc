"""The neural policies' networks (torch, CPU): DNNIL classifier, BC-MDN and GAIL's actor-critic.

All map the DNNIL state (``sil_sumo.core.perception.FEATURE_NAMES``, 17 values) to the three lane
actions in ``LANE_ACTIONS`` order (LK, LLC, RLC); ``act`` gives the action code of one state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

N_ACTIONS = 3


def mlp(n_in: int, hidden: tuple[int, ...], n_out: int) -> nn.Sequential:
    """Fully connected ReLU layers ``n_in -> hidden... -> n_out`` (no output activation)."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


class DNNIL(nn.Module):
    """Paper §5.1: MLP 128-128-3 with softmax output (logits here; softmax in ``probs``)."""

    def __init__(self, n_in: int, hidden: tuple[int, ...] = (128, 128)) -> None:
        super().__init__()
        self.net = mlp(n_in, hidden, N_ACTIONS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def probs(self, x: torch.Tensor) -> torch.Tensor:
        return F.softmax(self.net(x), dim=-1)

    @torch.no_grad()
    def act(self, state: np.ndarray, stochastic: bool = False,
            generator: torch.Generator | None = None) -> tuple[int, np.ndarray]:
        p = self.probs(torch.as_tensor(state, dtype=torch.float32).reshape(1, -1))[0]
        a = int(torch.multinomial(p, 1, generator=generator)) if stochastic else int(torch.argmax(p))
        return a, p.numpy()


@dataclass(frozen=True)
class MDNOutput:
    """Mixture weights (B, K), means and standard deviations (B, K, D) in standardised action units."""

    pi: torch.Tensor
    mu: torch.Tensor
    sigma: torch.Tensor


class BCMDN(nn.Module):
    """Appendix algorithm BCMDN: encoder h_phi (128-128) + MDN head g_psi over the one-hot action.

    pi = softmax(z_pi / tau), sigma = softplus(z_sigma) + eps; the action (D = 3, the paper's
    binary list LK/LLC/RLC) is standardised with the training set's mean/std (buffers)."""

    def __init__(self, n_in: int, hidden: tuple[int, ...] = (128, 128), n_components: int = 5,
                 temperature: float = 1.0, sigma_eps: float = 0.05) -> None:
        super().__init__()
        self.k, self.d = n_components, N_ACTIONS
        self.encoder = mlp(n_in, hidden[:-1], hidden[-1])
        self.head = nn.Linear(hidden[-1], n_components * (1 + 2 * self.d))
        self.temperature, self.sigma_eps = temperature, sigma_eps
        self.register_buffer("a_mean", torch.zeros(self.d))
        self.register_buffer("a_std", torch.ones(self.d))

    def forward(self, x: torch.Tensor) -> MDNOutput:
        z = self.head(F.relu(self.encoder(x)))
        k, d = self.k, self.d
        pi = F.softmax(z[:, :k] / self.temperature, dim=-1)
        mu = z[:, k:k + k * d].reshape(-1, k, d)
        sigma = F.softplus(z[:, k + k * d:].reshape(-1, k, d)) + self.sigma_eps
        return MDNOutput(pi, mu, sigma)

    def nll(self, x: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Per-sample negative log-likelihood of the (standardised) one-hot actions."""
        out = self(x)
        a = (F.one_hot(actions, self.d).float() - self.a_mean) / self.a_std
        z = (a[:, None, :] - out.mu) / out.sigma
        log_n = -0.5 * (z * z).sum(-1) - out.sigma.log().sum(-1) - 0.5 * self.d * math.log(2 * math.pi)
        return -torch.logsumexp(torch.log(out.pi + 1e-12) + log_n, dim=-1)

    def mean_action(self, x: torch.Tensor) -> torch.Tensor:
        """Deterministic inference a* = sum_k pi_k mu_k, back in one-hot units (B, 3)."""
        out = self(x)
        return (out.pi[..., None] * out.mu).sum(1) * self.a_std + self.a_mean

    @torch.no_grad()
    def act(self, state: np.ndarray, stochastic: bool = False,
            generator: torch.Generator | None = None) -> tuple[int, np.ndarray]:
        """Action code: argmax of a* (deterministic), or of a ~ N(mu_k, sigma_k^2), k ~ Cat(pi)."""
        x = torch.as_tensor(state, dtype=torch.float32).reshape(1, -1)
        if not stochastic:
            a = self.mean_action(x)[0]
            return int(torch.argmax(a)), a.numpy()
        out = self(x)
        k = int(torch.multinomial(out.pi[0], 1, generator=generator))
        noise = torch.randn(self.d, generator=generator)
        a = (out.mu[0, k] + out.sigma[0, k] * noise) * self.a_std + self.a_mean
        return int(torch.argmax(a)), a.numpy()


class ActorCritic(nn.Module):
    """GAIL's PPO policy: a categorical actor (128-128-3, as DNNIL) and a value head (128-128-1)."""

    def __init__(self, n_in: int, hidden: tuple[int, ...] = (128, 128)) -> None:
        super().__init__()
        self.actor = mlp(n_in, hidden, N_ACTIONS)
        self.critic = mlp(n_in, hidden, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.actor(x), self.critic(x).squeeze(-1)

    @torch.no_grad()
    def act(self, state: np.ndarray, stochastic: bool = False,
            generator: torch.Generator | None = None) -> tuple[int, np.ndarray]:
        p = F.softmax(self.actor(torch.as_tensor(state, dtype=torch.float32).reshape(1, -1)), -1)[0]
        a = int(torch.multinomial(p, 1, generator=generator)) if stochastic else int(torch.argmax(p))
        return a, p.numpy()


__all__ = ["DNNIL", "BCMDN", "ActorCritic", "MDNOutput", "mlp", "N_ACTIONS"]
