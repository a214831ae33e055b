"""Target networks (seed 003, section 2.2): hard copies, periodic hard copies and soft (Polyak) updates.

Without a fixed target, the regression target ``r + gamma * max_a' Q(s', a')`` moves every time
``Q(s, a)`` moves -- the network "chases its own tail". A target network holds the bootstrap fixed
for a while (hard copy every K updates) or lets it trail slowly (soft update with rate ``tau``).
"""

from __future__ import annotations

import torch
from torch import nn


def _params_and_buffers(net: nn.Module) -> list[torch.Tensor]:
    return [*net.parameters(), *net.buffers()]


@torch.no_grad()
def hard_update(target: nn.Module, online: nn.Module) -> None:
    """theta' <- theta, for every parameter and buffer (one fused ``_foreach_copy_``)."""
    t, o = _params_and_buffers(target), _params_and_buffers(online)
    if len(t) != len(o):
        raise ValueError(f"target has {len(t)} tensors but online has {len(o)}; the nets must match")
    torch._foreach_copy_(t, o)


@torch.no_grad()
def soft_update(target: nn.Module, online: nn.Module, tau: float) -> None:
    """Polyak averaging theta' <- tau * theta + (1 - tau) * theta', ``tau`` in (0, 1].

    One fused ``torch._foreach_lerp_`` over all parameters instead of a Python loop per tensor.
    Floating-point buffers (e.g. batch-norm statistics) are averaged too; integer buffers are copied.
    """
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1], got {tau}")
    t_float, o_float, t_other, o_other = [], [], [], []
    for tt, oo in zip(_params_and_buffers(target), _params_and_buffers(online), strict=True):
        if tt.dtype.is_floating_point:
            t_float.append(tt)
            o_float.append(oo)
        else:
            t_other.append(tt)
            o_other.append(oo)
    if t_float:
        torch._foreach_lerp_(t_float, o_float, tau)
    if t_other:
        torch._foreach_copy_(t_other, o_other)


class PeriodicHardUpdate:
    """Copy online -> target every ``period`` calls to ``step`` (the seed's "every 30 training iterations").

    >>> sync = PeriodicHardUpdate(period=30)
    >>> for update in range(n_updates):
    ...     ...  # gradient step on the online net
    ...     sync.step(target, online)
    """

    def __init__(self, period: int):
        if period < 1:
            raise ValueError(f"period must be a positive number of updates, got {period}")
        self.period = int(period)
        self.count = 0

    def step(self, target: nn.Module, online: nn.Module) -> bool:
        """Count one update; copy when the count reaches a multiple of ``period``. Returns True on a copy."""
        self.count += 1
        if self.count % self.period == 0:
            hard_update(target, online)
            return True
        return False
