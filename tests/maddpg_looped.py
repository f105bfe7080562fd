"""The MADDPG update as a plain per-agent loop: the test reference for :mod:`fa_maddpg.maddpg`.

Each agent gets ordinary ``nn.Linear`` networks and its own Adam optimisers, copied from a batched
:class:`fa_maddpg.maddpg.MADDPG`, and :func:`looped_update` does the same math one agent at a time, the
obvious way. ``tests/test_fa_maddpg.py`` checks that one batched update equals one looped update, and
``benchmarks/bench_maddpg.py`` times both. It is a reference, not part of the installed package.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from fa_maddpg.maddpg import MADDPG, TensorBatch
from fa_maddpg.networks import StackedMLP


def unstack(stacked: StackedMLP) -> list[nn.Sequential]:
    """One ``nn.Sequential`` of ``nn.Linear`` + ReLU per stacked network, with copies of its weights."""
    nets = []
    with torch.no_grad():
        for i in range(stacked.n):
            layers: list[nn.Module] = []
            for k, (w, b) in enumerate(zip(stacked.weights, stacked.biases, strict=True)):
                lin = nn.Linear(w.shape[1], w.shape[2])
                lin.weight.copy_(w[i].T)
                lin.bias.copy_(b[i, 0])
                layers.append(lin)
                if k < len(stacked.weights) - 1:
                    layers.append(nn.ReLU())
            nets.append(nn.Sequential(*layers))
    return nets


def restack(nets: list[nn.Sequential]) -> list[Tensor]:
    """The per-layer weights of per-agent networks in the stacked ``(n, in, out)`` layout (for comparisons)."""
    linears = [[m for m in net if isinstance(m, nn.Linear)] for net in nets]
    out = []
    for k in range(len(linears[0])):
        out.append(torch.stack([lin[k].weight.detach().T for lin in linears]))
        out.append(torch.stack([lin[k].bias.detach()[None] for lin in linears]))
    return out


@dataclass
class LoopedMADDPG:
    actors: list[nn.Sequential]
    critics: list[nn.Sequential]
    target_actors: list[nn.Sequential]
    target_critics: list[nn.Sequential]
    actor_opts: list[torch.optim.Adam]
    critic_opts: list[torch.optim.Adam]

    @classmethod
    def from_batched(cls, m: MADDPG, lr_actor: float, lr_critic: float) -> LoopedMADDPG:
        actors, critics = unstack(m.actors), unstack(m.critics)
        return cls(
            actors=actors,
            critics=critics,
            target_actors=unstack(m.target_actors),
            target_critics=unstack(m.target_critics),
            actor_opts=[torch.optim.Adam(a.parameters(), lr=lr_actor) for a in actors],
            critic_opts=[torch.optim.Adam(c.parameters(), lr=lr_critic) for c in critics],
        )


def _clip(net: nn.Module, max_norm: float) -> None:
    if max_norm <= 0:
        return
    for p in net.parameters():
        if p.grad is not None:
            norm = p.grad.norm()
            if norm > max_norm:
                p.grad.mul_(max_norm / norm)


def _mean(values: Tensor, mask: Tensor | None) -> Tensor:
    if mask is None:
        return values.mean()
    return (values * mask).sum() / mask.sum().clamp(min=1.0)


def looped_update(
    lm: LoopedMADDPG,
    b: TensorBatch,
    gamma: float,
    tau: float,
    grad_clip: float,
    actor_reg: float = 0.0,
    masked: bool = False,
) -> None:
    """Critic, actor and target update of every agent, one agent at a time."""
    n = len(lm.actors)
    obs_flat = b.obs.flatten(1)
    with torch.no_grad():
        next_act = torch.stack([torch.tanh(lm.target_actors[j](b.next_obs[:, j])) for j in range(n)], dim=1)
        if masked:
            next_act = next_act * b.next_alive.unsqueeze(-1)
        next_in = torch.cat([b.next_obs.flatten(1), next_act.flatten(1)], dim=1)
    for i in range(n):
        mask = b.alive[:, i] if masked else None
        # critic i
        with torch.no_grad():
            y = b.rew[:, i] + gamma * (1.0 - b.done[:, i]) * lm.target_critics[i](next_in).squeeze(-1)
        q = lm.critics[i](torch.cat([obs_flat, b.act.flatten(1)], dim=1)).squeeze(-1)
        loss = _mean((q - y) ** 2, mask)
        lm.critic_opts[i].zero_grad()
        loss.backward()
        _clip(lm.critics[i], grad_clip)
        lm.critic_opts[i].step()
        # actor i, through the freshly updated critic i
        pre = lm.actors[i](b.obs[:, i])
        act = b.act.clone()
        act[:, i] = torch.tanh(pre)
        q = lm.critics[i](torch.cat([obs_flat, act.flatten(1)], dim=1)).squeeze(-1)
        loss = -_mean(q, mask)
        if actor_reg > 0:
            loss = loss + actor_reg * _mean((pre**2).mean(dim=1), mask)
        lm.actor_opts[i].zero_grad()
        lm.critics[i].zero_grad()
        loss.backward()
        _clip(lm.actors[i], grad_clip)
        lm.actor_opts[i].step()
    with torch.no_grad():
        for nets, targets in ((lm.actors, lm.target_actors), (lm.critics, lm.target_critics)):
            for net, tgt in zip(nets, targets, strict=True):
                for p, tp in zip(net.parameters(), tgt.parameters(), strict=True):
                    tp.mul_(1.0 - tau).add_(tau * p)
