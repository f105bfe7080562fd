"""The training loop, :func:`train`: one flat loop over environment steps, CleanRL style.

Per vector step of ``num_envs`` worlds (one world is the paper's protocol):

1. every agent acts, ``a_i = clip(mu_i(o_i) + N(0, noise_sigma^2), -1, 1)``, all actors in one call;
2. the batched simulator steps (``crash_mode`` ``"freeze"`` for FA-MADDPG and the masked variant,
   ``"continue"`` for the MADDPG baseline);
3. :func:`fa_maddpg.buffer.storage_rule` decides which transitions are stored (FA-MADDPG: only until the
   first crash of the episode);
4. after every ``update_every`` environment steps, once the buffer holds ``learning_starts``
   transitions, one batched update of every agent's critic, actor and targets;
5. finished worlds are logged and reset.

Logged per episode (``log.jsonl``, one JSON object a line): ``episode`` (1-based), ``reward``, the
paper's "average reward of all normal agents in that episode", defined here as the mean over all ``N``
agents of each agent's summed reward over the steps in which it was alive (a frozen agent gets no reward
after its crash, so its pre-crash return, crash penalty included, is what it contributes; in
``"continue"`` mode every agent is alive throughout); ``defender_reward`` and ``attacker_reward`` (the
same mean within each team); ``outcome``; ``length`` (steps); ``crashes`` (agents frozen);
``intercepts`` (attacker-steps touching a defender, the collision count that ``"continue"`` mode has in
place of crashes); ``stored`` (transitions of the episode put in the replay buffer); ``env_steps`` and ``updates`` so far. Every episode counts, including the parts that
FA-MADDPG does not store.

Checkpoints (:mod:`fa_maddpg.checkpoint`) every ``checkpoint_every`` episodes hold everything the loop
needs, the replay buffer and every RNG state included, so ``train(config, resume=True)`` after an
interruption gives the same result as an uninterrupted run with the same seed (on CPU).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from fa_maddpg import checkpoint as ckpt
from fa_maddpg.buffer import ReplayBuffer, insert_step
from fa_maddpg.config import TrainConfig
from fa_maddpg.maddpg import MADDPG, TensorBatch, update
from odg_env import OUTCOMES, BatchedODG

LOG = "log.jsonl"
CONFIG = "config.json"
SUMMARY = "summary.json"


def seeds(seed: int, num_envs: int) -> tuple[int, np.random.Generator, list[int]]:
    """Independent streams from one seed: torch init seed, the learner's generator, the world seeds."""
    s_torch, s_learner, s_env = np.random.SeedSequence(seed).spawn(3)
    torch_seed = int(s_torch.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    world_seeds = [int(s) for s in s_env.generate_state(num_envs, dtype=np.uint32)]
    return torch_seed, np.random.default_rng(s_learner), world_seeds


def make_learner(config: TrainConfig, torch_seed: int) -> tuple[MADDPG, torch.Generator]:
    env_cfg = config.env_config()
    gen = torch.Generator().manual_seed(torch_seed)
    learner = MADDPG.create(
        env_cfg.n_agents,
        env_cfg.obs_dim,
        config.hidden,
        config.layers,
        config.lr_actor,
        config.lr_critic,
        gen,
        config.device,
    )
    return learner, gen


def _sim_state(sim: BatchedODG) -> dict[str, Any]:
    state = sim.get_state()
    rngs = state.pop("rngs")
    return {**{k: torch.from_numpy(v) for k, v in state.items()}, "rngs": rngs}


def _restore_sim(sim: BatchedODG, checkpoint: dict[str, Any]) -> None:
    state = dict(checkpoint["sim"])
    if "rngs" not in state:  # written before BatchedODG.get_state: generators beside, "needs_reset"
        state["rngs"] = checkpoint["env_rngs"]
        state["done"] = state.pop("needs_reset")
    sim.set_state({k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in state.items()})


def _rewrite_log(path: Path, keep: int) -> None:
    """Keep the first ``keep`` episode lines of a log (those covered by the checkpoint)."""
    if not path.exists():
        if keep:
            raise ValueError(f"checkpoint covers {keep} episodes but {path} is missing")
        return
    lines = path.read_text(encoding="utf-8").splitlines()
    if len(lines) < keep:
        raise ValueError(f"{path} has {len(lines)} episodes, the checkpoint covers {keep}")
    ckpt.atomic_write_text(path, "".join(line + "\n" for line in lines[:keep]))


def train(config: TrainConfig, resume: bool = False, stop_at_episode: int | None = None) -> dict[str, Any]:
    """Train every agent of both teams with ``config.algorithm``; write the run directory.

    Args:
        config: The run.
        resume: Continue from ``out_dir/checkpoint.pt`` if there is one (a finished run returns at once).
        stop_at_episode: Stop (with a resumable checkpoint) after this many episodes, as an
            interruption would; for tests.

    Returns:
        A summary: episodes, env steps, updates, wall time and rates.
    """
    torch.set_num_threads(config.torch_threads)
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env_cfg = config.env_config()
    n, b_envs = env_cfg.n_agents, config.num_envs
    nd = env_cfg.n_defenders
    algorithm = config.algorithm
    masked = algorithm == "masked"

    torch_seed, rng, world_seeds = seeds(config.seed, b_envs)
    learner, gen = make_learner(config, torch_seed)
    sim = BatchedODG(env_cfg, num_worlds=b_envs)
    capacity = min(config.buffer_size, (config.episodes + b_envs) * env_cfg.max_cycles)
    buffer = ReplayBuffer(capacity, n, env_cfg.obs_dim)

    episode, env_steps, updates = 0, 0, 0
    next_update_at = config.update_every
    ep_ret = np.zeros((b_envs, n))
    ep_len = np.zeros(b_envs, dtype=np.int64)
    ep_crash = np.zeros(b_envs, dtype=np.int64)
    ep_inter = np.zeros(b_envs, dtype=np.int64)
    ep_store = np.zeros(b_envs, dtype=np.int64)
    fa_open = np.ones(b_envs, dtype=bool)
    ckpt_path, buf_path, log_path = out / ckpt.CHECKPOINT, out / ckpt.BUFFER, out / LOG

    if resume and ckpt_path.exists():
        state = ckpt.load_checkpoint(ckpt_path)
        saved = TrainConfig.from_dict(state["config"])
        if saved.replace(progress=config.progress, device=config.device) != config.replace(
            progress=config.progress, device=config.device
        ):
            raise ValueError(f"{ckpt_path} was written by a different config; refusing to resume")
        if state["complete"]:
            return dict(state["summary"])
        learner.load_state_dict(state["learner"])
        gen.set_state(state["torch_rng"])
        rng.bit_generator.state = state["rng"]
        _restore_sim(sim, state)
        buffer.load_state_dict(ckpt.load_buffer(buf_path))
        episode, env_steps, updates = state["episode"], state["env_steps"], state["updates"]
        next_update_at = state["next_update_at"]
        acc = state["accum"]
        ep_ret, ep_len = acc["ep_ret"].numpy().copy(), acc["ep_len"].numpy().copy()
        ep_crash, ep_inter = acc["ep_crash"].numpy().copy(), acc["ep_inter"].numpy().copy()
        ep_store = acc["ep_store"].numpy().copy()
        fa_open = acc["fa_open"].numpy().copy()
        obs = acc["obs"].numpy().copy()
        _rewrite_log(log_path, episode)
    else:
        obs = sim.reset(seed=world_seeds)
        log_path.unlink(missing_ok=True)
        buf_path.unlink(missing_ok=True)
    ckpt.atomic_write_json(out / CONFIG, config.to_dict())

    target = config.episodes if stop_at_episode is None else min(stop_at_episode, config.episodes)
    start_size = config.start_size
    dev = learner.device
    t0 = time.perf_counter()
    t_update = 0.0
    steps0, updates0 = env_steps, updates
    recent: deque[float] = deque(maxlen=100)
    bar = tqdm(total=config.episodes, initial=episode, disable=not config.progress, unit="ep", smoothing=0.05)
    log = open(log_path, "a", encoding="utf-8")  # noqa: SIM115 (kept open for the whole loop)

    def save(complete: bool, summary: dict[str, Any] | None = None) -> None:
        log.flush()
        os.fsync(log.fileno())
        payload = {
            "format": ckpt.FORMAT,
            "config": config.to_dict(),
            "learner": learner.state_dict(),
            "episode": episode,
            "env_steps": env_steps,
            "updates": updates,
            "next_update_at": next_update_at,
            "torch_rng": gen.get_state(),
            "rng": rng.bit_generator.state,
            "sim": _sim_state(sim),
            "accum": {
                "ep_ret": torch.from_numpy(ep_ret.copy()),
                "ep_len": torch.from_numpy(ep_len.copy()),
                "ep_crash": torch.from_numpy(ep_crash.copy()),
                "ep_inter": torch.from_numpy(ep_inter.copy()),
                "ep_store": torch.from_numpy(ep_store.copy()),
                "fa_open": torch.from_numpy(fa_open.copy()),
                "obs": torch.from_numpy(obs.copy()),
            },
            "complete": complete,
            "summary": summary or {},
        }
        if not complete:
            ckpt.atomic_savez(buf_path, buffer.state_dict())  # buffer first: a checkpoint needs it
        ckpt.atomic_torch_save(ckpt_path, payload)
        if complete:
            buf_path.unlink(missing_ok=True)

    try:
        while episode < target:
            # 1. act (all agents in one batched call) with Gaussian exploration noise
            actions = learner.act(obs)
            if config.noise_sigma > 0:
                actions = actions + rng.normal(0.0, config.noise_sigma, size=actions.shape).astype(np.float32)
                np.clip(actions, -1.0, 1.0, out=actions)
            # 2. step
            res = sim.step(actions)
            crashed = res.events.crashed
            # 3. store (FA-MADDPG: only until the first crash of each episode)
            rows = insert_step(buffer, algorithm, fa_open, obs, actions, res.rewards, res.obs, res.acted,
                               crashed, res.terminated, config.strict_crash_transition)  # fmt: skip
            fa_open = rows.open_next
            ep_store += rows.keep
            ep_ret += res.rewards
            ep_len += 1
            ep_crash += crashed.sum(axis=1)
            ep_inter += res.events.intercepted.sum(axis=1)
            env_steps += b_envs
            # 4. learn
            while env_steps >= next_update_at:
                next_update_at += config.update_every
                if len(buffer) >= start_size:
                    tu = time.perf_counter()
                    batch = TensorBatch.from_numpy(buffer.sample(rng, config.batch_size), dev)
                    update(
                        learner, batch, config.gamma, config.tau, config.grad_clip, config.actor_reg, masked
                    )
                    updates += 1
                    t_update += time.perf_counter() - tu
            # 5. log and reset finished worlds
            ended = res.outcome != 0
            if ended.any():
                before = episode
                for w in np.flatnonzero(ended):
                    if episode >= config.episodes:
                        break  # (a stop_at_episode stop still logs every world that ended in this step)
                    episode += 1
                    rec = {
                        "episode": episode,
                        "reward": float(ep_ret[w].mean()),
                        "defender_reward": float(ep_ret[w, :nd].mean()),
                        "attacker_reward": float(ep_ret[w, nd:].mean()),
                        "outcome": OUTCOMES[res.outcome[w]],
                        "length": int(ep_len[w]),
                        "crashes": int(ep_crash[w]),
                        "intercepts": int(ep_inter[w]),
                        "stored": int(ep_store[w]),
                        "env_steps": env_steps,
                        "updates": updates,
                    }
                    log.write(json.dumps(rec) + "\n")
                    recent.append(rec["reward"])
                    bar.update(1)
                    if episode % 50 == 0:
                        rate = (env_steps - steps0) / max(time.perf_counter() - t0, 1e-9)
                        bar.set_postfix(reward=f"{np.mean(recent):.2f}", steps_s=f"{rate:.0f}", refresh=False)
                ep_ret[ended], ep_len[ended], ep_crash[ended], ep_inter[ended], ep_store[ended] = (
                    0.0,
                    0,
                    0,
                    0,
                    0,
                )
                fa_open[ended] = True
                obs = sim.reset(mask=ended)
                every = config.checkpoint_every
                if every and episode // every > before // every and episode < target:
                    save(complete=False)
            else:
                obs = res.obs
    finally:
        bar.close()
        log.flush()

    wall = time.perf_counter() - t0
    summary = {
        "episodes": episode,
        "env_steps": env_steps,
        "updates": updates,
        "wall_s": wall,
        "env_steps_per_s": (env_steps - steps0) / max(wall, 1e-9),
        "updates_per_s": (updates - updates0) / max(t_update, 1e-9) if updates > updates0 else math.nan,
        "update_time_s": t_update,
        "final_reward_100": float(np.mean(recent)) if recent else math.nan,
        "buffer_size": len(buffer),
    }
    try:
        save(complete=episode >= config.episodes, summary=summary)
    finally:
        log.close()
    if episode >= config.episodes:
        ckpt.atomic_write_json(out / SUMMARY, summary)
    return summary
