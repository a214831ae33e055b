"""Exploration noise: the Ornstein-Uhlenbeck process of seed 003 (eq. 9-12) and Gaussian noise.

Eq. 10 of the seed writes ``dx = theta (mu - x) dt + sigma g dt``. The Euler-Maruyama discretisation
of the OU stochastic differential equation ``dx = theta (mu - x) dt + sigma dW`` has ``sigma g sqrt(dt)``,
because a Wiener increment over ``dt`` has standard deviation ``sqrt(dt)``. With the seed's constants
(theta=0.15, dt=0.01, sigma=0.2) the two forms have stationary standard deviations

* standard: sigma * sqrt(dt / (1 - (1 - theta dt)^2)) ~= sigma / sqrt(2 theta) ~= 0.365
* seed:     sigma * dt / sqrt(1 - (1 - theta dt)^2)   ~= 0.0365 -- ten times smaller,

so the seed's drone explored with an action noise of about 4 % of the action range.
"""

from __future__ import annotations

import math

import numpy as np

OU_FORMS = ("standard", "seed")


class OrnsteinUhlenbeckNoise:
    """Temporally correlated noise x_{k+1} = x_k + theta (mu - x_k) dt + sigma g_k c(dt), g_k ~ N(0, 1).

    ``c(dt) = sqrt(dt)`` for ``form="standard"`` and ``c(dt) = dt`` for ``form="seed"`` (eq. 10 as printed).

    Args:
        size: action dimension (the noise is a vector of this length).
        theta: mean-reversion rate (1/s), seed 0.15.
        mu: long-run mean, seed 0.
        sigma: diffusion scale, seed 0.2.
        dt: time step (s), seed 0.01.
        form: ``"standard"`` or ``"seed"``.
        seed: seed of the noise generator.
    """

    def __init__(
        self,
        size: int,
        theta: float = 0.15,
        mu: float = 0.0,
        sigma: float = 0.2,
        dt: float = 0.01,
        form: str = "standard",
        seed: int | None = None,
    ):
        if form not in OU_FORMS:
            raise ValueError(f"unknown OU form {form!r}; valid forms: {', '.join(OU_FORMS)}")
        self.size, self.theta, self.mu, self.sigma, self.dt, self.form = size, theta, mu, sigma, dt, form
        self.rng = np.random.default_rng(seed)
        self.scale = math.sqrt(dt) if form == "standard" else dt
        self.reset()

    def reset(self) -> None:
        """Restart the process at its mean (called at the start of every episode)."""
        self.x = np.full(self.size, self.mu, dtype=np.float64)

    def sample(self) -> np.ndarray:
        """Advance one step (eq. 9-11) and return the new state, shape ``(size,)``, float32."""
        g = self.rng.standard_normal(self.size)  # eq. 9
        dx = self.theta * (self.mu - self.x) * self.dt + self.sigma * g * self.scale  # eq. 10
        self.x = self.x + dx  # eq. 11
        return self.x.astype(np.float32)

    def stationary_std(self) -> float:
        """Exact stationary standard deviation of the discrete process (an AR(1) with a = 1 - theta dt)."""
        a = 1.0 - self.theta * self.dt
        return self.sigma * self.scale / math.sqrt(1.0 - a * a)


class GaussianNoise:
    """Independent N(0, sigma^2) noise per step, shape ``(size,)`` (TD3's exploration, sigma = 0.1)."""

    def __init__(self, size: int, sigma: float = 0.1, seed: int | None = None):
        self.size, self.sigma = size, sigma
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Gaussian noise has no state; present so both noises share one interface."""

    def sample(self) -> np.ndarray:
        return (self.sigma * self.rng.standard_normal(self.size)).astype(np.float32)


def make_noise(kind: str, size: int, sigma: float, seed: int | None = None, **kwargs):
    """``"ou"`` (standard form), ``"ou_seed"`` (eq. 10 as printed) or ``"gaussian"``."""
    if kind == "ou":
        return OrnsteinUhlenbeckNoise(size, sigma=sigma, form="standard", seed=seed, **kwargs)
    if kind == "ou_seed":
        return OrnsteinUhlenbeckNoise(size, sigma=sigma, form="seed", seed=seed, **kwargs)
    if kind == "gaussian":
        return GaussianNoise(size, sigma=sigma, seed=seed)
    raise ValueError(f"unknown noise {kind!r}; valid noises: ou, ou_seed, gaussian")
