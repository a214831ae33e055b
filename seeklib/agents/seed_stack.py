"""Seeds as a batch dimension: ``K`` TD3 (or DDPG) agents of different seeds updated by one stacked update.

Each seed stays an ordinary ``TD3Agent`` -- its own networks, optimisers, replay buffer, exploration noise,
generators and counters, acting in its own environment, checkpointed in its own run directory and loadable alone
with ``seeklib.load_agent``. What the stack changes is how the update computes: it is the one update of TD3,
``seeklib.agents.td3.SeedGroup.learn``, run for ``K`` seeds at once -- their parameters stacked layer by layer
(``seeklib.nets.stacked``), so every layer of Algorithm 1 is one ``baddbmm`` over the seeds (the critics: over
seeds x critics) instead of ``K`` small matrix products. Each seed's arithmetic is its own: the losses are summed
over seeds, so the gradient that flows back into seed ``k``'s parameters is its own loss's, and then each seed's
own optimiser steps, clips and decays as it would alone; each seed draws its own minibatch and its own smoothing
noise. A test checks that a seed gives the same first updates alone and inside a stack, and that its neighbours
cannot reach it.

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

from seeklib.agents.td3 import SeedGroup, TD3Agent


class SeedStack:
    """``K`` ``TD3Agent`` s of different seeds that learn in one stacked update (see the module docstring).

    Building the stack sets ``agent.stack``; from then on ``agent.learn`` hands its batch to ``submit``. The
    agents keep everything of their own, so their checkpoints are ordinary one-seed checkpoints.
    """

    def __init__(self, agents: list[TD3Agent]):
        self.check(agents)
        self.agents, self.group = list(agents), SeedGroup(list(agents))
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

    def learn(self, batches: list, moving: list[int]) -> None:
        """One stacked update now (``SeedGroup.learn``), outside the threads' meeting (benchmarks, tests)."""
        self.group.learn(batches, moving)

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
