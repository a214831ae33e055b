"""Twin critics as one batched network: both Q-functions of TD3 in one ``baddbmm`` per layer.

TD3 (Fujimoto et al. 2018, seed 004 Algorithm 1) keeps two critics ``Q_theta1`` and ``Q_theta2`` of the same
shape. Written as two ``nn.Sequential`` they cost two Python passes and twice the kernel launches per
forward and backward. Here layer ``l`` of both critics is one weight tensor of shape ``(n_critics, in, out)``
and one ``torch.baddbmm``: the same arithmetic (each critic sees only its own weights, the networks stay
independent), half the round trips, and one tensor per layer for the optimiser and the soft update.

Shapes (``B`` batch, ``K = n_critics``, ``D = obs_dim + act_dim``):

| tensor              | shape           |
|---------------------|-----------------|
| ``obs``             | ``(B, obs_dim)`` or ``(K, B, obs_dim)`` |
| ``action``          | ``(B, act_dim)`` or ``(K, B, act_dim)`` |
| ``forward(...)``    | ``(K, B)``      |
| ``q1(...)``         | ``(B,)``        |
| ``weights[l]``      | ``(K, in_l, out_l)`` |
| ``biases[l]``       | ``(K, 1, out_l)``    |
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn


def batched_q(weights: Sequence[torch.Tensor], biases: Sequence[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """``N`` MLP critics side by side (ReLU hidden layers, width-1 output): ``weights[l]`` ``(N, in_l, out_l)``,
    ``biases[l]`` ``(N, 1, out_l)``, ``x`` ``(N, B, D)`` -> ``(N, B)``. ``N`` is ``n_critics`` here, and
    ``seeds x n_critics`` in a ``seeklib.agents.seed_stack.SeedStack``."""
    last = len(weights) - 1
    for w, b in zip(weights[:last], biases[:last]):
        x = torch.relu(torch.baddbmm(b, x, w))
    # The output layer has width 1: as a batched GEMM (N = 1) it costs ~4x more here than the same
    # products written as a multiply and a sum over the hidden units (measured, one AVX2 core).
    return (x * weights[last].transpose(1, 2)).sum(-1) + biases[last][:, :, 0]


class TwinCritic(nn.Module):
    """``K`` independent MLP critics ``q_k(s, a)`` evaluated together, ``(B, D) -> (K, B)``.

    Every layer is initialised like ``nn.Linear`` (uniform in ``+-1/sqrt(fan_in)`` for weights and biases),
    independently per critic, so ``TwinCritic`` is statistically the same as ``K`` ``seeklib.nets.mlp.Critic``.
    ``load_critics`` copies such separate critics in (used by the tests).

    Args:
        obs_dim: observation size (>= 1).
        act_dim: action size (>= 1).
        hidden: hidden layer widths, default ``(256, 256)`` as in the seed and the TD3 paper.
        n_critics: number of critics ``K`` (2 for TD3).
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (256, 256), n_critics: int = 2):
        super().__init__()
        if obs_dim < 1 or act_dim < 1:
            raise ValueError(f"obs_dim and act_dim must be >= 1, got {obs_dim} and {act_dim}")
        if n_critics < 1:
            raise ValueError(f"n_critics must be >= 1, got {n_critics}")
        self.obs_dim, self.act_dim, self.n_critics = int(obs_dim), int(act_dim), int(n_critics)
        self.hidden = tuple(int(h) for h in hidden)
        dims = [self.obs_dim + self.act_dim, *self.hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(dims[:-1], dims[1:]):
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(nn.Parameter(torch.empty(n_critics, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n_critics, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """All critics, ``(B, obs_dim), (B, act_dim) -> (K, B)``; inputs may also carry a leading ``K``."""
        x = torch.cat([obs, action], dim=-1)
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.n_critics, -1, -1)
        return batched_q(list(self.weights), list(self.biases), x)

    def q1(self, obs: torch.Tensor, action: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """The first critic only, ``(B,)`` -- the actor's objective ``Q_theta1(s, mu(s))``.

        ``detach_params=True`` uses the weights as constants: gradients still flow to ``action`` (and so
        to the actor) but no gradient for the critic's own weights is computed, which the actor step
        does not need (it saves one weight-gradient GEMM per layer).
        """
        x = torch.cat([obs, action], dim=-1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            w0, b0 = w[0], b[0, 0]
            if detach_params:
                w0, b0 = w0.detach(), b0.detach()
            if i < last:
                x = torch.relu(torch.addmm(b0, x, w0))
            else:
                x = (x * w0[:, 0]).sum(-1) + b0
        return x

    @torch.no_grad()
    def load_critics(self, critics: Sequence[nn.Module]) -> None:
        """Copy ``K`` ``seeklib.nets.mlp.Critic`` (``.net`` a Sequential of Linear/ReLU) into this module."""
        if len(critics) != self.n_critics:
            raise ValueError(f"expected {self.n_critics} critics, got {len(critics)}")
        for k, critic in enumerate(critics):
            linears = [m for m in critic.modules() if isinstance(m, nn.Linear)]
            if len(linears) != len(self.weights):
                raise ValueError(f"critic {k} has {len(linears)} linear layers, expected {len(self.weights)}")
            for layer, lin in enumerate(linears):
                self.weights[layer][k].copy_(lin.weight.t())
                self.biases[layer][k, 0].copy_(lin.bias)

    def extra_repr(self) -> str:
        return f"n_critics={self.n_critics}, in={self.obs_dim}+{self.act_dim}, hidden={self.hidden}"
