"""Proportional prioritised experience replay (Schaul et al. 2016) on a sum tree.

P(i) = p_i^alpha / sum_k p_k^alpha, with p_i = |delta_i| + eps (the last TD error of transition i).
Sampling from P instead of uniformly biases the expected update; importance-sampling weights
w_i = (N * P(i))^(-beta) / max_j w_j correct it, fully when beta = 1, so beta is annealed toward 1.
New transitions get the largest priority seen so far, so every transition is replayed at least once.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from seeklib.buffers.sum_tree import SumTree, annealed_beta, importance_weights
from seeklib.buffers.uniform import Batch, ReplayBuffer


class PrioritizedReplayBuffer(ReplayBuffer):
    """A ``ReplayBuffer`` whose ``sample`` draws transition i with probability P(i).

    Args:
        capacity, obs_space, action_space, seed: as ``ReplayBuffer``.
        alpha: how much prioritisation is used, 0 (uniform) .. 1 (fully proportional); Schaul: 0.6.
        beta0: initial importance-sampling exponent, annealed linearly to 1; Schaul: 0.4.
        beta_steps: number of ``sample`` calls over which beta reaches 1.
        eps: small constant so no transition has zero priority.
    """

    def __init__(
        self,
        capacity: int,
        obs_space: gym.Space,
        action_space: gym.Space,
        alpha: float = 0.6,
        beta0: float = 0.4,
        beta_steps: int = 100_000,
        eps: float = 1e-6,
        seed: int | None = None,
    ):
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {alpha}")
        if not 0.0 <= beta0 <= 1.0:
            raise ValueError(f"beta0 must be in [0, 1], got {beta0}")
        super().__init__(capacity, obs_space, action_space, seed)
        self.alpha, self.beta0, self.beta_steps, self.eps = alpha, beta0, max(1, int(beta_steps)), eps
        self.tree = SumTree(self.capacity)
        self.max_priority = 1.0  # p^alpha given to new transitions
        self.samples_drawn = 0  # sample() calls so far, drives the beta schedule

    @property
    def beta(self) -> float:
        """beta annealed linearly from ``beta0`` to 1 over ``beta_steps`` sample calls."""
        return annealed_beta(self.beta0, self.samples_drawn, self.beta_steps)

    def _on_add(self, index: int) -> None:
        self.tree.update([index], [self.max_priority])

    def probabilities(self) -> np.ndarray:
        """P(i) for the ``len(self)`` stored transitions (for plots and tests)."""
        leaves = self.tree.leaves[: self.size]
        return leaves / leaves.sum()

    def sample(self, batch_size: int, beta: float | None = None) -> Batch:
        """Stratified proportional sampling: one draw in each of ``batch_size`` equal slices of the total.

        Returns a ``Batch`` whose ``weights`` are the normalised importance weights and ``indices`` the slots
        to pass back to ``update_priorities``.
        """
        self._check_can_sample(batch_size)
        beta = self.beta if beta is None else beta
        total = self.tree.total
        edges = np.linspace(0.0, total, batch_size + 1)
        u = self.rng.uniform(edges[:-1], edges[1:])
        idx = self.tree.find(u)
        # A slot past the filled range can only be hit through round-off at the very end; resample it.
        idx = np.where(idx < self.size, idx, self.rng.integers(0, self.size, size=batch_size))
        weights = importance_weights(self.tree.leaves[idx], beta)
        self.samples_drawn += 1
        return self._gather(idx, weights)

    def update_priorities(self, indices, td_errors) -> None:
        """Set p_i = (|delta_i| + eps)^alpha for the sampled ``indices`` (numpy or torch, shape ``(B,)``)."""
        if isinstance(td_errors, torch.Tensor):
            td_errors = td_errors.detach().float().cpu().numpy()
        if isinstance(indices, torch.Tensor):
            indices = indices.cpu().numpy()
        p = (np.abs(np.asarray(td_errors, np.float64)) + self.eps) ** self.alpha
        self.tree.update(indices, p)
        self.max_priority = max(self.max_priority, float(p.max(initial=0.0)))

    def _priority_state(self) -> dict:
        # every priority, also in a delta: updates change the priorities of old slots too (8 bytes a slot)
        return {"priorities": torch.from_numpy(self.tree.leaves[: self.size].copy()),
                "max_priority": self.max_priority, "samples_drawn": self.samples_drawn}  # fmt: skip

    def state_dict(self) -> dict:
        return {**super().state_dict(), **self._priority_state()}

    def delta_state_dict(self, since: int) -> dict:
        return {**super().delta_state_dict(since), **self._priority_state()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        n = self.size
        self.tree.update(np.arange(n), state["priorities"].numpy())
        self.max_priority = float(state["max_priority"])
        self.samples_drawn = int(state["samples_drawn"])
