"""The networks of ``K`` seeds as one: every layer one batched product over the seeds (TD3's ``SeedGroup``).

Inputs and outputs carry a seed axis ``K`` before the batch axis: ``obs (K, B, obs_dim)``, actor output
``(K, B, act_dim)``, critic output ``(n_critics, K, B)`` (the critic axis first, as ``clipped_double_q_target``
takes its minimum over axis 0). ``stack_nets`` gives, for one seed, its own network behind that interface
(``SeedAxis``: the same arithmetic as the network alone), and for several, their parameters stacked layer by
layer at each call (``StackedActor``, ``StackedCritic``: MLP actors and ``TwinCritic`` s only); gradients flow
back through the stack into each seed's own parameters.
"""

from __future__ import annotations

import torch
from torch import nn

from seeklib.nets.twin import batched_q


def _seed0(x):
    return {k: v[0] for k, v in x.items()} if isinstance(x, dict) else x[0]


class SeedAxis:
    """One seed's actor or critic behind the stacked interface (``K = 1``), computing exactly what it computes.

    It holds the owner and the attribute name, not the module, so it follows a network the owner replaces.
    """

    def __init__(self, owner, name: str):
        self.owner, self.name = owner, name

    def __call__(self, obs, action: torch.Tensor | None = None) -> torch.Tensor:
        module = getattr(self.owner, self.name)
        if action is None:  # actor: (1, B, obs) -> (1, B, act)
            return module(_seed0(obs))[None]
        return module(_seed0(obs), action[0]).unsqueeze(-2)  # critic: (n_critics, B) -> (n_critics, 1, B)

    def q1(self, obs, action: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        return getattr(self.owner, self.name).q1(_seed0(obs), action[0], detach_params=detach_params)[None]


class _StackedNet:
    """One network of every seed: its parameters stacked layer by layer, ``(K, *shape)``, at each call. Gradients
    flow back through the stack into each seed's own parameters (and so into its flat gradient and optimiser)."""

    def __init__(self, modules: list[nn.Module]):
        self.layers = list(zip(*(list(m.parameters()) for m in modules)))  # per layer: that layer of every seed

    def stacked(self, detach: bool = False) -> list[torch.Tensor]:
        return [torch.stack([p.detach() for p in ps] if detach else ps) for ps in self.layers]


class StackedActor(_StackedNet):
    """``mu_k(s)`` of every seed: ``(K, B, obs_dim) -> (K, B, act_dim)`` (a ``seeklib.nets.mlp.Actor`` per row)."""

    def __init__(self, modules: list[nn.Module]):
        super().__init__(modules)
        self.scale, self.bias = modules[0].action_scale, modules[0].action_bias  # the same action box for all

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        params = self.stacked()
        x, last = obs, len(params) // 2 - 1
        for i, (w, b) in enumerate(zip(params[0::2], params[1::2])):  # nn.Linear: weight (out, in), bias (out,)
            x = torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))
            x = torch.tanh(x) if i == last else torch.relu(x)
        return x * self.scale + self.bias


class StackedCritic(_StackedNet):
    """``Q_{k,i}(s, a)`` of every seed ``k`` and critic ``i``: ``(K, B, ·) -> (n_critics, K, B)`` (a ``TwinCritic``
    per row; the critic axis first, as ``clipped_double_q_target`` takes its minimum over axis 0)."""

    def __call__(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        params = self.stacked()
        n = len(params) // 2
        weights, biases = params[:n], params[n:]  # (K, n_critics, in, out), (K, n_critics, 1, out)
        k, nc = weights[0].shape[:2]
        x = torch.cat([obs, action], dim=-1)
        x = x.unsqueeze(1).expand(k, nc, *x.shape[1:]).reshape(k * nc, *x.shape[1:])
        q = batched_q([w.flatten(0, 1) for w in weights], [b.flatten(0, 1) for b in biases], x)  # (K n_critics, B)
        return q.view(k, nc, -1).transpose(0, 1)

    def q1(self, obs: torch.Tensor, action: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """The first critic of every seed, ``(K, B)``; ``detach_params``: its weights as constants (actor step)."""
        params = [p[:, 0] for p in self.stacked(detach=detach_params)]
        n = len(params) // 2
        return batched_q(params[:n], params[n:], torch.cat([obs, action], dim=-1))


def stack_nets(owners: list, name: str):
    """Network ``name`` (``actor``, ``critic``, ``actor_target``, ``critic_target``) of the seeds ``owners`` as one
    network with a seed axis (see the module docstring)."""
    if len(owners) == 1:
        return SeedAxis(owners[0], name)
    modules = [getattr(o, name) for o in owners]
    return StackedCritic(modules) if name.startswith("critic") else StackedActor(modules)
