"""The MADDPG learner of all agents, batched: :func:`critic_update`, :func:`actor_update`, :func:`soft_update`.

Every agent ``i`` of both teams has a deterministic actor ``mu_i(o_i) = tanh(f_i(o_i))`` and a centralized
critic ``Q_i(x, a_1 ... a_N)`` over the observations and actions of **all** agents, opponents included
(as in the original MADDPG). One gradient update (paper eq. 3 and 4) is, for every agent at once::

    y_i    = r_i + gamma (1 - done_i) Q'_i(x', mu'_1(o'_1), ..., mu'_N(o'_N))      # target actors
    L_Q_i  = mean_rows (Q_i(x, a) - y_i)^2
    L_mu_i = -mean_rows Q_i(x, a_1, ..., mu_i(o_i), ..., a_N) + actor_reg mean(f_i(o_i)^2)

then ``theta' <- tau theta + (1 - tau) theta'`` for every target network. Minibatch rows are shared by
all agents. The critics are updated first, then the actors with the freshly updated critics, then the
targets (all agents simultaneously; the original code updates agents one after another, so its later
agents see some already-updated targets). Gradients are clipped per agent and per weight tensor to
``grad_clip`` (the original's ``tf.clip_by_norm`` on every variable). Targets start as copies.

With ``masked=True`` (the ``"masked"`` variant) row ``j`` counts in agent ``i``'s losses only when agent
``i`` was alive at the start of the transition (``alive``), the target actions of agents frozen in ``x'``
are 0, and means are over the counted rows.

All agents' networks are :class:`fa_maddpg.networks.StackedMLP`, so each update is a handful of batched
matrix products, not a loop over agents; ``tests/maddpg_looped.py`` is the same math as a per-agent loop.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import overload

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.buffer import Batch
from fa_maddpg.networks import StackedMLP, actor_critic_dims
from odg_env._extras import raise_missing_extra

try:  # the train extra
    import torch
    from torch import Tensor
except ModuleNotFoundError as err:
    raise_missing_extra(err, "train", "fa_maddpg")


@dataclass
class TensorBatch:
    """A minibatch as tensors (``L`` rows, ``N`` agents)."""

    obs: Tensor  # (L, N, D)
    act: Tensor  # (L, N, 2)
    rew: Tensor  # (L, N)
    next_obs: Tensor  # (L, N, D)
    done: Tensor  # (L, N)
    alive: Tensor  # (L, N)
    next_alive: Tensor  # (L, N)

    @classmethod
    def from_numpy(cls, batch: Batch, device: torch.device | str = "cpu") -> TensorBatch:
        return cls(*(torch.from_numpy(np.ascontiguousarray(a)).to(device) for a in batch))


@dataclass
class MADDPG:
    """Networks and optimisers of every agent (stacked over agents)."""

    actors: StackedMLP
    critics: StackedMLP
    target_actors: StackedMLP
    target_critics: StackedMLP
    actor_opt: torch.optim.Adam
    critic_opt: torch.optim.Adam

    @property
    def n_agents(self) -> int:
        return self.actors.n

    @property
    def device(self) -> torch.device:
        return self.actors.weights[0].device

    @classmethod
    def create(
        cls,
        n_agents: int,
        obs_dim: int,
        hidden: int,
        layers: int,
        lr_actor: float,
        lr_critic: float,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
    ) -> MADDPG:
        a_in, c_in = actor_critic_dims(n_agents, obs_dim)
        actors = StackedMLP(n_agents, a_in, 2, hidden, layers, generator).to(device)
        critics = StackedMLP(n_agents, c_in, 1, hidden, layers, generator).to(device)
        target_actors = StackedMLP(n_agents, a_in, 2, hidden, layers, generator).to(device)
        target_critics = StackedMLP(n_agents, c_in, 1, hidden, layers, generator).to(device)
        target_actors.load_state_dict(actors.state_dict())
        target_critics.load_state_dict(critics.state_dict())
        for p in (*target_actors.parameters(), *target_critics.parameters()):
            p.requires_grad_(False)
        return cls(
            actors=actors,
            critics=critics,
            target_actors=target_actors,
            target_critics=target_critics,
            actor_opt=torch.optim.Adam(actors.parameters(), lr=lr_actor),
            critic_opt=torch.optim.Adam(critics.parameters(), lr=lr_critic),
        )

    @overload
    def act(self, obs: Tensor) -> Tensor: ...
    @overload
    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]: ...
    def act(self, obs: NDArray[np.float32] | Tensor) -> NDArray[np.float32] | Tensor:
        """Deterministic actions ``(B, N, 2)`` of every agent for ``(B, N, obs_dim)`` observations.

        numpy in, numpy out; a tensor in, a tensor out (on the networks' device; a tensor on another
        device is moved there). On CPU this runs in numpy on views of the actor parameters (they share
        memory, so they follow every optimiser step): for a rollout step's tiny matrices that is twice as
        fast as torch, and it gives a CPU tensor the very bits of the numpy path (zero-copy views).
        """
        if isinstance(obs, Tensor):
            if self.device.type == "cpu" and obs.device.type == "cpu":
                return torch.from_numpy(self._act_numpy(obs.detach().numpy()))
            with torch.no_grad():
                return self._act_torch(obs.to(self.device))
        if self.device.type != "cpu":
            with torch.no_grad():
                return self._act_torch(torch.from_numpy(obs).to(self.device)).cpu().numpy()
        return self._act_numpy(obs)

    def _act_torch(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.actors(obs.transpose(0, 1))).transpose(0, 1)

    def _act_numpy(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        views = self.__dict__.get("_np_views")
        if views is None:
            views = [
                (w.detach().numpy(), b.detach().numpy())
                for w, b in zip(self.actors.weights, self.actors.biases, strict=True)
            ]
            self.__dict__["_np_views"] = views
        h = obs.transpose(1, 0, 2)
        for w, b in views[:-1]:
            h = np.maximum(h @ w + b, 0.0)
        w, b = views[-1]
        return np.tanh(h @ w + b).transpose(1, 0, 2)  # type: ignore[no-any-return]

    def state_dict(self) -> dict[str, dict]:
        return {
            "actors": self.actors.state_dict(),
            "critics": self.critics.state_dict(),
            "target_actors": self.target_actors.state_dict(),
            "target_critics": self.target_critics.state_dict(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
        }

    def load_state_dict(self, state: dict[str, dict]) -> None:
        self.actors.load_state_dict(state["actors"])
        self.critics.load_state_dict(state["critics"])
        self.target_actors.load_state_dict(state["target_actors"])
        self.target_critics.load_state_dict(state["target_critics"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])


def critic_input(obs: Tensor, act: Tensor) -> Tensor:
    """``(..., N, D)`` observations and ``(..., N, 2)`` actions -> ``(..., N (D + 2))`` critic input."""
    return torch.cat([obs.flatten(-2), act.flatten(-2)], dim=-1)


def clip_grad_per_agent(params: Iterable[Tensor], max_norm: float) -> None:
    """Scale every stacked gradient so that each agent's slice of each tensor has norm <= ``max_norm``.

    This is ``tf.clip_by_norm(grad, max_norm)`` applied to every variable of every agent, as in the
    original MADDPG code: ``g * max_norm / max(|g|, max_norm)``.
    """
    if max_norm <= 0:
        return
    for p in params:
        g = p.grad
        if g is None:
            continue
        norm = g.flatten(1).norm(dim=1)  # (n,)
        scale = max_norm / torch.clamp(norm, min=max_norm)
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))


def _masked_mean(values: Tensor, mask: Tensor | None) -> Tensor:
    """Mean over the last axis of ``(N, L)`` values, restricted to ``mask`` rows when given."""
    if mask is None:
        return values.mean(dim=1)
    return (values * mask).sum(dim=1) / mask.sum(dim=1).clamp(min=1.0)


def critic_targets(m: MADDPG, b: TensorBatch, gamma: float, masked: bool) -> Tensor:
    """``(N, L)`` TD targets ``y_i`` from the target actors and target critics."""
    with torch.no_grad():
        next_act = torch.tanh(m.target_actors(b.next_obs.transpose(0, 1))).transpose(0, 1)  # (L, N, 2)
        if masked:
            next_act = next_act * b.next_alive.unsqueeze(-1)
        q_next = m.target_critics(critic_input(b.next_obs, next_act)).squeeze(-1)  # (N, L)
        return b.rew.T + gamma * (1.0 - b.done.T) * q_next


def critic_update(m: MADDPG, b: TensorBatch, gamma: float, grad_clip: float, masked: bool = False) -> Tensor:
    """One Adam step of every critic on the TD loss. Returns the ``(N,)`` per-agent losses."""
    y = critic_targets(m, b, gamma, masked)
    q = m.critics(critic_input(b.obs, b.act)).squeeze(-1)  # (N, L)
    losses = _masked_mean((q - y) ** 2, b.alive.T if masked else None)
    m.critic_opt.zero_grad(set_to_none=True)
    losses.sum().backward()
    clip_grad_per_agent(m.critics.parameters(), grad_clip)
    m.critic_opt.step()
    return losses.detach()


def actor_update(
    m: MADDPG, b: TensorBatch, grad_clip: float, actor_reg: float = 0.0, masked: bool = False
) -> Tensor:
    """One Adam step of every actor along its critic's gradient. Returns the ``(N,)`` per-agent losses.

    Agent ``i``'s critic sees ``mu_i(o_i)`` in slot ``i`` and the stored actions of the others; the
    ``N`` different critic inputs are built as one ``(N, L, C)`` tensor.
    """
    n = m.n_agents
    pre = m.actors(b.obs.transpose(0, 1))  # (N, L, 2)
    mu = torch.tanh(pre).transpose(0, 1)  # (L, N, 2)
    own = torch.eye(n, dtype=torch.bool, device=pre.device)[:, None, :, None]  # (N, 1, N, 1)
    act_in = torch.where(own, mu.unsqueeze(0), b.act.unsqueeze(0))  # (N, L, N, 2)
    obs_in = b.obs.flatten(1).unsqueeze(0).expand(n, -1, -1)  # (N, L, N D)
    q = m.critics(torch.cat([obs_in, act_in.flatten(2)], dim=-1)).squeeze(-1)  # (N, L)
    mask = b.alive.T if masked else None
    losses = -_masked_mean(q, mask)
    if actor_reg > 0:
        losses = losses + actor_reg * _masked_mean((pre**2).mean(dim=2), mask)
    params = list(m.actors.parameters())
    grads = torch.autograd.grad(losses.sum(), params)
    for p, g in zip(params, grads, strict=True):
        p.grad = g
    clip_grad_per_agent(params, grad_clip)
    m.actor_opt.step()
    return losses.detach()


@torch.no_grad()
def soft_update(target: torch.nn.Module, source: torch.nn.Module, tau: float) -> None:
    """``target <- tau source + (1 - tau) target`` for every parameter."""
    t_params: list[Tensor] = list(target.parameters())
    s_params: list[Tensor] = list(source.parameters())
    torch._foreach_mul_(t_params, 1.0 - tau)
    torch._foreach_add_(t_params, s_params, alpha=tau)


def update(
    m: MADDPG,
    b: TensorBatch,
    gamma: float,
    tau: float,
    grad_clip: float,
    actor_reg: float = 0.0,
    masked: bool = False,
) -> tuple[Tensor, Tensor]:
    """A full MADDPG update of every agent: critics, actors, then targets. Returns (critic, actor) losses."""
    q_loss = critic_update(m, b, gamma, grad_clip, masked)
    pi_loss = actor_update(m, b, grad_clip, actor_reg, masked)
    soft_update(m.target_actors, m.actors, tau)
    soft_update(m.target_critics, m.critics, tau)
    return q_loss, pi_loss
