"""Stacked per-agent networks: ``n`` independent MLPs evaluated by one ``torch.baddbmm`` per layer.

Every agent has its own actor and its own critic, but all agents' networks have the same shape, so their
weights are stored stacked, ``(n_agents, in, out)`` per layer, and evaluated over ``(n_agents, batch, in)``
inputs in one call per layer. Since no parameter is shared between the slices, the gradient of a sum of
per-agent losses is, slice by slice, each agent's own gradient, and an element-wise optimiser (Adam)
over the stacked tensors equals one optimiser per agent. ``tests/maddpg_looped.py`` checks this against
ordinary per-agent ``nn.Linear`` networks.

Initialisation is PyTorch's ``nn.Linear`` default (weights and biases uniform in
``+-1/sqrt(fan_in)``), drawn from an explicit ``torch.Generator``.
"""

from __future__ import annotations

import itertools
import math

from odg_env._extras import raise_missing_extra

try:  # the train extra
    import torch
    from torch import Tensor, nn
except ModuleNotFoundError as err:
    raise_missing_extra(err, "train", "fa_maddpg")


class StackedMLP(nn.Module):
    """``n`` MLPs ``in_dim -> hidden x layers (ReLU) -> out_dim`` with stacked weights.

    Args:
        n: Number of stacked networks (agents).
        in_dim: Input size of each network.
        out_dim: Output size of each network.
        hidden: Hidden units per layer.
        layers: Number of hidden layers.
        generator: Source of the initial weights (required: no global RNG).
    """

    def __init__(
        self, n: int, in_dim: int, out_dim: int, hidden: int, layers: int, generator: torch.Generator
    ) -> None:
        super().__init__()
        self.n, self.in_dim, self.out_dim = n, in_dim, out_dim
        sizes = [in_dim] + [hidden] * layers + [out_dim]
        # Plain lists of the registered parameters: iterating an nn.ParameterList costs more than the
        # tiny matrix products of a rollout step. ``Module.to`` and ``load_state_dict`` update the
        # parameters in place, so the lists stay valid.
        self.weights: list[nn.Parameter] = []
        self.biases: list[nn.Parameter] = []
        for k, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            bound = 1.0 / math.sqrt(fan_in)
            w = nn.Parameter((torch.rand(n, fan_in, fan_out, generator=generator) * 2.0 - 1.0) * bound)
            b = nn.Parameter((torch.rand(n, 1, fan_out, generator=generator) * 2.0 - 1.0) * bound)
            self.register_parameter(f"w{k}", w)
            self.register_parameter(f"b{k}", b)
            self.weights.append(w)
            self.biases.append(b)

    def forward(self, x: Tensor) -> Tensor:
        """``(n, batch, in_dim) -> (n, batch, out_dim)``; a ``(batch, in_dim)`` input is shared by all ``n``."""
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.n, -1, -1)
        ws, bs = self.weights, self.biases
        for k in range(len(ws) - 1):
            x = torch.relu(torch.baddbmm(bs[k], x, ws[k]))
        return torch.baddbmm(bs[-1], x, ws[-1])


def actor_critic_dims(n_agents: int, obs_dim: int, act_dim: int = 2) -> tuple[int, int]:
    """Input sizes of an actor (own observation) and of a centralized critic (all observations and actions)."""
    return obs_dim, n_agents * (obs_dim + act_dim)
