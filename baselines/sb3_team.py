"""SB3 independent learners per team: PPO, SAC or TD3 on many worlds of the native vector env.

One team is one Stable-Baselines3 learner: it controls the whole team (observations ``(n_team,
obs_dim)``, actions ``(n_team, 2)``, the team reward), trained on :func:`odg_baselines.vec_env.
make_sb3_vec_env`, ``num_worlds`` games advanced by one call of the batched simulator, against a fixed
opponent (``scripted``, ``random``, ``zero``, a ``.npz`` of :mod:`odg_env.eval.weights`, ``module:attr``)
or a pool of them (``pool:A.npz,B.npz,...`` or ``pool:DIR``: world ``k`` plays member ``k mod M``, so each
member plays a fixed share of the worlds, every episode whole).

A run folder (``--out``) holds ``config.json``, ``log.jsonl`` and ``progress.csv`` (every ``log_every``
environment steps: the episodes finished since the previous record, the team's training win rate and
return), a crash-safe checkpoint of :mod:`fa_maddpg.common.checkpoint` every ``checkpoint_every``
environment steps (the SB3 parameters and optimisers as tensors, read back with
``torch.load(weights_only=True)``; SAC's entropy coefficient; the replay buffer's filled part as
``buffer.npz``), and at the end ``model.zip`` with its JSON record (:meth:`~odg_baselines.sb3_ippo.
SB3TeamPolicy.save`), ``<team>.npz`` (the deterministic actor in the pickle-free weights format, a
``joint`` MLP) and ``summary.json`` with the evaluation against the scripted anchors and the
scripted-vs-scripted reference on the same episodes (seed ``10000 + seed``). A run started again with the
same folder continues from its checkpoint (the total budget may be raised); ``--fresh`` starts over.
Resumed runs continue the parameters, optimisers, buffer and counters, but not the generators' states
nor the running episodes, so they are not bit-identical to an uninterrupted run.

    odg-baselines train sb3 --algo sac --team defenders --preset 3v3 --opponent scripted --seed 0 \\
        --total-steps 200000 --out runs/sac_def_3v3_s0

``odg-baselines train sb3 --help`` lists every option with its default.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fa_maddpg.common.checkpoint import check_same_config, open_checkpoint, save_checkpoint
from fa_maddpg.common.logs import EpisodeLog
from fa_maddpg.common.run_dir import RunDir
from odg_env._argparse import OneLineParser, fail, float_range, int_range
from odg_env._extras import raise_missing_extra
from odg_env.config import PRESETS, ODGConfig
from odg_env.eval.policy import Policy, Team, resolve_policy
from odg_env.eval.runner import evaluate
from odg_env.sim.state import ATTACKERS_WIN, DEFENDERS_WIN, OUTCOMES

from .ppo import _brief, _team, write_csv
from .sb3_ippo import PPOSettings, SB3TeamPolicy, _TqdmCallback, _versions
from .vec_env import make_sb3_vec_env

try:  # the baselines extra
    import torch
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
except ModuleNotFoundError as err:
    raise_missing_extra(err, "baselines", "odg_baselines")

ALGORITHMS: tuple[str, ...] = ("ppo", "sac", "td3")
ENV_IDS: dict[str, str] = {"defender": "odg_env/ODG-Defense-v0", "attacker": "odg_env/ODG-Attack-v0"}
#: Config fields a resumed run may change.
RESUMABLE_CHANGES = ("total_steps", "threads", "tensorboard", "eval_episodes", "out_dir", "checkpoint_every")


@dataclass(frozen=True)
class OffPolicySettings:
    """Hyper-parameters of SAC and TD3 (SB3 names).

    Attributes:
        learning_rate: Adam step size of the actor and the critics.
        buffer_size: Replay buffer capacity in transitions (one world step each).
        learning_starts: World steps of random actions before the first update.
        batch_size: Minibatch size.
        tau: Polyak coefficient of the target networks.
        gamma: Discount factor.
        train_freq: Vector steps (each ``num_worlds`` transitions) between updates.
        gradient_steps: Gradient steps per update.
        hidden: Hidden layer sizes of the actor and the critics (ReLU).
        action_noise: TD3's Gaussian exploration noise (standard deviation, actions in ``[-1, 1]``).
        ent_coef: SAC's entropy coefficient, ``"auto"`` (learned) or a number.
    """

    learning_rate: float = 1e-3
    buffer_size: int = 300_000
    learning_starts: int = 5_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.95
    train_freq: int = 1
    gradient_steps: int = 4
    hidden: tuple[int, ...] = (256, 256)
    action_noise: float = 0.1
    ent_coef: str = "auto"

    def __post_init__(self) -> None:
        for name in ("buffer_size", "batch_size", "train_freq", "gradient_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        v = self.learning_starts
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"learning_starts must be a non-negative int, got {v!r}")
        for name in ("learning_rate", "tau", "gamma"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 < v <= 1.0:
                raise ValueError(f"{name} must be a number in (0, 1], got {v!r}")
        v = self.action_noise
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 2.0:
            raise ValueError(f"action_noise must be a number in [0, 2], got {v!r}")
        if self.ent_coef != "auto":
            try:
                ok = float(self.ent_coef) > 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(f"ent_coef must be 'auto' or a positive number, got {self.ent_coef!r}")
        hidden = tuple(self.hidden)
        if not hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hidden):
            raise ValueError(f"hidden must be a non-empty sequence of positive ints, got {self.hidden!r}")
        object.__setattr__(self, "hidden", hidden)


@dataclass(frozen=True)
class SB3TeamConfig:
    """One SB3 team run.

    Attributes:
        algorithm: ``"ppo"``, ``"sac"`` or ``"td3"``.
        team: The learner team, ``"attacker"`` or ``"defender"``.
        opponent: ``"scripted"``, ``"random"``, ``"zero"``, a ``.npz``, ``module:attr``, or
            ``pool:SPEC,SPEC,...`` / ``pool:DIR`` (every ``.npz`` in it).
        scenario: The game preset.
        crash_mode: ``"freeze"`` or ``"continue"``.
        seed: Seeds SB3 (python, numpy, torch) and the worlds (world ``k`` starts from ``seed + k``).
        total_steps: Environment (world) steps, SB3's ``total_timesteps``.
        num_worlds: Worlds simulated together (the SB3 ``n_envs``).
        reward_scale: Factor on the team reward the learner sees.
        ppo: PPO's settings (``ppo.num_copies`` is not used: ``num_worlds`` sets the worlds).
        off_policy: SAC's and TD3's settings.
        log_every: Environment steps between the records of ``log.jsonl``.
        checkpoint_every: Environment steps between checkpoints.
        eval_episodes: Episodes of the final evaluation (0: none).
        threads: Torch threads (0: every core).
        tensorboard: Also write TensorBoard events (SB3's and the records) to ``OUT/tb``.
        out_dir: The run folder.
    """

    algorithm: str = "ppo"
    team: str = "attacker"
    opponent: str = "scripted"
    scenario: str = "3v3"
    crash_mode: str = "freeze"
    seed: int = 0
    total_steps: int = 200_000
    num_worlds: int = 64
    reward_scale: float = 1.0
    ppo: PPOSettings = field(default_factory=lambda: PPOSettings(n_steps=32, batch_size=512))
    off_policy: OffPolicySettings = field(default_factory=OffPolicySettings)
    log_every: int = 10_000
    checkpoint_every: int = 50_000
    eval_episodes: int = 1000
    threads: int = 1
    tensorboard: bool = False
    out_dir: str = "runs/sb3_team"

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.team not in ENV_IDS:
            raise ValueError(f"team must be 'attacker' or 'defender', got {self.team!r}")
        if self.scenario not in PRESETS:
            raise ValueError(f"scenario must be one of {sorted(PRESETS)}, got {self.scenario!r}")
        if not isinstance(self.opponent, str) or not self.opponent:
            raise ValueError(f"opponent must be a non-empty policy spec, got {self.opponent!r}")
        for name, lo in (("seed", 0), ("total_steps", 1), ("num_worlds", 1), ("log_every", 1),
                         ("checkpoint_every", 1), ("eval_episodes", 0), ("threads", 0)):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ValueError(f"{name} must be an int >= {lo}, got {v!r}")
        v = self.reward_scale
        if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < v < math.inf):
            raise ValueError(f"reward_scale must be a positive number, got {v!r}")
        if not isinstance(self.ppo, PPOSettings):
            raise TypeError(f"ppo must be a PPOSettings, got {type(self.ppo).__name__}")
        if not isinstance(self.off_policy, OffPolicySettings):
            raise TypeError(f"off_policy must be an OffPolicySettings, got {type(self.off_policy).__name__}")

    def env_config(self) -> ODGConfig:
        return ODGConfig.from_kwargs(preset=self.scenario, crash_mode=self.crash_mode)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SB3TeamConfig:
        d = dict(d)
        ppo: dict[str, Any] = {k: tuple(v) if k == "hidden" else v for k, v in d.pop("ppo").items()}
        off: dict[str, Any] = {k: tuple(v) if k == "hidden" else v for k, v in d.pop("off_policy").items()}
        return cls(**d, ppo=PPOSettings(**ppo), off_policy=OffPolicySettings(**off))


# ---------------------------------------------------------------------------------------------- opponents
class PoolOpponent:
    """Several policies of one team as one opponent: world ``k`` of a batch plays member ``k mod M``.

    Args:
        members: The policies (anything :func:`odg_env.eval.policy.resolve_policy` takes).
        config: The game.
        team: The team they play.
    """

    def __init__(self, members: Sequence[Any], config: ODGConfig, team: Team) -> None:
        if not members:
            raise ValueError("a pool opponent needs at least one member")
        self.members: list[Policy] = [resolve_policy(m, config, team) for m in members]
        self.specs = [str(m) for m in members]

    def __repr__(self) -> str:
        return f"PoolOpponent({self.specs})"

    def reset(self, seed: int | None = None) -> None:
        for m in self.members:
            if hasattr(m, "reset"):
                m.reset(seed)

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        x = np.asarray(obs, dtype=np.float32)
        out = np.zeros((*x.shape[:2], 2), dtype=np.float32)
        idx = np.arange(x.shape[0]) % len(self.members)
        for j, member in enumerate(self.members):
            rows = idx == j
            if rows.any():
                out[rows] = member.act(x[rows])
        return out


def make_opponent(spec: str, config: ODGConfig, team: Team) -> Any:
    """The opponent of the ``team`` learner: a policy spec as it is, or a :class:`PoolOpponent`.

    ``pool:DIR`` takes every ``.npz`` in ``DIR`` (sorted); ``pool:A,B,...`` the listed specs.

    Raises:
        ValueError: an empty pool or one naming missing files.
    """
    if not spec.startswith("pool:"):
        return spec
    body = spec[len("pool:") :]
    other: Team = "attacker" if team == "defender" else "defender"
    members = sorted(glob.glob(os.path.join(body, "*.npz"))) if os.path.isdir(body) else body.split(",")
    members = [m for m in members if m]
    if not members:
        raise ValueError(f"opponent {spec!r}: the pool is empty (no .npz in the folder, or no specs)")
    missing = [m for m in members if m.endswith(".npz") and not Path(m).is_file()]
    if missing:
        raise ValueError(f"opponent {spec!r}: no policy weights at {missing}")
    return PoolOpponent(members, config, other)


# ---------------------------------------------------------------------------------------------- training
class _ScaleReward(VecEnvWrapper):
    """The team reward times ``scale``."""

    def __init__(self, venv: VecEnv, scale: float) -> None:
        super().__init__(venv)
        self.scale = float(scale)

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, rewards * np.float32(self.scale), dones, infos


def make_env(config: SB3TeamConfig) -> VecEnv:
    """The learner's SB3 VecEnv: ``num_worlds`` worlds of the native vector env, world ``k`` seeded
    ``seed + k``, the reward scaled."""
    env = config.env_config()
    opponent = make_opponent(config.opponent, env, config.team)  # type: ignore[arg-type]
    vec: VecEnv = make_sb3_vec_env(
        ENV_IDS[config.team], num_envs=config.num_worlds, seed=config.seed, opponent=opponent, config=env
    )
    return _ScaleReward(vec, config.reward_scale) if config.reward_scale != 1.0 else vec


def build_model(config: SB3TeamConfig, vec: VecEnv, tensorboard_log: str | None = None) -> Any:
    """A fresh SB3 model of ``config.algorithm`` on ``vec`` (CPU, seeded with ``config.seed``)."""
    common: dict[str, Any] = {
        "seed": config.seed,
        "device": "cpu",
        "verbose": 0,
        "tensorboard_log": tensorboard_log,
    }
    if config.algorithm == "ppo":
        s = config.ppo
        return PPO(
            "MlpPolicy", vec, n_steps=s.n_steps, batch_size=s.batch_size, n_epochs=s.n_epochs,
            learning_rate=s.learning_rate, gamma=s.gamma, gae_lambda=s.gae_lambda, ent_coef=s.ent_coef,
            clip_range=s.clip_range, policy_kwargs={"net_arch": list(s.hidden)}, **common,
        )  # fmt: skip
    o = config.off_policy
    kwargs: dict[str, Any] = {
        "learning_rate": o.learning_rate, "buffer_size": o.buffer_size, "learning_starts": o.learning_starts,
        "batch_size": o.batch_size, "tau": o.tau, "gamma": o.gamma, "train_freq": o.train_freq,
        "gradient_steps": o.gradient_steps, "policy_kwargs": {"net_arch": list(o.hidden)},
    }  # fmt: skip
    if config.algorithm == "sac":
        ent = o.ent_coef if o.ent_coef == "auto" else float(o.ent_coef)
        return SAC("MlpPolicy", vec, ent_coef=ent, **kwargs, **common)
    shape = vec.action_space.shape
    assert shape is not None
    noise = NormalActionNoise(np.zeros(shape), np.full(shape, o.action_noise)) if o.action_noise > 0 else None
    return TD3("MlpPolicy", vec, action_noise=noise, **kwargs, **common)


class _Recorder(BaseCallback):
    """Training records (``log.jsonl``, TensorBoard) and checkpoints, from the VecEnv's infos."""

    def __init__(self, run: _Run) -> None:
        super().__init__()
        self.run = run
        self.returns: NDArray[np.float64] | None = None
        self.win_code = ATTACKERS_WIN if run.config.team == "attacker" else DEFENDERS_WIN

    def _on_step(self) -> bool:
        run = self.run
        infos, dones = self.locals["infos"], np.asarray(self.locals["dones"], dtype=bool)
        rewards = np.asarray(self.locals["rewards"], dtype=np.float64) / run.config.reward_scale
        if self.returns is None:
            self.returns = np.zeros(len(dones))
        self.returns += rewards
        for k in np.flatnonzero(dones):
            run.window.append((OUTCOMES.index(str(infos[k]["outcome"])), float(self.returns[k])))
            self.returns[k] = 0.0
        run.episodes += int(dones.sum())
        steps = int(self.model.num_timesteps)
        if steps - run.last_record >= run.config.log_every:
            run.record(steps, self.win_code, self.logger)
        if steps - run.last_checkpoint >= run.config.checkpoint_every:
            run.checkpoint(steps, complete=False, summary={})
        return True


class _Run:
    """The state of a run between SB3's steps: counters, the record window, the run folder."""

    def __init__(self, config: SB3TeamConfig, run_dir: RunDir, model: Any, log: EpisodeLog) -> None:
        self.config, self.run_dir, self.model, self.log = config, run_dir, model, log
        self.episodes = 0
        self.records = 0
        self.last_record = 0
        self.last_checkpoint = 0
        self.wall_s = 0.0
        self.t0 = time.perf_counter()
        self.window: list[tuple[int, float]] = []

    def elapsed(self) -> float:
        return self.wall_s + time.perf_counter() - self.t0

    def record(self, steps: int, win_code: int, logger: Any = None) -> None:
        codes = np.array([c for c, _ in self.window], dtype=np.int64)
        rets = np.array([r for _, r in self.window])
        n = len(self.window)
        rec = {
            "record": self.records + 1,
            "env_steps": steps,
            "episodes": self.episodes,
            "window_episodes": n,
            "attackers_win": float(np.mean(codes == ATTACKERS_WIN)) if n else float("nan"),
            "defenders_win": float(np.mean(codes == DEFENDERS_WIN)) if n else float("nan"),
            "team_win": float(np.mean(codes == win_code)) if n else float("nan"),
            "team_return": float(rets.mean()) if n else float("nan"),
            "wall_s": round(self.elapsed(), 3),
        }
        self.log.write(rec)
        self.log.flush()  # readable while the run goes on
        if logger is not None:
            for k in ("attackers_win", "defenders_win", "team_return"):
                if math.isfinite(rec[k]):
                    logger.record(f"odg/{k}", rec[k])
        self.records += 1
        self.last_record = steps
        self.window = []

    def checkpoint(self, steps: int, complete: bool, summary: dict[str, Any]) -> None:
        self.log.sync()
        model = self.model
        state: dict[str, Any] = {
            "config": self.config.to_dict(),
            "episode": self.episodes,
            "env_steps": steps,
            "complete": complete,
            "summary": summary,
            "records": self.records,
            "last_record": self.last_record,
            "wall_s": self.elapsed(),
            "params": model.get_parameters(),
        }
        if getattr(model, "log_ent_coef", None) is not None:
            state["log_ent_coef"] = model.log_ent_coef.detach().clone()
        arrays = None
        buf = getattr(model, "replay_buffer", None)
        if buf is not None:
            n = buf.buffer_size if buf.full else buf.pos
            arrays = {k: getattr(buf, k)[:n] for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")}  # fmt: skip
            arrays["pos_full"] = np.array([buf.pos, int(buf.full)], dtype=np.int64)
        save_checkpoint(self.run_dir, state, arrays)
        write_csv(self.run_dir, self.run_dir.path / "progress.csv")
        self.last_checkpoint = steps

    def restore(self, ck: dict[str, Any], arrays: dict[str, Any] | None) -> None:
        model = self.model
        model.set_parameters(ck["params"], exact_match=True)
        if "log_ent_coef" in ck:
            with torch.no_grad():
                model.log_ent_coef.copy_(ck["log_ent_coef"])
        model.num_timesteps = int(ck["env_steps"])
        self.episodes, self.records = int(ck["episode"]), int(ck["records"])
        self.last_record = int(ck["last_record"])
        self.last_checkpoint = int(ck["env_steps"])
        self.wall_s = float(ck["wall_s"])
        buf = getattr(model, "replay_buffer", None)
        if buf is not None and arrays is not None:
            pos, full = (int(v) for v in arrays["pos_full"])
            for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
                a = arrays[k]
                getattr(buf, k)[: len(a)] = a
            buf.pos, buf.full = pos, bool(full)


def train(config: SB3TeamConfig, resume: bool = True, *, progress: bool = False) -> dict[str, Any]:
    """Train the run of ``config`` in ``config.out_dir`` (continuing its checkpoint when ``resume``).

    The run folder is locked for the whole call (a second trainer on it fails at once). Returns the
    summary (also ``summary.json``): steps, wall time, episodes, the exported weights and the evaluation.
    """
    with RunDir(config.out_dir).lock():
        return _train(config, resume, progress=progress)


def _train(config: SB3TeamConfig, resume: bool, *, progress: bool) -> dict[str, Any]:
    threads = torch.get_num_threads()
    torch.set_num_threads(config.threads or os.cpu_count() or 1)
    try:
        run_dir = RunDir(config.out_dir).create()
        ck: dict[str, Any] | None = None
        arrays = None
        if resume and run_dir.can_resume():
            found = open_checkpoint(run_dir.path)
            ck = found.state()
            check_same_config(ck["config"], config.to_dict(), found.path, RESUMABLE_CHANGES)
            if ck["complete"] and ck["env_steps"] >= config.total_steps:
                return dict(ck["summary"])
            arrays = found.arrays()
            found.restore_log(run_dir.log, int(ck["episode"]))
        else:
            run_dir.start_fresh()
        run_dir.write_config(config.to_dict())
        vec = make_env(config)
        tb = str(run_dir.path / "tb") if config.tensorboard else None
        model = build_model(config, vec, tb)
        with EpisodeLog(run_dir.log) as log:
            run = _Run(config, run_dir, model, log)
            if ck is not None:
                run.restore(ck, arrays)
            left = config.total_steps - int(model.num_timesteps)
            callbacks: list[BaseCallback] = [_Recorder(run)]
            if progress:
                desc = f"{config.algorithm} {config.team}"
                callbacks.append(_TqdmCallback(config.total_steps, int(model.num_timesteps), desc))
            if left > 0:
                model.learn(
                    total_timesteps=left,
                    callback=CallbackList(callbacks),
                    reset_num_timesteps=ck is None,
                    tb_log_name="sb3",
                )
            steps = int(model.num_timesteps)
            if run.window:
                run.record(steps, callbacks[0].win_code)  # type: ignore[attr-defined]
            summary = _finish(run, vec)
            run.checkpoint(steps, complete=True, summary=summary)
        vec.close()
        run_dir.write_summary(summary)
        return summary
    finally:
        torch.set_num_threads(threads)


def _finish(run: _Run, vec: VecEnv) -> dict[str, Any]:
    """Save the model and the actor's weights, evaluate against the scripted anchors; the summary."""
    cfg, env, path = run.config, run.config.env_config(), run.run_dir.path
    record = {"timesteps": int(run.model.num_timesteps), "seed": cfg.seed, "opponent": cfg.opponent,
              "trainer": "odg_baselines.sb3_team", "settings": cfg.to_dict(), "versions": _versions()}  # fmt: skip
    team: Team = cfg.team  # type: ignore[assignment]
    policy = SB3TeamPolicy(run.model, env, team, record=record)
    model_path = policy.save(path / "model.zip")
    weights = policy.save_weights(path / f"{team}.npz")
    evaluation: dict[str, Any] = {}
    if cfg.eval_episodes:
        from odg_env.eval.weights import load_mlp_policy

        pol = load_mlp_policy(weights)
        seed = 10_000 + cfg.seed
        pair = ("scripted", pol) if team == "attacker" else (pol, "scripted")
        evaluation[f"{team}_vs_scripted"] = _brief(
            evaluate(pair[0], pair[1], env, episodes=cfg.eval_episodes, seed=seed)
        )
        evaluation["scripted_vs_scripted"] = _brief(
            evaluate("scripted", "scripted", env, episodes=cfg.eval_episodes, seed=seed)
        )
    return {
        "complete": True,
        "algorithm": cfg.algorithm,
        "env_steps": int(run.model.num_timesteps),
        "episodes": run.episodes,
        "wall_s": round(run.elapsed(), 3),
        "threads": torch.get_num_threads(),
        "model": str(model_path),
        "weights": str(weights),
        "evaluation": evaluation,
    }


# ---------------------------------------------------------------------------------------------- CLI
class _Parser(OneLineParser):
    name = "odg-baselines train sb3"


def build_parser() -> argparse.ArgumentParser:
    d, p_, o = SB3TeamConfig(), SB3TeamConfig().ppo, OffPolicySettings()
    p = _Parser(
        prog="odg-baselines train sb3",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--algo", default=d.algorithm, choices=ALGORITHMS, help="the SB3 learner")
    p.add_argument("--team", type=_team, default=d.team, help="attacker(s) or defender(s)")
    p.add_argument("--opponent", default=d.opponent,
                   help="scripted, random, zero, a .npz, module:attr, or pool:A.npz,B.npz / pool:DIR")  # fmt: skip
    p.add_argument("--preset", default=d.scenario, choices=sorted(PRESETS), help="the game")
    p.add_argument(
        "--crash-mode", default=d.crash_mode, choices=["freeze", "continue"], help="what a crashed agent does"
    )
    p.add_argument(
        "--seed", type=int_range(0), default=d.seed, help="SB3's and the worlds' seed (world k: seed + k)"
    )
    p.add_argument(
        "--total-steps", type=int_range(1), default=d.total_steps, help="environment (world) steps"
    )
    p.add_argument(
        "--num-worlds", type=int_range(1, 65536), default=d.num_worlds, help="worlds simulated together"
    )
    p.add_argument(
        "--reward-scale", type=float_range(0.0, 1e6), default=d.reward_scale, help="factor on the team reward"
    )
    p.add_argument("--lr", type=float, default=None, help="learning rate (default: PPO 3e-4, SAC/TD3 1e-3)")
    p.add_argument("--gamma", type=float_range(0.0, 1.0), default=d.ppo.gamma, help="discount factor")
    p.add_argument("--batch-size", type=int_range(1), default=None,
                   help=f"minibatch size (default: PPO {p_.batch_size}, SAC/TD3 {o.batch_size})")  # fmt: skip
    p.add_argument("--hidden", type=int_range(1), nargs="+", default=None,
                   help=f"hidden layers (default: PPO {list(p_.hidden)} tanh, SAC/TD3 {list(o.hidden)} ReLU)")  # fmt: skip
    g = p.add_argument_group("PPO")
    g.add_argument("--n-steps", type=int_range(1), default=p_.n_steps, help="steps per world per rollout")
    g.add_argument("--n-epochs", type=int_range(1), default=p_.n_epochs, help="passes over each rollout")
    g.add_argument("--gae-lambda", type=float_range(0.0, 1.0), default=p_.gae_lambda, help="GAE parameter")
    g.add_argument("--ent-coef", type=float_range(0.0, 1.0), default=p_.ent_coef, help="entropy bonus")
    g.add_argument("--clip", type=float_range(0.0, 1.0), default=p_.clip_range, help="PPO clipping")
    g = p.add_argument_group("SAC and TD3")
    g.add_argument(
        "--buffer-size", type=int_range(1), default=o.buffer_size, help="replay buffer capacity (transitions)"
    )
    g.add_argument(
        "--learning-starts",
        type=int_range(0),
        default=o.learning_starts,
        help="environment steps before the first update",
    )
    g.add_argument(
        "--train-freq", type=int_range(1), default=o.train_freq, help="vector steps between updates"
    )
    g.add_argument(
        "--gradient-steps", type=int_range(1), default=o.gradient_steps, help="gradient steps per update"
    )
    g.add_argument(
        "--tau", type=float_range(0.0, 1.0), default=o.tau, help="target network Polyak coefficient"
    )
    g.add_argument("--action-noise", type=float_range(0.0, 2.0), default=o.action_noise, help="TD3")
    g.add_argument("--sac-ent-coef", default=o.ent_coef, help="SAC: auto or a number")
    p.add_argument("--log-every", type=int_range(1), default=d.log_every, help="environment steps")
    p.add_argument(
        "--checkpoint-every", type=int_range(1), default=d.checkpoint_every, help="environment steps"
    )
    p.add_argument("--eval-episodes", type=int_range(0), default=d.eval_episodes, help="0: no evaluation")
    p.add_argument("--threads", type=int_range(0), default=d.threads, help="torch threads; 0: every core")
    p.add_argument("--tensorboard", action="store_true", help="also write TensorBoard events to OUT/tb")
    p.add_argument(
        "--out", default=None, help="run directory (default runs/sb3_<algo>_<team>_<preset>_s<seed>)"
    )
    p.add_argument("--fresh", action="store_true", help="start afresh even if OUT has a checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def config_from_args(args: argparse.Namespace) -> SB3TeamConfig:
    """The run's config from the parsed command line."""
    p_, o = SB3TeamConfig().ppo, OffPolicySettings()
    ppo = PPOSettings(
        num_copies=args.num_worlds, n_steps=args.n_steps, batch_size=args.batch_size or p_.batch_size,
        n_epochs=args.n_epochs, learning_rate=args.lr if args.lr is not None else p_.learning_rate,
        gamma=args.gamma, gae_lambda=args.gae_lambda, ent_coef=args.ent_coef, clip_range=args.clip,
        hidden=tuple(args.hidden) if args.hidden else p_.hidden,
    )  # fmt: skip
    off = OffPolicySettings(
        learning_rate=args.lr if args.lr is not None else o.learning_rate, buffer_size=args.buffer_size,
        learning_starts=args.learning_starts, batch_size=args.batch_size or o.batch_size, tau=args.tau,
        gamma=args.gamma, train_freq=args.train_freq, gradient_steps=args.gradient_steps,
        hidden=tuple(args.hidden) if args.hidden else o.hidden, action_noise=args.action_noise,
        ent_coef=args.sac_ent_coef,
    )  # fmt: skip
    out = args.out or f"runs/sb3_{args.algo}_{args.team}_{args.preset}_s{args.seed}"
    return SB3TeamConfig(
        algorithm=args.algo, team=args.team, opponent=args.opponent, scenario=args.preset,
        crash_mode=args.crash_mode, seed=args.seed, total_steps=args.total_steps, num_worlds=args.num_worlds,
        reward_scale=args.reward_scale, ppo=ppo, off_policy=off, log_every=args.log_every,
        checkpoint_every=args.checkpoint_every, eval_episodes=args.eval_episodes, threads=args.threads,
        tensorboard=args.tensorboard, out_dir=out,
    )  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    """``odg-baselines train sb3``: train, print the summary as JSON."""
    args = build_parser().parse_args(argv)
    try:
        if args.team == "both":
            raise ValueError("the SB3 learners train one team: --team attacker or defender")
        summary = train(config_from_args(args), resume=not args.fresh, progress=not args.no_progress)
    except (ValueError, TypeError, OSError) as err:
        fail("odg-baselines train sb3", str(err))
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
