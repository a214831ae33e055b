"""Seeds as a batch dimension: ``K`` TD3 (or DDPG) agents of different seeds updated by one stacked update.

Each seed stays an ordinary ``TD3Agent`` -- its own networks, optimisers, replay buffer, exploration noise,
generators and counters, acting in its own environment, checkpointed in its own run directory and loadable alone
with ``seeklib.load_agent``. What the stack changes is how the update computes: the flat parameter tensors of the
``K`` seeds' actors (critics, targets) are stacked into one ``(K, P)`` tensor per update, and every layer of
Algorithm 1 becomes one ``baddbmm`` over the seeds (the critics: over seeds x critics) instead of ``K`` small
matrix products. Each row's arithmetic is its seed's alone: the losses are summed over seeds, so the gradient
that flows back into seed ``k``'s parameters is its own loss's, and then each seed's own optimiser steps, clips
and decays as it would alone; each seed draws its own minibatch and its own smoothing noise. A test checks that a
seed gives the same first updates alone and inside a stack, and that its neighbours cannot reach it.

Why: on a CPU with native bf16 (AMX) or a GPU, one seed's 256-wide matrices are too small to keep the hardware
busy; stacked they are ``K`` times larger (``benchmarks/bench_td3.py`` measures it; on an AVX2 CPU fp32 stacking
gains little and bf16 is emulated, so there ``precision="auto"`` stays fp32).

How the seeds meet: ``seeklib.train.train_stacked`` runs one ordinary ``seeklib.train.train`` per seed in its
own thread. A seed's ``learn(batch)`` hands its minibatch to ``submit``, which waits until every seed still
training has handed in one; the last to arrive runs the stacked update for all and wakes the others. A seed
that stops (its budget reached, a signal, an error) ``leave``s, and the others go on without it (only the seeds
that handed in a batch move). So seeds resumed from checkpoints a few steps apart (a SIGKILL between two seeds'
checkpoint writes) pair their n-th updates and continue, each with its own counts.

Limits (refused with a message): 1-D ``Box`` observations (MLP actor and ``TwinCritic``); the same class, config,
spaces and device for every seed.
"""

from __future__ import annotations

import threading

import numpy as np
import torch
from torch import nn

from seeklib.agents.td3 import TD3Agent
from seeklib.device import autocast_context
from seeklib.nets.twin import batched_q
from seeklib.targets import soft_update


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


class SeedStack:
    """``K`` ``TD3Agent`` s of different seeds that learn in one stacked update (see the module docstring).

    Building the stack sets ``agent.stack``; from then on ``agent.learn`` hands its batch to ``submit``. The
    agents keep everything of their own, so their checkpoints are ordinary one-seed checkpoints.
    """

    def __init__(self, agents: list[TD3Agent]):
        self.check(agents)
        first = agents[0]
        self.agents, self.config, self.device, self.bf16 = list(agents), first.config, first.device, first.bf16
        self._low, self._high = first._low, first._high
        self._policy_sigma, self._noise_clip = first._policy_sigma, first._noise_clip
        self.actor, self.actor_target = (
            StackedActor([getattr(a, n) for a in agents]) for n in ("actor", "actor_target")
        )
        self.critic, self.critic_target = (
            StackedCritic([getattr(a, n) for a in agents]) for n in ("critic", "critic_target")
        )
        for a in agents:
            a.stack = self
        self._cond = threading.Condition()
        self._pending: dict[int, object] = {}
        self._active = set(range(len(agents)))
        self._round = 0
        self._error: BaseException | None = None

    @staticmethod
    def check(agents: list[TD3Agent]) -> None:
        """Raise ``ValueError`` saying why ``agents`` cannot share a stack (see the module docstring's limits)."""
        if not agents:
            raise ValueError("a SeedStack needs at least one agent")
        first = agents[0]
        for a in agents:
            if type(a) is not type(first) or a.config != first.config or a.device != first.device:
                raise ValueError("every agent of a SeedStack must have the same class, config and device")
            if a.obs_space != first.obs_space or a.action_space != first.action_space:
                raise ValueError("every agent of a SeedStack must have the same observation and action spaces")
            if a.stack is not None:
                raise ValueError(f"the agent of seed {a.seed} is in a SeedStack already")
        if first._dict_obs:
            raise ValueError("a SeedStack stacks MLP networks: 1-D Box observations only (Dict observations: "
                             "train each seed alone)")  # fmt: skip
        if len({a.seed for a in agents}) != len(agents):
            raise ValueError(f"the seeds of a SeedStack must differ, got {[a.seed for a in agents]}")

    def __len__(self) -> int:
        return len(self.agents)

    # ---- the equations of TD3Agent, on tensors with a seed axis ----
    target = TD3Agent.target
    critic_loss = TD3Agent.critic_loss
    actor_loss = TD3Agent.actor_loss

    def _smoothing_noise(self, shape: torch.Size) -> torch.Tensor:
        """Each seed's draw from its own generator, ``(K, B, act_dim)``: the numbers it would draw alone."""
        return torch.stack([a._smoothing_noise(shape[1:]) for a in self.agents])

    def _tensors(self, batches: list) -> tuple[torch.Tensor, ...]:
        fields = ("obs", "actions", "rewards", "next_obs", "terminated")
        return tuple(torch.as_tensor(np.stack([getattr(b, f) for b in batches]), device=self.device) for f in fields)

    def _step(self, net: str, loss: torch.Tensor, moving: list[int]) -> None:
        """Backpropagate the seeds' summed losses ``(K,)`` (seed k's parameters get seed k's gradient), then step the
        optimiser of each seed in ``moving`` -- its own, with its own clipping and learning rate."""
        flats = [getattr(a, f"_{net}_flat") for a in self.agents]
        for flat in flats:
            flat.zero_grad()
        loss.sum().backward()
        for k in moving:
            if self.config.max_grad_norm > 0:
                nn.utils.clip_grad_norm_([flats[k].param], self.config.max_grad_norm)
            getattr(self.agents[k], f"{net}_opt").step()

    def learn(self, batches: list, moving: list[int]) -> None:
        """One iteration of Algorithm 1 for every seed: ``batches[k]`` is seed ``k``'s minibatch; only the seeds in
        ``moving`` step (the others' batches are placeholders)."""
        cfg, agents = self.config, self.agents
        if cfg.lr_decay_epochs > 0:  # seed 003's step decay, each seed by its own update count
            for k in moving:
                a = agents[k]
                a.actor_opt.param_groups[0]["lr"], a.critic_opt.param_groups[0]["lr"] = a.current_lr()
        obs, actions, rewards, next_obs, terminated = self._tensors(batches)  # (K, B, ...)
        with autocast_context(self.device, self.bf16):  # hidden layers only: outputs, y and losses are fp32
            y = self.target(next_obs if cfg.target_state == "next" else obs, rewards, terminated)  # (K, B)
            loss_q, q = self.critic_loss(obs, actions, y)  # (K,), (n_critics, K, B)
        self._step("critic", loss_q, moving)
        for k in moving:
            agents[k].num_updates += 1
            agents[k]._accumulate("critic", {"loss/critic": loss_q[k].detach(), "q/mean": q[:, k].detach().mean(),
                                             "y/mean": y[k].mean()})  # fmt: skip
        # the delayed actor and target step, per seed: after a resume the seeds' update counts may differ
        stepping = [k for k in moving if agents[k].num_updates % cfg.policy_delay == 0]
        if stepping:
            with autocast_context(self.device, self.bf16):
                loss_pi = self.actor_loss(obs)  # (K,)
            self._step("actor", loss_pi, stepping)
            for k in stepping:  # theta' <- tau theta + (1 - tau) theta', each seed's own flat tensors
                a = agents[k]
                soft_update(a._critic_target_flat.module, a._critic_flat.module, cfg.tau)
                soft_update(a._actor_target_flat.module, a._actor_flat.module, cfg.tau)
                a.num_actor_updates += 1
                a._accumulate("actor", {"loss/actor": loss_pi[k].detach()})

    # ---- meeting points of the seeds' threads ----
    def submit(self, agent: TD3Agent, batch) -> None:
        """Seed ``agent``'s minibatch for the next stacked update; returns once that update is done."""
        k = self.agents.index(agent)
        with self._cond:
            if k not in self._active:
                raise RuntimeError(f"seed {agent.seed} has left this SeedStack")
            self._pending[k] = batch
            current = self._round
            if self._pending.keys() >= self._active:
                self._run_round()
            else:
                self._cond.wait_for(lambda: self._round != current)
            if self._error is not None:
                raise RuntimeError("the stacked update failed in another seed's thread") from self._error

    def leave(self, agent: TD3Agent) -> None:
        """Seed ``agent`` trains no more (budget reached, stopped, failed): the others go on without it."""
        with self._cond:
            self._active.discard(self.agents.index(agent))
            if self._pending and self._pending.keys() >= self._active:
                self._run_round()

    def _run_round(self) -> None:  # called with the lock held, by the last seed to arrive
        try:
            moving = sorted(self._pending)
            batches = [self._pending.get(k, self._pending[moving[0]]) for k in range(len(self.agents))]
            self.learn(batches, moving)
        except BaseException as err:
            self._error = err
            raise
        finally:
            self._pending.clear()
            self._round += 1
            self._cond.notify_all()
