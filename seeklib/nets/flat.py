"""A speed trick with no change to the arithmetic: a network's parameters as views into one flat tensor.

Adam then steps one tensor instead of one per layer, zeroing the gradients is one ``zero_()``, and the soft
update of a target is one ``lerp_`` -- the same arithmetic, element for element, with fewer kernel launches
(``benchmarks/bench_td3.py`` measures what it buys). ``module.load_state_dict`` copies into the views, so
checkpoints keep the ordinary per-layer layout.
"""

from __future__ import annotations

import torch
from torch import nn


class FlatParams:
    """All parameters of ``module`` as views into one flat tensor ``flat`` ``(P,)``, with one flat gradient beside it.

    ``param`` is ``flat`` as one ``nn.Parameter`` (give it to the optimiser); ``module`` is a one-parameter module
    holding it, so ``seeklib.targets.soft_update`` applies as is.
    """

    def __init__(self, module: nn.Module, with_grad: bool = True):
        params = list(module.parameters())
        self.flat = torch.cat([p.detach().reshape(-1) for p in params])
        self.grad = torch.zeros_like(self.flat) if with_grad else None
        self._params, self._grads, offset = params, [], 0
        for p in params:
            n = p.numel()
            p.data = self.flat[offset : offset + n].view_as(p)
            if with_grad:
                p.grad = self.grad[offset : offset + n].view_as(p)
                self._grads.append(p.grad)
            offset += n
        self.param = nn.Parameter(self.flat, requires_grad=with_grad)  # shares storage with the views
        if with_grad:
            self.param.grad = self.grad
        self.module = nn.Module()
        self.module.register_parameter("flat", self.param)

    def zero_grad(self) -> None:
        """Zero the flat gradient, and point each parameter's ``.grad`` back at its view of it (a
        ``module.zero_grad()`` elsewhere sets them to ``None``, which would cut them off from the optimiser)."""
        self.grad.zero_()
        for p, g in zip(self._params, self._grads):
            if p.grad is not g:
                p.grad = g


def flat_optimizer_state(opt_state: dict) -> dict:
    """An optimiser state over one flat tensor; a state saved per layer (checkpoints written before the
    parameters were flattened) is concatenated in parameter order, which is the flat tensor's order."""
    params = opt_state["param_groups"][0]["params"]
    if len(opt_state["param_groups"]) == 1 and len(params) == 1:
        return opt_state
    if len(opt_state["param_groups"]) != 1:
        raise ValueError("cannot read an optimiser state with several parameter groups; expected one")
    per = [opt_state["state"].get(i, opt_state["state"].get(str(i))) for i in params]
    if any(p is None for p in per):  # no step taken yet: nothing to carry over
        flat_state = {}
    else:
        flat_state = {
            0: {k: (torch.cat([p[k].reshape(-1) for p in per]) if k != "step" else per[0][k]) for k in per[0]}
        }
    group = dict(opt_state["param_groups"][0], params=[0])
    return {"state": flat_state, "param_groups": [group]}
