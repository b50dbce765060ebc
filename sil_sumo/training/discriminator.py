"""GAIL's discriminator (training only; the policies' networks are in ``sil_sumo.policies.networks``)."""
from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from sil_sumo.policies.networks import N_ACTIONS, mlp


class Discriminator(nn.Module):
    """GAIL's d_w(s, a): probability that (s, a) is the expert's; input = state + one-hot action."""

    def __init__(self, n_in: int, hidden: tuple[int, ...] = (128, 128)) -> None:
        super().__init__()
        self.net = mlp(n_in + N_ACTIONS, hidden, 1)

    def logits(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([s, F.one_hot(a, N_ACTIONS).float()], -1)).squeeze(-1)

    def reward(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """r_D = -log(1 - d_w(s, a)) = softplus(logit), computed stably."""
        return F.softplus(self.logits(s, a))


__all__ = ["Discriminator"]
