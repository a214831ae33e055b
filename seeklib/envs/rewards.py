"""The heat sensor (eq. 7-8) and the reward functions of the source-seeking seed (eq. 6, 13-17), plus a
potential-based shaped reward.

Every function here is pure numpy on plain floats / arrays so it can be tested against hand-computed
values. Symbols, as in the seed (``003_17e5386167380c6e.txt``, section 3.1 and 4):

======================  ==========================================================================
``d``                   distance from the drone to the source (m), >= 0
``d_start``             distance from the drone to its start location (m), >= 0 (eq. 13)
``d_max``               the largest distance the drone can be from the source in the flight volume (m)
``P``                   direction from the drone to the source, shape (3,)
``v``                   the *commanded* ("predicted") velocity vector, shape (3,), m/s
======================  ==========================================================================
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np

ALPHA = 0.01  # eq. 8
"""The sensor's distance scale alpha of eq. 8 (1/m)."""

REWARDS: tuple[str, ...] = ("eq6", "eq16", "eq17", "shaped")
"""The valid names for ``SourceSeekingEnv(reward=...)``."""


def signal_strength(d, alpha: float = ALPHA):
    """Heat-signal strength of eq. 7: ``s = 1 / (alpha * d + 0.1)``.

    ``d``: distance(s) in m (float or array, >= 0). Returns the same shape; ``s`` is in (0, 10],
    10 at the source, 1/(100 alpha + 0.1) ~ 0.91 at 100 m with alpha = 0.01.
    """
    if isinstance(d, (float, int)):
        return 1.0 / (alpha * d + 0.1)
    return 1.0 / (alpha * np.asarray(d, dtype=np.float64) + 0.1)


def distance_from_signal(s, alpha: float = ALPHA):
    """The inverse of eq. 7: ``d = (1/s - 0.1) / alpha`` (m)."""
    return (1.0 / np.asarray(s, dtype=np.float64) - 0.1) / alpha


def _norm(v) -> float:
    return math.hypot(*v)


def cosine_similarity(p, v, eps: float = 1e-8) -> float:
    """``p . v / (|p| |v|)`` in [-1, 1]; 0 when either vector is (nearly) zero (eq. 14).

    ``p``, ``v``: sequences of 3 floats (lists, tuples or arrays). Plain-float math: this runs every step.
    """
    denom = math.hypot(*p) * math.hypot(*v)
    if denom < eps:
        return 0.0
    dot = math.fsum(map(operator.mul, p, v))
    return max(-1.0, min(1.0, float(dot) / denom))


def reward_explore(d_start: float, d_max: float) -> float:
    """Eq. 13: ``R^explore = d_start / d_max``."""
    return d_start / d_max


def reward_directional(p, v) -> float:
    """Eq. 14: ``R^directional = CosineSimilarity(P, v)``."""
    return cosine_similarity(p, v)


def reward_magnitude(v, d: float, d_max: float) -> float:
    """Eq. 15: ``R^magnitude = -|v|_2 * d_max / (d + 100)``."""
    return -_norm(v) * d_max / (d + 100.0)


def reward_eq6(d: float, d_max: float) -> float:
    """Eq. 6: ``R = -(d / d_max)``, in [-1, 0]."""
    return -(d / d_max)


def reward_eq16(d: float, d_start: float, d_max: float, p, v, cos_pv: float | None = None) -> float:
    """Eq. 16: ``R = -(d/d_max)^0.4 + 0.07 (d_start/d_max) + 0.1 cos(P, v) (d/d_max)``.

    ``cos_pv`` may pass a precomputed ``cosine_similarity(p, v)``.
    """
    c = cosine_similarity(p, v) if cos_pv is None else cos_pv
    return -((d / d_max) ** 0.4) + 0.07 * (d_start / d_max) + 0.1 * c * (d / d_max)


def reward_eq17(d: float, d_max: float, p, v, cos_pv: float | None = None) -> float:
    """Eq. 17: ``R = -(d/d_max) + 0.5 cos(P, v) - 1e-4 |v|_2 (d_max / (d + 100))``."""
    c = cosine_similarity(p, v) if cos_pv is None else cos_pv
    return -(d / d_max) + 0.5 * c - 1e-4 * _norm(v) * (d_max / (d + 100.0))


@dataclass(frozen=True)
class ShapedReward:
    """Task reward plus potential-based shaping (Ng, Harada & Russell, 1999).

    ``r = R_task + F``, with

    - ``R_task = success_bonus * [success] - crash_cost * [collision or left the area] - time_cost``
    - ``F = gamma * Phi(s') - Phi(s)``, ``Phi(s) = -potential_scale * d / d_max``, and
      ``Phi(s') = 0`` when ``s'`` is terminal (absorbing state).

    Why the optimal policy is unchanged: over any episode that terminates at step T the shaping terms
    telescope, ``sum_t gamma^t F_t = gamma^T Phi(s_T) - Phi(s_0) = -Phi(s_0)`` because ``Phi`` is 0 at the
    terminal state; for an episode cut by the time limit, bootstrapping from ``s_T`` adds the same
    ``gamma^T Phi(s_T)`` back. So every policy's return is shifted by the same ``-Phi(s_0)``, which depends
    only on the start, and the ranking of policies (hence the optimal one) is that of ``R_task``. ``Phi``
    may use the source position: it is part of the true (hidden) state of the MDP even though no
    observation shows it. Set ``gamma`` to the agent's discount for the guarantee to be exact.

    Magnitudes with the defaults: a full-speed step (1 m) straight at the source earns
    ``F ~ 10 / d_max ~ 0.08``; the whole trip earns at most ``10 * d_0 / d_max`` (< 10); success +10,
    crash -10, 0.01 per step of time.
    """

    gamma: float = 0.99
    potential_scale: float = 10.0
    success_bonus: float = 10.0
    crash_cost: float = 10.0
    time_cost: float = 0.01

    def potential(self, d: float, d_max: float) -> float:
        """``Phi(s) = -potential_scale * d / d_max``."""
        return -self.potential_scale * d / d_max

    def __call__(
        self, d_prev: float, d: float, d_max: float, success: bool, crashed: bool, terminated: bool
    ) -> tuple[float, dict[str, float]]:
        """Return ``(r, terms)``; ``d_prev``/``d`` are the distances before/after the step (m)."""
        phi_prev = self.potential(d_prev, d_max)
        phi_next = 0.0 if terminated else self.potential(d, d_max)
        shaping = self.gamma * phi_next - phi_prev
        task = self.success_bonus * float(success) - self.crash_cost * float(crashed) - self.time_cost
        return task + shaping, {"task": task, "shaping": shaping, "phi": self.potential(d, d_max)}


def check_reward(name: str) -> str:
    """Return ``name`` if it is a valid reward name, else raise ``ValueError`` listing the valid ones."""
    if name not in REWARDS:
        raise ValueError(f"unknown reward {name!r}; valid rewards: {', '.join(REWARDS)}")
    return name
