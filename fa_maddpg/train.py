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

Logged per episode (``log.jsonl``, :mod:`fa_maddpg.common.episodes`): the episode's reward (the mean
over all agents of each agent's summed reward while alive, the paper's "average reward of all normal
agents"), the team rewards, outcome, length, crashes, intercepts, ``stored`` (transitions of the episode
put in the replay buffer), ``env_steps`` and ``updates`` so far. Every episode counts, including the parts
that FA-MADDPG does not store.

The run folder, log, seeds, episode accounting and checkpoint files are the shared machinery of
:mod:`fa_maddpg.common`; this module is the algorithm's loop. A checkpoint (a ``ckpt-<episode>/`` folder,
state format :data:`fa_maddpg.common.checkpoint.FORMAT`) every ``checkpoint_every`` episodes holds, besides the common
keys (``config``, ``episode``, ``complete``, ``summary``, ``sim``, ``accum``): ``learner`` (actors,
critics, their targets and both Adam optimisers), ``env_steps``, ``updates``, ``next_update_at``, the RNG
states ``torch_rng`` and ``rng`` (the learner's numpy generator; each world's generator is in ``sim``),
and in ``accum`` also ``fa_open`` and the current ``obs``. While a run is in progress its replay buffer is
saved in the checkpoint as ``buffer.npz``; the final checkpoint of a finished run drops it. So
``train(config, resume=True)`` after an interruption gives the same result as an uninterrupted run with
the same seed (on CPU).

On a device (``config.loop_backend == "torch"``: ``--device cuda``, or ``--sim-backend torch``) the
simulator runs on torch there, and observations, actions, rewards and done flags stay on the device from
the simulator through the actors, the storage rule (:func:`~fa_maddpg.buffer.insert_step`) and the
replay buffer (:class:`~fa_maddpg.buffer.DeviceReplayBuffer`) to the updates; the episode accumulators
too. Exploration noise comes from a torch generator on the device (seeded with
:func:`~fa_maddpg.common.seeding.noise_seed`, saved in the checkpoint as ``noise_rng``). What reaches
the host, per step: the simulator's finiteness check of the actions and its ``(B,)`` outcome codes (the
``done`` mask); when worlds end, their outcome codes and accumulator rows (for the log) and the reset's
fresh spawns (drawn on the host by each world's generator, then copied to the device); per update, the
buffer's fill (a device scalar) and the ``batch_size`` sampled row indices (drawn from the learner's
numpy generator, copied to the device). Checkpoints copy everything to the host.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

import numpy as np

from fa_maddpg.buffer import DeviceReplayBuffer, ReplayBuffer, insert_step
from fa_maddpg.common import checkpoint as ckpt
from fa_maddpg.common.episodes import EpisodeStats
from fa_maddpg.common.faults import fault_point
from fa_maddpg.common.logs import EpisodeLog, read_log, stored_share
from fa_maddpg.common.run_dir import RunDir
from fa_maddpg.common.seeding import noise_seed, seeds
from fa_maddpg.config import TrainConfig
from fa_maddpg.maddpg import MADDPG, TensorBatch, update
from odg_env import BatchedODG
from odg_env._extras import raise_missing_extra
from odg_env.sim.backend import Array

try:  # the train extra
    import torch
    from tqdm.auto import tqdm
except ModuleNotFoundError as err:
    raise_missing_extra(err, "train", "fa_maddpg")

#: Config fields that may change when a run is resumed: where it computes, not what. (A resumed run is the
#: uninterrupted one when they stay the same; moved to another device or simulator backend it continues
#: with that device's rounding and, on a torch loop, a fresh noise stream when the device type changed.)
RESUMABLE_CHANGES = ("progress", "device", "sim_backend")


def check_device(device: str) -> torch.device:
    """``device`` as a ``torch.device``, if this machine has it.

    Raises:
        ValueError: a CUDA device without CUDA (or beyond the devices there are), ``"mps"`` without MPS.
    """
    dev = torch.device(device)
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device={device!r} asks for CUDA, but torch.cuda.is_available() is False")
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            raise ValueError(f"device={device!r}: this machine has {count} CUDA device(s)")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"device={device!r} asks for MPS, but torch.backends.mps.is_available() is False")
    return dev


def make_learner(config: TrainConfig, torch_seed: int) -> tuple[MADDPG, torch.Generator]:
    """The learner of ``config``, its networks initialised from a generator seeded with ``torch_seed``."""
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


def train(config: TrainConfig, resume: bool = False, stop_at_episode: int | None = None) -> dict[str, Any]:
    """Train every agent of both teams with ``config.algorithm``; write the run directory.

    Args:
        config: The run.
        resume: Continue from the run's checkpoint if there is one (a finished run returns its summary at
            once, writing ``summary.json`` if a kill came before it).
        stop_at_episode: Stop (with a resumable checkpoint) after this many episodes, as an
            interruption would; for tests.

    Returns:
        A summary: episodes, env steps, updates, wall time and rates.

    The run folder is locked for the whole call (:meth:`~fa_maddpg.common.run_dir.RunDir.lock`) and
    cleaned of what an interrupted writer left. ``out_dir`` is not part of a run's identity: a run folder
    copied elsewhere resumes there.

    Raises:
        ValueError: (:class:`~fa_maddpg.common.run_dir.RunFolderError`) when another process trains in
            ``out_dir``, or when resuming a checkpoint written by a different config, a corrupt one, or
            one whose log is not the one it covers.
    """
    device = check_device(config.device)
    torch.set_num_threads(config.torch_threads)
    run = RunDir(config.out_dir)
    with run.lock():  # one trainer per run folder, for the whole run; cleans what a kill left
        return _train(config, run, device, resume, stop_at_episode)


def _train(
    config: TrainConfig, run: RunDir, device: torch.device, resume: bool, stop_at_episode: int | None
) -> dict[str, Any]:
    env_cfg = config.env_config()
    n, b_envs = env_cfg.n_agents, config.num_envs
    algorithm = config.algorithm
    masked = algorithm == "masked"
    on_device = config.loop_backend == "torch"  # the whole loop on `device` (see the module docstring)

    torch_seed, rng, world_seeds = seeds(config.seed, b_envs)
    learner, gen = make_learner(config, torch_seed)
    capacity = min(config.buffer_size, (config.episodes + b_envs) * env_cfg.max_cycles)
    buffer: ReplayBuffer | DeviceReplayBuffer
    noise: torch.Generator | None = None
    if on_device:
        # float64 on the CPU, where torch computes the numpy simulator's game bit for bit (so the loop
        # without noise is the numpy loop's run); float32, torch's default, on an accelerator.
        dtype = "float64" if device.type == "cpu" else "float32"
        sim = BatchedODG(env_cfg, num_worlds=b_envs, backend="torch", device=device, dtype=dtype)
        buffer = DeviceReplayBuffer(capacity, n, env_cfg.obs_dim, device)
        noise = torch.Generator(device=device).manual_seed(noise_seed(config.seed))
    else:
        sim = BatchedODG(env_cfg, num_worlds=b_envs)
        buffer = ReplayBuffer(capacity, n, env_cfg.obs_dim)
    be = sim.backend
    stats = EpisodeStats(b_envs, n, env_cfg.n_defenders, be)

    episode, env_steps, updates = 0, 0, 0
    next_update_at = config.update_every
    fa_open = be.asarray(np.ones(b_envs, dtype=bool), dtype=be.xp.bool)  # (B,) FA: no crash yet this episode

    if resume and run.can_resume():
        found = ckpt.open_checkpoint(run.path)  # verifies the manifest
        state = found.state()
        try:
            saved = TrainConfig.from_dict(state["config"])  # validates the stored config
        except (TypeError, ValueError, KeyError) as err:
            raise ckpt.CheckpointError(f"{found.state_file}: its config is not valid ({err})") from None
        ckpt.check_same_config(
            saved.to_dict(), config.to_dict(), found.path, ignore=(*RESUMABLE_CHANGES, "out_dir")
        )
        if state["complete"]:
            summary = dict(state["summary"])
            if not run.summary.exists():  # killed after its last checkpoint
                run.write_config(config.to_dict())
                run.write_summary(summary)
            return summary
        learner.load_state_dict(state["learner"])
        gen.set_state(state["torch_rng"])
        rng.bit_generator.state = state["rng"]
        ckpt.restore_sim(sim, state)
        arrays = found.arrays()
        if arrays is None:
            raise ckpt.CheckpointError(f"{found.path}: an unfinished run's checkpoint without its buffer")
        buffer.load_state_dict(arrays)
        episode, env_steps, updates = state["episode"], state["env_steps"], state["updates"]
        next_update_at = state["next_update_at"]
        acc = ckpt.to_arrays(state["accum"])
        stats.load_state_dict(acc)
        fa_open, obs = acc["fa_open"], acc["obs"]
        if on_device:
            fa_open, obs = be.asarray(fa_open, dtype=be.xp.bool), be.asarray(obs, dtype=be.xp.float32)
            assert noise is not None
            saved_noise = state.get("noise_rng")
            if saved_noise is not None and saved_noise["device"] == device.type:
                noise.set_state(saved_noise["state"])
            else:  # written by the numpy loop or on another kind of device: a fresh stream from here
                noise.manual_seed(noise_seed(config.seed) + episode)
        found.restore_log(run.log, episode)
    else:
        obs = sim.reset(seed=world_seeds)
        run.start_fresh()
    run.write_config(config.to_dict())

    target = config.episodes if stop_at_episode is None else min(stop_at_episode, config.episodes)
    start_size = config.start_size
    dev = learner.device
    t0 = time.perf_counter()
    t_update = 0.0
    steps0, updates0 = env_steps, updates
    recent: deque[float] = deque(maxlen=100)
    bar = tqdm(total=config.episodes, initial=episode, disable=not config.progress, unit="ep", smoothing=0.05)
    log = EpisodeLog(run.log)

    def save(complete: bool, summary: dict[str, Any] | None = None) -> None:
        log.sync()  # the checkpoint covers no episode that is not on disk
        state = {
            "config": config.to_dict(),
            "learner": learner.state_dict(),
            "episode": episode,
            "env_steps": env_steps,
            "updates": updates,
            "next_update_at": next_update_at,
            "torch_rng": gen.get_state(),
            "rng": rng.bit_generator.state,
            "sim": ckpt.sim_state(sim),
            "accum": ckpt.to_tensors(
                {**stats.state_dict(), "fa_open": be.to_numpy(fa_open), "obs": be.to_numpy(obs)}
            ),
            "complete": complete,
            "summary": summary or {},
        }
        if noise is not None:
            state["noise_rng"] = {"device": device.type, "state": noise.get_state()}
        ckpt.save_checkpoint(run, state, arrays=None if complete else buffer.state_dict())

    try:
        while episode < target:
            # 1. act (all agents in one batched call) with Gaussian exploration noise
            actions: Array = learner.act(obs)
            if config.noise_sigma > 0:
                if noise is not None:  # on the device
                    eps = torch.randn(actions.shape, generator=noise, device=device)
                    actions = torch.clamp(actions + config.noise_sigma * eps, -1.0, 1.0)
                else:
                    actions = actions + rng.normal(0.0, config.noise_sigma, size=actions.shape).astype(
                        np.float32
                    )
                    np.clip(actions, -1.0, 1.0, out=actions)
            # 2. step
            res = sim.step(actions)
            crashed = res.events.crashed
            # 3. store (FA-MADDPG: only until the first crash of each episode)
            rows = insert_step(buffer, algorithm, fa_open, obs, actions, res.rewards, res.obs, res.acted,
                               crashed, res.terminated, config.strict_crash_transition)  # fmt: skip
            fa_open = rows.open_next
            stats.add(res.rewards, crashed, res.events.intercepted, rows.keep)
            env_steps += b_envs
            # 4. learn
            while env_steps >= next_update_at:
                next_update_at += config.update_every
                if len(buffer) >= start_size:
                    tu = time.perf_counter()
                    if isinstance(buffer, DeviceReplayBuffer):
                        batch = TensorBatch(*buffer.sample(rng, config.batch_size))
                    else:
                        batch = TensorBatch.from_numpy(buffer.sample(rng, config.batch_size), dev)
                    update(
                        learner, batch, config.gamma, config.tau, config.grad_clip, config.actor_reg, masked
                    )
                    updates += 1
                    t_update += time.perf_counter() - tu
            # 5. log and reset finished worlds
            ended = sim.done  # host (B,): the simulator has read the outcome codes already
            if ended.any():
                before = episode
                # (a stop_at_episode stop still logs every world that ended in this step)
                worlds = np.flatnonzero(ended)[: max(config.episodes - episode, 0)]
                codes = be.to_numpy(res.outcome)[worlds]
                for rec in stats.records(worlds, episode + 1, codes, env_steps, updates):
                    episode += 1
                    log.write(rec)
                    recent.append(rec["reward"])
                    bar.update(1)
                    if episode % 50 == 0:
                        rate = (env_steps - steps0) / max(time.perf_counter() - t0, 1e-9)
                        bar.set_postfix(reward=f"{np.mean(recent):.2f}", steps_s=f"{rate:.0f}", refresh=False)
                stats.reset(ended)
                fa_open = fa_open | be.asarray(ended, dtype=be.xp.bool)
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
        **stored_share(read_log(run.log)),
    }
    try:
        save(complete=episode >= config.episodes, summary=summary)
    finally:
        log.close()
    if episode >= config.episodes:
        fault_point("summary")
        run.write_summary(summary)
    return summary
