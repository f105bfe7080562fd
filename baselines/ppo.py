"""Parameter-shared IPPO and MAPPO on the batched core: one readable on-policy loop, resumable.

One team (or both) learns with PPO on :class:`odg_env.BatchedODG`, hundreds or thousands of worlds at a
time, every agent of a team sharing one actor and one critic (parameter sharing):

- ``ippo``: each agent's critic sees its own observation;
- ``mappo``: a centralised critic sees the global state (:meth:`odg_env.BatchedODG.state`) plus a one-hot
  of the agent's index in its team, so it gives each agent its own value.

The loop, as in CleanRL's single-file PPO: collect ``rollout_steps`` steps in every world, compute GAE
advantages, run ``epochs`` passes of ``minibatches`` clipped-surrogate updates, repeat until
``total_steps`` environment steps (one world advanced by one step is one environment step).

Actions: a diagonal Gaussian around the actor's output with a learned state-independent ``log_std``; the
sample goes to the simulator, which clips it to ``[-1, 1]`` (times ``max_force``). The log-probability is
that of the unclipped sample; the deterministic policy (evaluation, export) is ``clip(mean, -1, 1)``,
exactly the policy of the pickle-free weights format (:mod:`odg_env.eval.weights`).

Frozen agents: an agent that is not alive at the start of a step is not sampled (its action is zero)
and its slot is masked out of every loss term (policy, value, entropy, advantage statistics); a crash
ends that agent's GAE chain like the end of an episode. Worlds end and restart independently.

Agent identity (``agent_id``): every agent of a team shares the actor, so without more input three
identical defenders facing the same attackers take the same decision (they all chase one attacker). With
``agent_id`` the actor (and the IPPO critic) also gets the one-hot of the agent's index in its team after
the normalised observation, so the shared network can give each teammate its own role; it exports as
one MLP per agent (``per_agent`` weights of :mod:`odg_env.eval.weights`, the one-hot folded into each
agent's first-layer bias).

Behaviour cloning (``bc_steps``): before PPO, the learners imitate the scripted policy of their team
(:func:`odg_env.eval.scripted.scripted_policy`) on ``bc_steps`` environment steps of its own worlds (not
the training worlds, not counted in ``total_steps``): chunks of ``rollout_steps`` steps in every world,
each followed by ``epochs`` passes of ``minibatches`` regressions of the actor's mean on the scripted
actions (squared error) and of the critic on the chunk's GAE returns. The first half of the chunks is
played by the scripted team, the second half by the learner's own deterministic actor, still labelled by
the scripted policy (DAgger), so that it also learns to recover from its own mistakes. PPO then
fine-tunes from the cloned actor; ``summary.json`` gives the imitation error (``bc``).

Residual learning (``residual``): the actor learns a correction to its team's scripted policy rather
than a policy from scratch (residual policy learning, Silver et al. 2018, "Residual Policy Learning";
Johannink et al. 2019, "Residual Reinforcement Learning for Robot Control"): the Gaussian's mean is
``scripted(obs) + actor(obs)``, the deterministic policy ``clip(scripted(obs) + actor(obs), -1, 1)``. The
actor's last layer starts near zero (gain 0.01), so the run starts from the heuristic and PPO moves it
where the returns say. It exports as a ``residual`` policy of the weights format, which adds the
scripted action back when it plays.

Observations are normalised by a running mean and variance per team (and the MAPPO state by its own),
updated after each PPO update from the live agents' observations of the rollout; the statistics are in
the checkpoint and are folded into the first layer of the exported weights.

Opponents (``opponent``): a fixed policy spec of :func:`odg_env.eval.policy.resolve_policy`
(``"scripted"``, ``"zero"``, a ``.npz`` of weights, ``module:attr``) or ``"random"`` (uniform actions
from the run's own generator, so that a resumed run replays it); with ``team="both"``: ``"learn"`` (both
teams learn against each other) or ``"pool"`` (fictitious self-play against a growing pool: every
``pool_every`` iterations each learner's deterministic actor is added to its team's pool, and in each
iteration a share ``pool_share`` of the worlds puts one learner against one snapshot, drawn uniformly,
of the other team, half of that share each way; the other worlds play learner against learner, and a
learner learns only from the worlds it plays in). The pool is exported as ``pool/<team>_<k>.npz``,
ready to serve as reference opponents.

Everything a run needs to continue is in ``checkpoint.pt`` (:mod:`fa_maddpg.common.checkpoint`, read
with ``weights_only=True``): networks, Adam states, normalisers, the generators, the simulator with each
world's stream, the running episodes and the pool, written every ``checkpoint_every`` iterations. A run
interrupted and resumed gives the same networks, bit for bit, as one that was not (on the same machine
and thread count). A run directory also holds ``config.json``, ``log.jsonl`` (one record per iteration),
``progress.csv`` (the same, as CSV), optionally TensorBoard events (``tb/``), and at the end
``<team>.npz`` (the trained actors), ``pool/`` (the pool's snapshots), ``summary.json`` with the
evaluation over ``eval_episodes`` episodes against the scripted anchors.

>>> from odg_baselines.ppo import PPOConfig, train
>>> summary = train(PPOConfig(team="attacker", opponent="scripted", total_steps=200_000,
...                           out_dir="runs/ippo_att"), resume=True)  # doctest: +SKIP

From the shell: ``odg-baselines train --algo mappo --team attackers --preset 3v3`` (``--help`` lists
every option with its default).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.checkpoint import (
    atomic_write_text,
    check_same_config,
    load_checkpoint,
    open_checkpoint,
    restore_sim,
    save_checkpoint,
    sim_state,
)
from fa_maddpg.common.interface import Trainer
from fa_maddpg.common.logs import EpisodeLog, read_log
from fa_maddpg.common.run_dir import RunDir
from fa_maddpg.common.seeding import seeds
from odg_env import BatchedODG
from odg_env._argparse import OneLineParser, fail, float_range, int_range
from odg_env._extras import raise_missing_extra
from odg_env.config import PRESETS, ODGConfig
from odg_env.eval.policy import Policy, Team, check_policy_output, resolve_policy, team_rows
from odg_env.eval.weights import MLPPolicy
from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN

try:  # the baselines extra
    import torch
    from torch import Tensor, nn
except ModuleNotFoundError as err:
    raise_missing_extra(err, "baselines", "odg_baselines")

ALGORITHMS: tuple[str, ...] = ("ippo", "mappo")
TEAM_CHOICES: tuple[str, ...] = ("attacker", "defender", "both")
#: Opponents that are not a policy spec: ``random`` is drawn from the run's generator; the rest need both.
SELF_PLAY: tuple[str, ...] = ("learn", "pool")
LOG_FIELDS: tuple[str, ...] = (
    "iteration", "env_steps", "wall_s", "episodes", "attackers_win", "defenders_win",
    "attacker_return", "defender_return", "pool_size",
)  # fmt: skip
LOSS_FIELDS: tuple[str, ...] = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_frac", "std")


@dataclass(frozen=True)
class PPOConfig:
    """One IPPO/MAPPO run (the defaults: 3v3 attackers against the scripted defenders, ~3M steps).

    Attributes:
        algorithm: ``"ippo"`` (per-agent critic on the observation) or ``"mappo"`` (critic on the state).
        scenario: Game preset (``"3v3"``, ``"4v3"``, ...).
        team: Which team learns: ``"attacker"``, ``"defender"`` or ``"both"``.
        opponent: The other team for a one-team run: ``"scripted"``, ``"random"``, ``"zero"`` or any
            policy spec (``.npz`` weights, ``module:attr``); for ``team="both"``: ``"learn"`` or ``"pool"``.
        seed: Run seed (networks, sampling, minibatches, worlds: :func:`fa_maddpg.common.seeding.seeds`).
        total_steps: Environment steps (world steps) to train for, rounded up to whole iterations.
        num_worlds: Worlds stepped together.
        rollout_steps: Steps per world per iteration.
        epochs: Passes over each rollout.
        minibatches: Minibatches per pass.
        lr: Adam step size (linearly annealed to 0 when ``anneal_lr``).
        anneal_lr: Anneal the learning rate linearly over the run.
        gamma: Discount.
        gae_lambda: GAE parameter.
        clip: PPO ratio clipping.
        vf_coef: Value loss weight.
        ent_coef: Entropy bonus weight.
        max_grad_norm: Gradient norm clipping.
        init_log_std: Initial log standard deviation of the Gaussian policy.
        hidden: Hidden layer widths of the actor and the critic (tanh).
        reward_scale: Rewards are multiplied by this for learning (the logs show the raw returns).
        crash_mode: ``"freeze"`` (the paper's frozen agents) or ``"continue"``.
        pool_every: With ``opponent="pool"``: snapshot each learner into the pool every this many iterations.
        pool_size: Snapshots kept per team (the oldest but the first are dropped beyond it).
        pool_share: With ``opponent="pool"``: share of the worlds, per iteration, that put one learner
            against a snapshot of the other team (half each way); the rest play learner against learner.
        checkpoint_every: Iterations between checkpoints (and one at the end).
        eval_episodes: Episodes of the final evaluation against the scripted anchors (0: none).
        eval_steps: Steps of :func:`fa_maddpg.common.evaluation.evaluate_run` (the grid's evaluation).
        agent_id: Give the actor (and the IPPO critic) the one-hot of the agent's index in its team.
        bc_steps: Environment steps of behaviour cloning of the team's scripted policy before PPO (0: none).
        bc_lr: Adam step size of the behaviour cloning.
        residual: Learn a correction added to the team's scripted action (see the module doc); one-team
            runs only, without behaviour cloning.
        threads: ``torch.set_num_threads``; 0 uses every core. (Not part of the run's identity: a resumed run
            may use another count, but only the same count reproduces a run bit for bit.)
        tensorboard: Also write TensorBoard events under ``<out_dir>/tb`` (needs the ``tensorboard`` package).
        out_dir: The run directory.
    """

    algorithm: str = "ippo"
    scenario: str = "3v3"
    team: str = "attacker"
    opponent: str = "scripted"
    seed: int = 0
    total_steps: int = 3_000_000
    num_worlds: int = 512
    rollout_steps: int = 16
    epochs: int = 4
    minibatches: int = 4
    lr: float = 3e-4
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    init_log_std: float = -0.5
    hidden: tuple[int, ...] = (64, 64)
    reward_scale: float = 0.1
    crash_mode: str = "freeze"
    pool_every: int = 10
    pool_size: int = 20
    pool_share: float = 0.5
    checkpoint_every: int = 25
    eval_episodes: int = 1000
    eval_steps: int = 10_000
    agent_id: bool = False
    bc_steps: int = 0
    bc_lr: float = 1e-3
    residual: bool = False
    threads: int = 0
    tensorboard: bool = False
    out_dir: str = "runs/ppo"

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(self.hidden))
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.scenario not in PRESETS:
            raise ValueError(f"scenario must be one of {sorted(PRESETS)}, got {self.scenario!r}")
        if self.team not in TEAM_CHOICES:
            raise ValueError(f"team must be one of {TEAM_CHOICES}, got {self.team!r}")
        if not isinstance(self.opponent, str) or not self.opponent:
            raise ValueError(f"opponent must be a non-empty string, got {self.opponent!r}")
        if self.team == "both" and self.opponent not in SELF_PLAY:
            raise ValueError(
                f"with team='both' the opponent must be one of {SELF_PLAY}, got {self.opponent!r}"
            )
        if self.team != "both" and self.opponent in SELF_PLAY:
            raise ValueError(f"opponent {self.opponent!r} needs team='both' (team is {self.team!r})")
        ints = {"seed": 0, "total_steps": 1, "num_worlds": 1, "rollout_steps": 1, "epochs": 1,
                "minibatches": 1, "pool_every": 1, "pool_size": 1, "checkpoint_every": 1,
                "eval_episodes": 0, "eval_steps": 1, "bc_steps": 0, "threads": 0}  # fmt: skip
        for name, low in ints.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ValueError(f"{name} must be an int >= {low}, got {v!r}")
        if not self.hidden or not all(isinstance(h, int) and 1 <= h <= 4096 for h in self.hidden):
            raise ValueError(f"hidden must be a non-empty tuple of widths in [1, 4096], got {self.hidden!r}")
        for name, lo, hi in (("lr", 0.0, 1.0), ("gamma", 0.0, 1.0), ("gae_lambda", 0.0, 1.0),
                             ("clip", 0.0, 10.0), ("vf_coef", 0.0, 1e3), ("ent_coef", 0.0, 1e3),
                             ("max_grad_norm", 0.0, 1e6), ("init_log_std", -10.0, 2.0),
                             ("reward_scale", 0.0, 1e6), ("pool_share", 0.0, 1.0), ("bc_lr", 0.0, 1.0)):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (lo <= v <= hi) or math.isnan(v):
                raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {v!r}")
        if not isinstance(self.agent_id, bool):
            raise ValueError(f"agent_id must be a bool, got {self.agent_id!r}")
        if not isinstance(self.residual, bool):
            raise ValueError(f"residual must be a bool, got {self.residual!r}")
        if self.residual and (self.team == "both" or self.bc_steps):
            raise ValueError(
                "residual learns a correction of the scripted team against a fixed opponent: it needs a "
                f"one-team run without behaviour cloning (got team={self.team!r}, bc_steps={self.bc_steps})"
            )
        if self.crash_mode not in ("freeze", "continue"):
            raise ValueError(f"crash_mode must be 'freeze' or 'continue', got {self.crash_mode!r}")

    # RunConfig
    def env_config(self, crash_mode: str | None = None) -> ODGConfig:
        return ODGConfig.from_kwargs(preset=self.scenario, crash_mode=crash_mode or self.crash_mode)

    @property
    def learners(self) -> tuple[Team, ...]:
        """The learning teams, defenders first."""
        return ("defender", "attacker") if self.team == "both" else (self.team,)  # type: ignore[return-value]

    @property
    def iterations(self) -> int:
        return -(-self.total_steps // (self.num_worlds * self.rollout_steps))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PPOConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise TypeError(f"unknown PPOConfig fields {unknown}")
        d = dict(data)
        if "hidden" in d:
            d["hidden"] = tuple(d["hidden"])
        return cls(**d)


#: Fields that may change between a run and its resumption.
RESUMABLE_CHANGES = ("total_steps", "threads", "tensorboard", "eval_episodes", "eval_steps", "out_dir")


# ---------------------------------------------------------------------------------------------- networks
def mlp(sizes: Sequence[int], out_gain: float, gen: torch.Generator) -> nn.Sequential:
    """Tanh MLP, orthogonal init (gain sqrt 2 hidden, ``out_gain`` last), zero biases, from ``gen``."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        lin = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        nn.init.orthogonal_(lin.weight, out_gain if last else math.sqrt(2.0), generator=gen)
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class RunningNorm(nn.Module):
    """Running mean and variance of feature vectors (parallel Welford), kept as float64 buffers."""

    mean: Tensor
    var: Tensor
    count: Tensor

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))

    def update(self, x: Tensor) -> None:
        """Fold the rows of ``x`` ``(n, dim)`` into the statistics."""
        if x.shape[0] == 0:
            return
        x = x.to(torch.float64)
        b_mean, b_var, b_n = x.mean(0), x.var(0, unbiased=False), float(x.shape[0])
        delta, total = b_mean - self.mean, self.count + b_n
        self.mean.copy_(self.mean + delta * b_n / total)
        m2 = self.var * self.count + b_var * b_n + delta**2 * self.count * b_n / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def scale(self) -> tuple[Tensor, Tensor]:
        """``(mean, std)`` as float32 (``std`` floored at 1e-4)."""
        return self.mean.float(), torch.sqrt(self.var + 1e-8).clamp_min(1e-4).float()

    def forward(self, x: Tensor) -> Tensor:
        mean, std = self.scale()
        return (x - mean) / std


class TeamLearner(nn.Module):
    """The shared actor and critic of one team, its normalisers and its optimiser.

    Args:
        config: The run.
        env: The game.
        team: The team.
        gen: Generator of the initial weights.
    """

    def __init__(self, config: PPOConfig, env: ODGConfig, team: Team, gen: torch.Generator) -> None:
        super().__init__()
        rows = team_rows(env, team)
        self.team, self.rows, self.n = team, rows, rows.stop - rows.start
        self.centralised = config.algorithm == "mappo"
        self.agent_id = config.agent_id
        n_id = self.n if self.agent_id else 0
        h = list(config.hidden)
        self.obs_norm = RunningNorm(env.obs_dim)
        self.actor = mlp([env.obs_dim + n_id, *h, 2], 0.01, gen)
        self.log_std = nn.Parameter(torch.full((2,), float(config.init_log_std)))
        critic_in = env.state_dim + self.n if self.centralised else env.obs_dim + n_id
        self.state_norm = RunningNorm(env.state_dim)
        self.critic = mlp([critic_in, *h, 1], 1.0, gen)
        self.optim = torch.optim.Adam(self.parameters(), lr=config.lr, eps=1e-5)

    def features(self, obs: Tensor, agent: Tensor | None = None) -> Tensor:
        """The normalised observation, followed with ``agent_id`` by the one-hot of the agent's index.

        Args:
            obs: ``(..., n, obs_dim)`` (the whole team, in order) or, with ``agent``, ``(M, obs_dim)``.
            agent: ``(M,)`` indices in the team of flat rows.
        """
        x = self.obs_norm(obs)
        if not self.agent_id:
            return x
        if agent is None:
            ident = torch.eye(self.n).expand(*x.shape[:-1], self.n)
        else:
            ident = torch.nn.functional.one_hot(agent, self.n).float()
        return torch.cat([x, ident], -1)

    def mean(self, obs: Tensor, agent: Tensor | None = None) -> Tensor:
        """The Gaussian's mean (pre-clip action), ``(..., 2)`` (``agent``: see :meth:`features`)."""
        return self.actor(self.features(obs, agent))  # type: ignore[no-any-return]

    def value(self, obs: Tensor, state: Tensor) -> Tensor:
        """Values ``(..., n)`` of ``obs`` ``(..., n, obs_dim)`` (IPPO) or ``state`` ``(..., state_dim)`` (MAPPO)."""
        if not self.centralised:
            return self.critic(self.features(obs)).squeeze(-1)  # type: ignore[no-any-return]
        s = self.state_norm(state)
        s = s.unsqueeze(-2).expand(*s.shape[:-1], self.n, s.shape[-1])
        ident = torch.eye(self.n).expand(*s.shape[:-1], self.n)
        return self.critic(torch.cat([s, ident], -1)).squeeze(-1)  # type: ignore[no-any-return]

    def log_prob(self, mean: Tensor, action: Tensor) -> Tensor:
        std = self.log_std.exp()
        z = (action - mean) / std
        return (-0.5 * z**2 - self.log_std - 0.5 * math.log(2 * math.pi)).sum(-1)

    def entropy(self) -> Tensor:
        return (self.log_std + 0.5 * math.log(2 * math.pi * math.e)).sum()

    def snapshot(self) -> dict[str, Tensor]:
        """The deterministic actor (weights and observation normaliser), for the pool."""
        out = {f"actor.{k}": v.detach().clone() for k, v in self.actor.state_dict().items()}
        out.update({f"obs_norm.{k}": v.detach().clone() for k, v in self.obs_norm.state_dict().items()})
        return out

    def learner_state(self) -> dict[str, Any]:
        return {
            "model": {k: v.clone() for k, v in self.state_dict().items()},
            "optim": self.optim.state_dict(),
        }

    def load_learner_state(self, state: dict[str, Any]) -> None:
        self.load_state_dict(state["model"])
        self.optim.load_state_dict(state["optim"])


def fold_actor(snapshot: dict[str, Tensor], hidden: Sequence[int]) -> list[tuple[NDArray[Any], NDArray[Any]]]:
    """An actor snapshot as plain MLP layers, the observation normalisation folded into the first.

    ``W ((x - mu) / sigma) + b = (W / sigma) x + (b - W (mu / sigma))``; the agent-index columns of an
    ``agent_id`` actor (after the observation's) are not normalised and stay as they are.
    """
    n_lin = len(hidden) + 1
    layers = []
    for i in range(n_lin):
        w = snapshot[f"actor.{2 * i}.weight"].double().numpy()
        b = snapshot[f"actor.{2 * i}.bias"].double().numpy()
        layers.append((w, b))
    mean = snapshot["obs_norm.mean"].double().numpy()
    std = np.maximum(np.sqrt(snapshot["obs_norm.var"].double().numpy() + 1e-8), 1e-4)
    w0, b0 = layers[0]
    d = mean.shape[0]
    wo = w0[:, :d]
    layers[0] = (np.concatenate([wo / std, w0[:, d:]], axis=1), b0 - wo @ (mean / std))
    return [(w.astype(np.float32), b.astype(np.float32)) for w, b in layers]


def snapshot_policy(
    snapshot: dict[str, Tensor],
    hidden: Sequence[int],
    team: Team,
    env: ODGConfig,
    meta: dict[str, Any],
    agent_id: bool = False,
    residual: bool = False,
) -> MLPPolicy:
    """The deterministic policy ``clip(mean(obs), -1, 1)`` of an actor snapshot, pure numpy.

    An ``agent_id`` actor becomes a ``per_agent`` policy of the weights format: agent ``j``'s first layer
    is the observation columns with the bias ``b_0 + W_0[:, obs_dim + j]`` (the one-hot's column), its
    other layers the shared ones, so the file needs no agent-index input. A ``residual`` actor becomes a
    ``residual="scripted"`` policy: ``clip(scripted(obs) + mean(obs), -1, 1)``.
    """
    layers = fold_actor(snapshot, hidden)
    base = "scripted" if residual else None
    if not agent_id:
        return MLPPolicy(layers, "tanh", team, env, meta, residual=base)
    rows = team_rows(env, team)
    n, d = rows.stop - rows.start, env.obs_dim
    w0, b0 = layers[0]
    per = [(np.stack([w0[:, :d]] * n), np.stack([b0 + w0[:, d + j] for j in range(n)]))]
    per += [(np.stack([w] * n), np.stack([b] * n)) for w, b in layers[1:]]
    return MLPPolicy(per, "tanh", team, env, meta, per_agent=True, residual=base)


# ---------------------------------------------------------------------------------------------- loss
def ppo_loss(
    learner: TeamLearner, mb: dict[str, Tensor], config: PPOConfig
) -> tuple[Tensor, dict[str, float]]:
    """The clipped PPO loss of a minibatch of agent slots, masked.

    Args:
        learner: The team's networks.
        mb: ``obs`` ``(M, obs_dim)``, ``state`` ``(M, state_dim)``, ``agent`` ``(M,)`` (index in the team),
            ``base`` ``(M, 2)`` (only for a residual actor: the scripted action it adds to), ``action``
            ``(M, 2)``, ``logp``, ``adv``, ``ret`` and ``mask`` ``(M,)``. Rows with ``mask``
            false (frozen agents, or worlds where the team did not learn) contribute nothing, not even
            through the advantage normalisation: their inputs get exactly zero gradient.
        config: Coefficients.

    Returns:
        The loss and its parts (floats, means over the live rows).
    """
    m = mb["mask"]
    n_live = m.sum().clamp_min(1)

    def mmean(x: Tensor) -> Tensor:
        return torch.where(m, x, 0.0).sum() / n_live

    obs = torch.where(m[:, None], mb["obs"], 0.0)  # dead rows' inputs never reach the loss
    mean = learner.mean(obs, mb["agent"])
    if "base" in mb:  # a residual actor's scripted action
        mean = mean + mb["base"]
    logp = learner.log_prob(mean, torch.where(m[:, None], mb["action"], 0.0))
    log_ratio = torch.where(m, logp - mb["logp"], 0.0)
    ratio = log_ratio.exp()
    adv = torch.where(m, mb["adv"], 0.0)
    a_mean = mmean(adv)
    a_std = torch.sqrt(mmean((adv - a_mean) ** 2) + 1e-8)
    adv = (adv - a_mean) / a_std
    pg = torch.maximum(-adv * ratio, -adv * ratio.clamp(1 - config.clip, 1 + config.clip))
    if learner.centralised:
        state = torch.where(m[:, None], mb["state"], 0.0)
        s = learner.state_norm(state)
        ident = torch.nn.functional.one_hot(mb["agent"], learner.n).float()
        value = learner.critic(torch.cat([s, ident], -1)).squeeze(-1)
    else:
        value = learner.critic(learner.features(obs, mb["agent"])).squeeze(-1)
    v_loss = 0.5 * mmean((value - torch.where(m, mb["ret"], 0.0)) ** 2)
    p_loss = mmean(pg)
    entropy = learner.entropy()
    loss = p_loss + config.vf_coef * v_loss - config.ent_coef * entropy
    with torch.no_grad():
        info = {
            "policy_loss": float(p_loss),
            "value_loss": float(v_loss),
            "entropy": float(entropy),
            "approx_kl": float(mmean((ratio - 1) - log_ratio)),
            "clip_frac": float(mmean(((ratio - 1).abs() > config.clip).float())),
        }
    return loss, info


def gae(
    rewards: Tensor, values: Tensor, dones: Tensor, last_value: Tensor, gamma: float, lam: float
) -> tuple[Tensor, Tensor]:
    """GAE advantages and returns of ``(T, ...)`` rewards, values and dones (the step ended the slot)."""
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(last_value)
    for t in range(rewards.shape[0] - 1, -1, -1):
        nxt = last_value if t == rewards.shape[0] - 1 else values[t + 1]
        live = 1.0 - dones[t].float()
        delta = rewards[t] + gamma * nxt * live - values[t]
        last = delta + gamma * lam * live * last
        adv[t] = last
    return adv, adv + values


# ---------------------------------------------------------------------------------------------- the loop
class RandomOpponent:
    """Uniform actions in ``[-1, 1]^2`` from a generator the run owns (saved in its checkpoint)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        return self.rng.uniform(-1.0, 1.0, size=(*obs.shape[:2], 2)).astype(np.float32)


class _Run:
    """The mutable state of one training run (everything the checkpoint holds)."""

    def __init__(self, config: PPOConfig) -> None:
        self.config = config
        self.env = config.env_config()
        s = seeds(config.seed, config.num_worlds)
        self.rng = s.learner
        self.gen = torch.Generator().manual_seed(s.torch)
        self.learners: dict[Team, TeamLearner] = {
            t: TeamLearner(config, self.env, t, self.gen) for t in config.learners
        }
        self.sim = BatchedODG(self.env, config.num_worlds)
        self.sim.reset(seed=s.worlds)
        self.opponent: Policy | None = None
        if config.team != "both":
            other: Team = "defender" if config.team == "attacker" else "attacker"
            self.opp_team: Team = other
            self.opponent = (
                RandomOpponent(self.rng)
                if config.opponent == "random"
                else resolve_policy(config.opponent, self.env, other, who="opponent")
            )
        self.base: dict[Team, Policy] = {}
        if config.residual:
            from odg_env.eval.scripted import scripted_policy

            self.base = {t: scripted_policy(self.env, t) for t in config.learners}
        self.pool: dict[Team, list[dict[str, Tensor]]] = {t: [] for t in config.learners}
        self.iteration = self.env_steps = self.episodes = 0
        self.wall_s = 0.0
        self.bc: dict[str, Any] = {}
        b = config.num_worlds
        self.ep_ret = np.zeros(
            (b, 2)
        )  # per-agent team returns of the running episodes (defenders, attackers)

    def state(self, complete: bool, summary: dict[str, Any]) -> dict[str, Any]:
        return {
            "config": self.config.to_dict(),
            "episode": self.episodes,
            "complete": complete,
            "summary": summary,
            "sim": sim_state(self.sim),
            "accum": {"ep_ret": torch.from_numpy(self.ep_ret.copy())},
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "wall_s": self.wall_s,
            "bc": self.bc,
            "learners": {t: lr.learner_state() for t, lr in self.learners.items()},
            "pool": self.pool,
            "rng": self.rng.bit_generator.state,
            "torch_gen": self.gen.get_state(),
        }

    def load(self, ck: dict[str, Any]) -> None:
        restore_sim(self.sim, ck)
        self.ep_ret = ck["accum"]["ep_ret"].numpy().copy()
        self.iteration, self.env_steps, self.episodes = ck["iteration"], ck["env_steps"], ck["episode"]
        self.wall_s = float(ck["wall_s"])
        self.bc = dict(ck.get("bc", {}))
        for t, lr in self.learners.items():
            lr.load_learner_state(ck["learners"][t])
        self.pool = {t: list(ck["pool"].get(t, [])) for t in self.config.learners}
        self.rng.bit_generator.state = ck["rng"]
        self.gen.set_state(ck["torch_gen"])


def _snapshot_act(
    snap: dict[str, Tensor], hidden: Sequence[int], obs: Tensor, agent_id: bool = False
) -> Tensor:
    """The deterministic action of a pool snapshot (torch, same maths as the exported policy)."""
    mean, std = snap["obs_norm.mean"].float(), torch.sqrt(snap["obs_norm.var"] + 1e-8).clamp_min(1e-4).float()
    h = (obs - mean) / std
    if agent_id:
        n = obs.shape[-2]
        h = torch.cat([h, torch.eye(n).expand(*h.shape[:-1], n)], -1)
    n_lin = len(hidden) + 1
    for i in range(n_lin):
        h = h @ snap[f"actor.{2 * i}.weight"].T + snap[f"actor.{2 * i}.bias"]
        if i < n_lin - 1:
            h = torch.tanh(h)
    return h.clamp(-1.0, 1.0)


def behaviour_clone(run: _Run) -> dict[str, Any]:
    """Imitate the learners' scripted policies for ``bc_steps`` environment steps (see the module doc).

    Runs on worlds of its own (seeded from the run seed), so the training worlds start where they would
    without it. Returns the cloning record: steps, wall time and the final squared error per team.
    """
    from odg_env.eval.scripted import scripted_policy

    cfg, env = run.config, run.env
    b, steps = cfg.num_worlds, cfg.rollout_steps
    t0 = time.perf_counter()
    world_seeds = [int(x) for x in np.random.SeedSequence([cfg.seed, 0xBC]).generate_state(b)]
    sim = BatchedODG(env, b)
    sim.reset(seed=world_seeds)
    teachers = {t: scripted_policy(env, t) for t in run.learners}
    opponent: Policy | None = run.opponent
    if cfg.team == "both":
        opponent = None
    optims = {t: torch.optim.Adam(lr.parameters(), lr=cfg.bc_lr, eps=1e-5) for t, lr in run.learners.items()}
    chunks = -(-cfg.bc_steps // (b * steps))
    done_steps = 0
    errors: dict[str, float] = {}
    for chunk in range(chunks):
        dagger = chunk >= chunks // 2  # the second half: the learner acts, the script labels
        buf: dict[str, dict[str, list[Tensor]]] = {t: {} for t in run.learners}
        for _ in range(steps):
            obs_np = np.asarray(sim.observe())
            obs = torch.from_numpy(obs_np)
            alive = torch.from_numpy(np.asarray(sim.alive).copy())
            actions = torch.zeros(b, env.n_agents, 2)
            for t, lr in run.learners.items():
                o = obs[:, lr.rows]
                target = torch.from_numpy(np.asarray(teachers[t].act(obs_np[:, lr.rows]), dtype=np.float32))
                if dagger:
                    with torch.no_grad():
                        act = lr.mean(o).clamp(-1.0, 1.0)
                else:
                    act = target
                actions[:, lr.rows] = torch.where(alive[:, lr.rows, None], act, 0.0)
                with torch.no_grad():
                    value = lr.value(o, torch.zeros(b, 0))
                for name, v in (
                    ("obs", o),
                    ("target", target),
                    ("mask", alive[:, lr.rows]),
                    ("value", value),
                ):
                    buf[t].setdefault(name, []).append(v)
            if opponent is not None:
                rows = team_rows(env, run.opp_team)
                opp = opponent.act(obs_np[:, rows])
                actions[:, rows] = torch.from_numpy(check_policy_output(opp, (b, rows.stop - rows.start, 2)))
            out = sim.step(actions.numpy().astype(np.float64))
            rew = np.asarray(out.rewards)
            ended = np.asarray(out.outcome) != 0
            slot_done = torch.from_numpy(
                np.asarray(out.terminated) | np.asarray(out.truncated) | ended[:, None]
            )
            for t, lr in run.learners.items():
                buf[t].setdefault("reward", []).append(
                    torch.from_numpy(rew[:, lr.rows]).float() * cfg.reward_scale
                )
                buf[t].setdefault("done", []).append(slot_done[:, lr.rows])
            if ended.any():
                sim.reset(mask=ended)
            done_steps += b
        obs_after = torch.from_numpy(np.asarray(sim.observe()))
        for t, lr in run.learners.items():
            data = {k: torch.stack(v) for k, v in buf[t].items()}
            with torch.no_grad():
                last_value = lr.value(obs_after[:, lr.rows], torch.zeros(b, 0))
            _, ret = gae(data["reward"], data["value"], data["done"], last_value, cfg.gamma, cfg.gae_lambda)
            n = lr.n
            flat_obs = data["obs"].reshape(-1, env.obs_dim)
            mask = data["mask"].reshape(-1)
            lr.obs_norm.update(flat_obs[mask])
            flat = {
                "obs": flat_obs,
                "agent": torch.arange(n).expand(steps, b, n).reshape(-1),
                "target": data["target"].reshape(-1, 2),
                "ret": ret.reshape(-1),
                "mask": mask,
            }
            total = mask.shape[0]
            size = -(-total // cfg.minibatches)
            errs = []
            for _ in range(cfg.epochs):
                perm = torch.randperm(total, generator=run.gen)
                for start in range(0, total, size):
                    mb = {k: v[perm[start : start + size]] for k, v in flat.items()}
                    m = mb["mask"]
                    live = m.sum().clamp_min(1)
                    err = torch.where(m, ((lr.mean(mb["obs"], mb["agent"]) - mb["target"]) ** 2).sum(-1), 0.0)
                    a_loss = err.sum() / live
                    loss = a_loss
                    if not lr.centralised:
                        v = lr.critic(lr.features(mb["obs"], mb["agent"])).squeeze(-1)
                        loss = loss + cfg.vf_coef * 0.5 * (
                            torch.where(m, (v - mb["ret"]) ** 2, 0.0).sum() / live
                        )
                    optims[t].zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(lr.parameters(), cfg.max_grad_norm)
                    optims[t].step()
                    errs.append(float(a_loss.detach()))
            errors[t] = float(np.mean(errs[-cfg.minibatches :]))
    return {
        "env_steps": done_steps,
        "chunks": chunks,
        "wall_s": round(time.perf_counter() - t0, 3),
        "final_squared_error": errors,
    }


def _iterate(run: _Run) -> dict[str, Any]:
    """One iteration: a rollout in every world, then the PPO update of every learner. Returns the record."""
    cfg, env, sim = run.config, run.env, run.sim
    b, steps, nd = cfg.num_worlds, cfg.rollout_steps, env.n_defenders
    # Which worlds put a learner against a pool snapshot this iteration (team -> world mask, snapshot).
    frozen: dict[str, tuple[NDArray[np.bool_], dict[str, Tensor] | None]] = {
        t: (np.zeros(b, dtype=bool), None) for t in cfg.learners
    }
    if cfg.opponent == "pool" and all(run.pool[t] for t in cfg.learners):
        u = run.rng.random(b)
        half = cfg.pool_share / 2
        plays: tuple[tuple[Team, NDArray[np.bool_]], ...] = (
            ("attacker", u < half),
            ("defender", (u >= half) & (u < 2 * half)),
        )
        for other, sel in plays:  # the other team is frozen in the worlds where one learner plays alone
            k = int(run.rng.integers(len(run.pool[other])))
            frozen[other] = (sel, run.pool[other][k])
    buf: dict[str, dict[str, list[Tensor]]] = {t: {} for t in cfg.learners}
    finished: list[tuple[int, float, float]] = []
    for _ in range(steps):
        obs = torch.from_numpy(np.asarray(sim.observe()))
        alive = torch.from_numpy(np.asarray(sim.alive).copy())
        state = torch.from_numpy(np.asarray(sim.state())) if cfg.algorithm == "mappo" else torch.zeros(b, 0)
        actions = torch.zeros(b, env.n_agents, 2)
        for t, lr in run.learners.items():
            o = obs[:, lr.rows]
            mask = alive[:, lr.rows] & torch.from_numpy(~frozen[t][0])[:, None]
            base = (
                torch.from_numpy(np.asarray(run.base[t].act(o.numpy()), dtype=np.float32))
                if t in run.base
                else None
            )
            with torch.no_grad():
                mean = lr.mean(o) if base is None else lr.mean(o) + base
                value = lr.value(o, state)
                noise = torch.randn(mean.shape, generator=run.gen)
                act = mean + lr.log_std.exp() * noise
                logp = lr.log_prob(mean, act)
            act = torch.where(alive[:, lr.rows, None], act, 0.0)
            sel, snap = frozen[t]
            if snap is not None and sel.any():
                idx = torch.from_numpy(np.flatnonzero(sel))
                act[idx] = torch.where(
                    alive[idx][:, lr.rows, None], _snapshot_act(snap, cfg.hidden, o[idx], cfg.agent_id), 0.0
                )
            actions[:, lr.rows] = act
            for name, v in (("obs", o), ("state", state), ("action", act), ("logp", logp), ("value", value),
                         ("mask", mask)):  # fmt: skip
                buf[t].setdefault(name, []).append(v)
            if base is not None:
                buf[t].setdefault("base", []).append(base)
        if run.opponent is not None:
            rows = team_rows(env, run.opp_team)
            n_opp = rows.stop - rows.start
            opp = run.opponent.act(obs[:, rows].numpy())
            actions[:, rows] = torch.from_numpy(check_policy_output(opp, (b, n_opp, 2), "opponent"))
        out = sim.step(actions.numpy().astype(np.float64))
        rew = np.asarray(out.rewards)
        ended = np.asarray(out.outcome) != 0
        run.ep_ret[:, 0] += rew[:, :nd].sum(1) / nd
        run.ep_ret[:, 1] += rew[:, nd:].sum(1) / (env.n_agents - nd)
        slot_done = torch.from_numpy(np.asarray(out.terminated) | np.asarray(out.truncated) | ended[:, None])
        for t, lr in run.learners.items():
            buf[t].setdefault("reward", []).append(
                torch.from_numpy(rew[:, lr.rows]).float() * cfg.reward_scale
            )
            buf[t].setdefault("done", []).append(slot_done[:, lr.rows])
        for w in np.flatnonzero(ended).tolist():
            finished.append((int(out.outcome[w]), float(run.ep_ret[w, 0]), float(run.ep_ret[w, 1])))
        if ended.any():
            run.ep_ret[ended] = 0.0
            sim.reset(mask=ended)
        run.env_steps += b
    run.episodes += len(finished)
    # The update.
    obs = torch.from_numpy(np.asarray(sim.observe()))
    state = torch.from_numpy(np.asarray(sim.state())) if cfg.algorithm == "mappo" else torch.zeros(b, 0)
    frac = 1.0 - run.iteration / cfg.iterations if cfg.anneal_lr else 1.0
    record: dict[str, Any] = {}
    for t, lr in run.learners.items():
        data = {k: torch.stack(v) for k, v in buf[t].items()}
        with torch.no_grad():
            last_value = lr.value(obs[:, lr.rows], state)
        adv, ret = gae(data["reward"], data["value"], data["done"], last_value, cfg.gamma, cfg.gae_lambda)
        n, sdim = lr.n, data["state"].shape[-1]
        flat = {
            "obs": data["obs"].reshape(-1, env.obs_dim),
            "state": data["state"].unsqueeze(2).expand(steps, b, n, -1).reshape(steps * b * n, sdim),
            "agent": torch.arange(n).expand(steps, b, n).reshape(-1),
            "action": data["action"].reshape(-1, 2),
            "logp": data["logp"].reshape(-1),
            "adv": adv.reshape(-1),
            "ret": ret.reshape(-1),
            "mask": data["mask"].reshape(-1),
        }
        if "base" in data:  # a residual actor's scripted actions
            flat["base"] = data["base"].reshape(-1, 2)
        for g in lr.optim.param_groups:
            g["lr"] = frac * cfg.lr
        total = flat["mask"].shape[0]
        size = -(-total // cfg.minibatches)
        infos: list[dict[str, float]] = []
        for _ in range(cfg.epochs):
            perm = torch.randperm(total, generator=run.gen)
            for start in range(0, total, size):
                mb = {k: v[perm[start : start + size]] for k, v in flat.items()}
                loss, info = ppo_loss(lr, mb, cfg)
                lr.optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(lr.parameters(), cfg.max_grad_norm)
                lr.optim.step()
                infos.append(info)
        live = flat["mask"]
        lr.obs_norm.update(flat["obs"][live])
        if lr.centralised:
            lr.state_norm.update(data["state"].reshape(steps * b, sdim))
        for field in LOSS_FIELDS[:-1]:
            record[f"{t}_{field}"] = float(np.mean([i[field] for i in infos]))
        record[f"{t}_std"] = float(lr.log_std.detach().exp().mean())
    run.iteration += 1
    if cfg.opponent == "pool" and (run.iteration % cfg.pool_every == 0 or run.iteration == 1):
        for t, lr in run.learners.items():
            run.pool[t].append(lr.snapshot())
            if len(run.pool[t]) > cfg.pool_size:
                del run.pool[t][1]  # keep the first snapshot (the weakest) and the latest ones
    outcomes = np.array([f[0] for f in finished], dtype=np.int64)
    count = max(len(finished), 1)
    return {
        "iteration": run.iteration,
        "env_steps": run.env_steps,
        "wall_s": round(run.wall_s, 3),
        "episodes": len(finished),
        "attackers_win": float((outcomes == ATTACKERS_WIN).sum() / count),
        "defenders_win": float((outcomes == DEFENDERS_WIN).sum() / count),
        "attacker_return": float(np.mean([f[2] for f in finished])) if finished else float("nan"),
        "defender_return": float(np.mean([f[1] for f in finished])) if finished else float("nan"),
        "pool_size": min((len(p) for p in run.pool.values()), default=0),
        **record,
    }


def write_csv(run_dir: RunDir, path: Path) -> None:
    """``progress.csv``: the iteration records of ``log.jsonl`` as CSV (atomically)."""
    recs = read_log(run_dir.log) if run_dir.log.exists() else []
    keys: list[str] = []
    for r in recs:
        keys += [k for k in r if k not in keys]
    text = io.StringIO()
    w = csv.DictWriter(text, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    w.writerows(recs)
    atomic_write_text(path, text.getvalue())


def _tensorboard(out: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as err:
        raise ValueError(
            f"--tensorboard needs the tensorboard package (pip install tensorboard): {err}"
        ) from None
    return SummaryWriter(str(out))


def train(
    config: PPOConfig, resume: bool = True, *, progress: bool = False, stop_after: int | None = None
) -> dict[str, Any]:
    """Train the run of ``config`` in ``config.out_dir`` (continuing its checkpoint when ``resume``).

    The run folder is locked for the whole call (:meth:`fa_maddpg.common.run_dir.RunDir.lock`: a second
    trainer on it fails at once, naming the holder's pid), and what a killed run left is cleaned first.
    See :func:`_train` for the arguments.
    """
    with RunDir(config.out_dir).lock():
        return _train(config, resume, progress=progress, stop_after=stop_after)


def _train(
    config: PPOConfig, resume: bool = True, *, progress: bool = False, stop_after: int | None = None
) -> dict[str, Any]:
    """Train the run of ``config`` in ``config.out_dir`` (continuing its checkpoint when ``resume``).

    Args:
        config: The run.
        resume: Continue from the run directory's checkpoint if there is one (else start afresh).
        progress: Show a tqdm progress bar.
        stop_after: Stop (with a checkpoint) after this many iterations in this call, for time-boxed jobs;
            the run is then incomplete and continues when called again.

    Returns:
        The summary (also ``summary.json`` once complete): steps, wall time, episodes and the evaluation.
        An interrupted call (``stop_after``) returns ``{"complete": False, ...}``.
    """
    torch.set_num_threads(config.threads or os.cpu_count() or 1)
    run_dir = RunDir(config.out_dir).create()
    run = _Run(config)
    if resume and run_dir.can_resume():
        found = open_checkpoint(run_dir.path)  # verifies the manifest
        ck = found.state()
        # (A checkpoint written before a field existed holds its default: compare it with that.)
        saved = PPOConfig.from_dict(ck["config"]).to_dict()
        check_same_config(saved, config.to_dict(), found.path, RESUMABLE_CHANGES)
        if ck["complete"] and ck["iteration"] >= config.iterations:
            return dict(ck["summary"])
        run.load(ck)
        found.restore_log(run_dir.log, run.iteration)  # the log as it was at the checkpoint
    else:
        run_dir.start_fresh()
        if config.bc_steps:
            run.bc = behaviour_clone(run)
    run_dir.write_config(config.to_dict())
    csv_path = run_dir.path / "progress.csv"
    writer = _tensorboard(run_dir.path / "tb") if config.tensorboard else None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=config.iterations,
            initial=run.iteration,
            unit="it",
            desc=f"{config.algorithm} {config.team}",
        )
    done_here = 0
    try:
        with EpisodeLog(run_dir.log) as log:
            while run.iteration < config.iterations and (stop_after is None or done_here < stop_after):
                t0 = time.perf_counter()
                record = _iterate(run)
                run.wall_s += time.perf_counter() - t0
                record["wall_s"] = round(run.wall_s, 3)
                log.write(record)
                done_here += 1
                if writer is not None:
                    for k, v in record.items():
                        if k != "iteration" and isinstance(v, float) and math.isfinite(v):
                            writer.add_scalar(k, v, run.env_steps)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(
                        att_win=f"{record['attackers_win']:.2f}", def_win=f"{record['defenders_win']:.2f}"
                    )
                last = run.iteration >= config.iterations or (
                    stop_after is not None and done_here >= stop_after
                )
                if run.iteration % config.checkpoint_every == 0 or last:
                    log.sync()
                    save_checkpoint(run_dir, run.state(False, {}))
                    write_csv(run_dir, csv_path)
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
    if run.iteration < config.iterations:
        return {"complete": False, "iteration": run.iteration, "env_steps": run.env_steps}
    summary = _finish(run, run_dir)
    save_checkpoint(run_dir, run.state(True, summary))
    run_dir.write_summary(summary)
    return summary


def _meta(run: _Run, team: Team) -> dict[str, Any]:
    c = run.config
    return {"trainer": "odg_baselines.ppo", "algorithm": c.algorithm, "team_trained": c.team,
            "opponent": c.opponent, "seed": c.seed, "env_steps": run.env_steps, "scenario": c.scenario,
            **({"residual": "scripted"} if c.residual else {})}  # fmt: skip


def _finish(run: _Run, run_dir: RunDir) -> dict[str, Any]:
    """Export the actors and the pool, evaluate against the scripted anchors; the summary."""
    from odg_env.eval.runner import evaluate

    cfg, env = run.config, run.env
    exported = {}
    policies: dict[str, MLPPolicy] = {}
    for t, lr in run.learners.items():
        pol = snapshot_policy(lr.snapshot(), cfg.hidden, t, env, _meta(run, t), cfg.agent_id, cfg.residual)
        policies[t] = pol
        exported[t] = str(pol.save(run_dir.path / f"{t}.npz"))
    for t, snaps in run.pool.items():
        for k, snap in enumerate(snaps):
            snapshot_policy(snap, cfg.hidden, t, env, {**_meta(run, t), "pool_index": k}, cfg.agent_id).save(
                run_dir.path / "pool" / f"{t}_{k:03d}.npz"
            )
    evaluation: dict[str, Any] = {}
    if cfg.eval_episodes:
        seed = 10_000 + cfg.seed
        for team, pol in policies.items():
            pair = ("scripted", pol) if team == "attacker" else (pol, "scripted")
            res = evaluate(pair[0], pair[1], env, episodes=cfg.eval_episodes, seed=seed)
            evaluation[f"{team}_vs_scripted"] = _brief(res)
        ref = evaluate("scripted", "scripted", env, episodes=cfg.eval_episodes, seed=seed)
        evaluation["scripted_vs_scripted"] = _brief(ref)
        if len(policies) == 2:
            evaluation["learned_vs_learned"] = _brief(
                evaluate(
                    policies["defender"], policies["attacker"], env, episodes=cfg.eval_episodes, seed=seed
                )
            )
    return {
        "complete": True,
        "iterations": run.iteration,
        "env_steps": run.env_steps,
        "episodes": run.episodes,
        "wall_s": round(run.wall_s, 3),
        "threads": torch.get_num_threads(),
        "weights": exported,
        **({"bc": run.bc} if run.bc else {}),
        "evaluation": evaluation,
    }


def _brief(res: Any) -> dict[str, Any]:
    a, d = res.attackers_win_rate, res.defenders_win_rate
    return {
        "episodes": res.episodes,
        "seed": res.seed,
        "attackers_win": [a.mean, a.low, a.high],
        "defenders_win": [d.mean, d.low, d.high],
        "outcomes": res.outcomes,
    }


# ---------------------------------------------------------------------------------------------- machinery
class JointPolicy:
    """Learned teams and a fixed opponent as one ``(B, N, obs_dim) -> (B, N, 2)`` policy."""

    def __init__(self, env: ODGConfig, parts: dict[str, Policy]) -> None:
        self.env, self.parts = env, parts

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        out = np.zeros((*obs.shape[:2], 2), dtype=np.float32)
        for t, pol in self.parts.items():
            rows = team_rows(self.env, t)  # type: ignore[arg-type]
            out[:, rows] = pol.act(obs[:, rows])
        return out


def load_policy(path: str | os.PathLike[str], team: str) -> Policy:
    """A trained team (``"defender"``, ``"attacker"``) of a run directory, or ``"all"`` agents (the learned
    teams with the run's opponent); deterministic, pure numpy."""
    ck = load_checkpoint(path)
    cfg = PPOConfig.from_dict(ck["config"])
    env = cfg.env_config()
    parts: dict[str, Policy] = {}
    for t in cfg.learners:
        lr = TeamLearner(cfg, env, t, torch.Generator().manual_seed(0))
        lr.load_learner_state(ck["learners"][t])
        parts[t] = snapshot_policy(
            lr.snapshot(), cfg.hidden, t, env, {"seed": cfg.seed}, cfg.agent_id, cfg.residual
        )
    if team in parts:
        return parts[team]
    if team != "all":
        raise ValueError(f"run {path} trained {list(parts)}; asked for {team!r}")
    if cfg.team != "both":
        other: Team = "defender" if cfg.team == "attacker" else "attacker"
        opp = "random" if cfg.opponent == "random" else cfg.opponent
        parts[other] = resolve_policy(opp, env, other, seed=cfg.seed, who="opponent")
    return JointPolicy(env, parts)


def export_policy(path: str | os.PathLike[str]) -> Path:
    """Write ``policy.npz`` (the first learned team's actor; ``<team>.npz`` for each); returns its path."""
    run = RunDir(path)
    ck = load_checkpoint(path)
    cfg = PPOConfig.from_dict(ck["config"])
    first = None
    for t in cfg.learners:
        pol = load_policy(path, t)
        assert isinstance(pol, MLPPolicy)
        pol.save(run.path / f"{t}.npz")
        first = first or pol
    assert first is not None
    first.save(run.policy)
    return run.policy


TRAINER: Trainer[PPOConfig] = Trainer(
    name="odg_baselines.ppo",
    algorithms=ALGORITHMS,
    config_from_dict=PPOConfig.from_dict,
    train=train,
    load_policy=load_policy,
    export_policy=export_policy,
)


# ---------------------------------------------------------------------------------------------- command line
class _Parser(OneLineParser):
    name = "odg-baselines train"


def _team(text: str) -> str:
    t = text.rstrip("s") if text in ("attackers", "defenders") else text
    if t not in TEAM_CHOICES:
        raise argparse.ArgumentTypeError(f"must be attacker(s), defender(s) or both, got {text!r}")
    return t


def build_parser() -> argparse.ArgumentParser:
    d = PPOConfig()
    p = _Parser(
        prog="odg-baselines train",
        description="Train parameter-shared IPPO or MAPPO on the batched ODG (odg_baselines.ppo).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--algo",
        default=d.algorithm,
        choices=ALGORITHMS,
        help="ippo: critic on the observation; mappo: on the state",
    )
    p.add_argument("--team", default=d.team, type=_team, help="attacker(s), defender(s) or both")
    p.add_argument("--opponent", default=d.opponent,
                   help="scripted, random, zero, a .npz or module:attr (one team); learn or pool (--team both)")  # fmt: skip
    p.add_argument("--preset", default=d.scenario, choices=sorted(PRESETS))
    p.add_argument("--seed", type=int_range(0), default=d.seed)
    p.add_argument(
        "--total-steps", type=int_range(1), default=d.total_steps, help="environment (world) steps"
    )
    p.add_argument("--num-worlds", type=int_range(1, 65536), default=d.num_worlds)
    p.add_argument("--rollout-steps", type=int_range(1), default=d.rollout_steps)
    p.add_argument("--epochs", type=int_range(1), default=d.epochs)
    p.add_argument("--minibatches", type=int_range(1), default=d.minibatches)
    p.add_argument("--lr", type=float_range(0.0, 1.0), default=d.lr)
    p.add_argument("--no-anneal-lr", action="store_true", help="keep the learning rate constant")
    p.add_argument("--gamma", type=float_range(0.0, 1.0), default=d.gamma)
    p.add_argument("--gae-lambda", type=float_range(0.0, 1.0), default=d.gae_lambda)
    p.add_argument("--clip", type=float_range(0.0, 10.0), default=d.clip)
    p.add_argument("--ent-coef", type=float_range(0.0, 1e3), default=d.ent_coef)
    p.add_argument("--vf-coef", type=float_range(0.0, 1e3), default=d.vf_coef)
    p.add_argument("--init-log-std", type=float_range(-10.0, 2.0), default=d.init_log_std)
    p.add_argument("--max-grad-norm", type=float_range(0.0, 1e6), default=d.max_grad_norm)
    p.add_argument("--hidden", type=int_range(1, 4096), nargs="+", default=list(d.hidden))
    p.add_argument("--reward-scale", type=float_range(0.0, 1e6), default=d.reward_scale)
    p.add_argument("--crash-mode", default=d.crash_mode, choices=["freeze", "continue"])
    p.add_argument(
        "--pool-every", type=int_range(1), default=d.pool_every, help="iterations between pool snapshots"
    )
    p.add_argument("--pool-size", type=int_range(1), default=d.pool_size)
    p.add_argument("--pool-share", type=float_range(0.0, 1.0), default=d.pool_share,
                   help="share of worlds against pool snapshots")  # fmt: skip
    p.add_argument("--checkpoint-every", type=int_range(1), default=d.checkpoint_every, help="iterations")
    p.add_argument(
        "--eval-episodes", type=int_range(0), default=d.eval_episodes, help="0: no final evaluation"
    )
    p.add_argument("--agent-id", action="store_true",
                   help="give the shared actor (and IPPO critic) the one-hot of the agent's index in its team")  # fmt: skip
    p.add_argument("--bc-steps", type=int_range(0), default=d.bc_steps,
                   help="environment steps of behaviour cloning of the scripted team before PPO")  # fmt: skip
    p.add_argument("--bc-lr", type=float_range(0.0, 1.0), default=d.bc_lr, help="behaviour cloning step size")
    p.add_argument("--residual", action="store_true",
                   help="learn a correction added to the team's scripted action (residual policy learning)")  # fmt: skip
    p.add_argument("--threads", type=int_range(0), default=d.threads, help="torch threads; 0: every core")
    p.add_argument("--tensorboard", action="store_true", help="also write TensorBoard events to OUT/tb")
    p.add_argument("--out", default=None, help="run directory (default runs/<algo>_<team>_<preset>_s<seed>)")
    p.add_argument("--fresh", action="store_true", help="start afresh even if OUT has a checkpoint")
    p.add_argument(
        "--stop-after", type=int_range(1), default=None, help="stop (checkpointed) after N iterations"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``odg-baselines train``: train, print the summary as JSON."""
    args = build_parser().parse_args(argv)
    out = args.out or f"runs/{args.algo}_{args.team}_{args.preset}_s{args.seed}"
    try:
        config = PPOConfig(
            algorithm=args.algo, scenario=args.preset, team=args.team, opponent=args.opponent, seed=args.seed,
            total_steps=args.total_steps, num_worlds=args.num_worlds, rollout_steps=args.rollout_steps,
            epochs=args.epochs, minibatches=args.minibatches, lr=args.lr, anneal_lr=not args.no_anneal_lr,
            gamma=args.gamma, gae_lambda=args.gae_lambda, clip=args.clip, ent_coef=args.ent_coef,
            vf_coef=args.vf_coef, init_log_std=args.init_log_std, max_grad_norm=args.max_grad_norm, hidden=tuple(args.hidden), reward_scale=args.reward_scale,
            crash_mode=args.crash_mode, pool_every=args.pool_every, pool_size=args.pool_size,
            pool_share=args.pool_share, checkpoint_every=args.checkpoint_every,
            eval_episodes=args.eval_episodes, agent_id=args.agent_id, bc_steps=args.bc_steps,
            bc_lr=args.bc_lr, residual=args.residual, threads=args.threads, tensorboard=args.tensorboard, out_dir=out,
        )  # fmt: skip
        summary = train(
            config, resume=not args.fresh, progress=not args.no_progress, stop_after=args.stop_after
        )
    except (ValueError, TypeError, OSError) as err:
        fail("odg-baselines train", str(err))
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
