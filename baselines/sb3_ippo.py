"""IPPO baseline: one team's agents as independent PPO learners sharing one Stable-Baselines3 policy.

The learner team plays the fixed-roster ODG against a fixed opponent policy (:mod:`odg_baselines.team_env`);
SuperSuit makes every learner agent one slot of an SB3 ``VecEnv``, so one PPO actor-critic, fed each
agent's own observation, is trained on the experience of the whole team (independent learners with
parameter sharing). Crashed agents keep their slot with a zero observation and reward 0 until the episode
ends for everyone (see :mod:`odg_env.envs.fixed_roster`).

>>> from odg_baselines.sb3_ippo import train_team, load_team_policy
>>> policy = train_team("attacker", timesteps=20_000, seed=0, opponent="scripted")  # doctest: +SKIP
>>> policy.save("runs/ippo_attacker.zip")  # doctest: +SKIP
>>> policy.save_weights("runs/ippo_attacker.npz")  # pickle-free, for sharing  # doctest: +SKIP
>>> policy = load_team_policy("runs/ippo_attacker.zip", trust=True)  # your own file  # doctest: +SKIP
>>> policy.act(obs)  # (B, n_team, obs_dim) -> (B, n_team, 2)  # doctest: +SKIP

Loading an SB3 zip unpickles it, which can run any code its author put in it (SB3's own docs say to
load only trusted files): :func:`load_team_policy` refuses unless given ``trust=True``. To hand a
policy to someone else, or to submit it to the leaderboard, share the pickle-free weights instead
(:meth:`SB3TeamPolicy.save_weights`, a numpy ``.npz`` of :mod:`odg_env.eval.weights`, read with
``allow_pickle=False``): ``odg-env leaderboard --submit mine=runs/ippo_attacker.npz``.

From the shell (trains, saves the SB3 zip with a JSON record and the pickle-free ``.npz`` weights beside
it, evaluates against the opponent next to a random policy of the same team)::

    odg-baselines --team attacker --timesteps 20000 --opponent scripted
    odg-baselines --export-weights runs/model.zip --trust-pickle  # zip -> .npz

(``python -m odg_baselines`` is the same command.)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env._argparse import OneLineParser, check_out_path, fail, int_range
from odg_env._extras import raise_missing_extra
from odg_env.config import PRESETS, ODGConfig, make_config
from odg_env.eval.metrics import team_win_rate
from odg_env.eval.policy import Policy, Team, UntrustedFileError, check_team, team_rows
from odg_env.eval.runner import check_record_memory, evaluate
from odg_env.io import atomic_path, write_json_atomic

from .team_env import make_team_vec_env  # relative: the folder baselines/ installs as odg_baselines

try:  # the baselines extra
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
except ModuleNotFoundError as err:
    raise_missing_extra(err, "baselines", "odg_baselines")

#: ``format`` of the JSON record saved beside every model.
RECORD_FORMAT = "odg-sb3-ippo-v1"


@dataclass(frozen=True)
class PPOSettings:
    """Hyper-parameters of the shared PPO learner (SB3 names; defaults tuned for 25-step episodes).

    Attributes:
        num_copies: Games run side by side; the vec env has ``num_copies * n_team`` slots.
        n_steps: Steps per slot per rollout (SB3 ``n_steps``).
        batch_size: Minibatch size.
        n_epochs: Passes over each rollout.
        learning_rate: Adam step size.
        gamma: Discount factor (episodes last at most ``max_cycles`` = 25 steps by default).
        gae_lambda: GAE parameter.
        ent_coef: Entropy bonus.
        clip_range: PPO clipping.
        hidden: Hidden layer sizes of the actor and the critic.
        torch_threads: ``torch.set_num_threads`` during training (a process-wide setting; ``None`` leaves
            it alone).
    """

    num_copies: int = 4
    n_steps: int = 128
    batch_size: int = 256
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.95
    gae_lambda: float = 0.95
    ent_coef: float = 0.0
    clip_range: float = 0.2
    hidden: tuple[int, ...] = (64, 64)
    torch_threads: int | None = 1

    def __post_init__(self) -> None:
        for name in ("num_copies", "n_steps", "batch_size", "n_epochs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        for name, lo, hi in (
            ("learning_rate", 0.0, 1.0),
            ("gamma", 0.0, 1.0),
            ("gae_lambda", 0.0, 1.0),
            ("clip_range", 0.0, 1.0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not lo < v <= hi:
                raise ValueError(f"{name} must be a number in ({lo}, {hi}], got {v!r}")
        if isinstance(self.ent_coef, bool) or not isinstance(self.ent_coef, int | float) or self.ent_coef < 0:
            raise ValueError(f"ent_coef must be a non-negative number, got {self.ent_coef!r}")
        hidden = tuple(self.hidden)
        if not hidden or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hidden):
            raise ValueError(f"hidden must be a non-empty sequence of positive ints, got {self.hidden!r}")
        object.__setattr__(self, "hidden", hidden)
        t = self.torch_threads
        if t is not None and (isinstance(t, bool) or not isinstance(t, int) or t < 1):
            raise ValueError(f"torch_threads must be a positive int or None, got {t!r}")


class SB3TeamPolicy:
    """A trained SB3 model as a team policy (the :mod:`odg_env.eval.policy` protocol).

    ``act`` feeds every row of ``(B, n_team, obs_dim)`` to the shared model and returns ``(B, n_team, 2)``
    actions in ``[-1, 1]``. ``deterministic=True`` (default) uses the mean action, so the policy has no
    randomness; with ``False``, SB3 samples with torch's global generator.

    Args:
        model: The trained SB3 model.
        config: The game it was trained on.
        team: The team it plays.
        deterministic: Mean actions (``True``) or samples.
        record: Training metadata (stored in the JSON record by :meth:`save`).
    """

    def __init__(
        self,
        model: Any,
        config: ODGConfig,
        team: Team,
        deterministic: bool = True,
        record: dict[str, Any] | None = None,
    ) -> None:
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        self.model = model
        self.config = config
        self.team: Team = check_team(team)
        rows = team_rows(config, self.team)
        self.n_team = rows.stop - rows.start
        self.deterministic = bool(deterministic)
        self.record: dict[str, Any] = dict(record or {})
        # A shared per-agent model observes one agent's row; a joint team model (trained on the native
        # vector env, :mod:`odg_baselines.sb3_team`) observes the team's (n_team, obs_dim) block.
        shape = tuple(model.observation_space.shape)
        self.joint = shape == (self.n_team, config.obs_dim)
        if not self.joint and shape != (config.obs_dim,):
            raise ValueError(
                f"the model observes shape {model.observation_space.shape}, the game gives "
                f"{(config.obs_dim,)} per agent or {(self.n_team, config.obs_dim)} per team"
            )

    def __repr__(self) -> str:
        return f"SB3TeamPolicy(team={self.team!r}, n_team={self.n_team}, {type(self.model).__name__})"

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset: the policy keeps no state between steps."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        a = np.asarray(obs, dtype=np.float32)
        if a.ndim != 3 or a.shape[1:] != (self.n_team, self.config.obs_dim):
            raise ValueError(
                f"SB3TeamPolicy expects observations of shape (B, {self.n_team}, {self.config.obs_dim}), "
                f"got {a.shape}"
            )
        flat = a if self.joint else a.reshape(-1, self.config.obs_dim)
        actions, _ = self.model.predict(flat, deterministic=self.deterministic)
        out = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
        return out.reshape(a.shape[0], self.n_team, 2)

    def save(self, path: str | os.PathLike[str], extra: dict[str, Any] | None = None) -> Path:
        """Save the model as SB3's zip at ``path`` and a JSON record beside it (both atomically).

        Returns the zip's path (``.zip`` is appended when missing, as SB3 does).
        """
        out = Path(path)
        if out.suffix != ".zip":
            out = out.with_name(out.name + ".zip")
        with atomic_path(out, suffix=".zip") as tmp:
            self.model.save(tmp)
        record = {
            **self.record,
            **(extra or {}),
            "format": RECORD_FORMAT,
            "team": self.team,
            "config": self.config.to_dict(),
            "algorithm": type(self.model).__name__,
            "model": out.name,
        }
        write_json_atomic(record_path(out), record)
        return out

    def mlp_weights(self) -> tuple[list[tuple[NDArray[np.float32], NDArray[np.float32]]], str, str]:
        """The deterministic actor's layers ``[(W, b), ...]`` (``W`` of shape ``(out, in)``), hidden
        activation and output map (``"clip"`` or ``"tanh"``, :mod:`odg_env.eval.weights`).

        PPO (``MlpPolicy``): the mean of the Gaussian, clipped; SAC: the mean of the squashed Gaussian,
        ``tanh(mu(latent_pi(o)))``; TD3: the deterministic actor, whose last layer is a tanh.

        Raises:
            ValueError: for a model that is not SB3's plain ``MlpPolicy`` actor (a custom features
                extractor, gSDE, or activations other than tanh or ReLU).
        """
        import torch
        from stable_baselines3.common.torch_layers import FlattenExtractor

        policy = self.model.policy
        names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
        if hasattr(policy, "action_net"):  # on-policy ActorCriticPolicy
            extractor, activation = policy.pi_features_extractor, policy.activation_fn
            modules, output = [*policy.mlp_extractor.policy_net, policy.action_net], "clip"
        elif hasattr(policy.actor, "latent_pi"):  # SAC
            actor = policy.actor
            if actor.use_sde:
                raise ValueError("cannot export a gSDE actor")
            extractor, activation = actor.features_extractor, actor.activation_fn
            modules, output = [*actor.latent_pi, actor.mu], "tanh"
        else:  # TD3: mu ends with the squashing tanh
            actor = policy.actor
            extractor, activation = actor.features_extractor, actor.activation_fn
            modules = list(actor.mu)
            if not modules or not isinstance(modules[-1], torch.nn.Tanh):
                raise ValueError("cannot export a TD3 actor without its tanh output")
            modules, output = modules[:-1], "tanh"
        if not isinstance(extractor, FlattenExtractor):
            raise ValueError(f"cannot export a {type(extractor).__name__} extractor")
        if activation not in names:
            raise ValueError(f"cannot export the activation {activation.__name__}")
        layers = []
        for module in modules:
            if isinstance(module, torch.nn.Linear):
                w = module.weight.detach().cpu().numpy().astype(np.float32)
                b = module.bias.detach().cpu().numpy().astype(np.float32)
                layers.append((w, b))
            elif not isinstance(module, activation):
                raise ValueError(f"cannot export a {type(module).__name__} layer")
        return layers, names[activation], output

    def save_weights(self, path: str | os.PathLike[str]) -> Path:
        """Save the deterministic actor as pickle-free ``.npz`` weights (:mod:`odg_env.eval.weights`).

        ``odg_env.eval.weights.load_mlp_policy(path)`` (or the spec ``path`` in ``odg-env evaluate``
        and ``leaderboard``) plays the same actions as this policy with ``deterministic=True``, with
        numpy alone and without unpickling anything. Returns the path (``.npz`` appended if missing).
        """
        from odg_env.eval.weights import save_mlp_policy

        layers, activation, output = self.mlp_weights()
        meta = {k: v for k, v in self.record.items() if k in ("timesteps", "seed", "opponent", "versions")}
        meta["algorithm"] = type(self.model).__name__
        return save_mlp_policy(
            path,
            layers,
            activation=activation,
            team=self.team,
            config=self.config,
            meta=meta,
            joint=self.joint,
            output=output,
        )


def record_path(model_path: str | os.PathLike[str]) -> Path:
    """The JSON record saved beside a model: ``runs/x.zip`` -> ``runs/x.json``."""
    return Path(model_path).with_suffix(".json")


def load_team_policy(
    path: str | os.PathLike[str], *, trust: bool = False, deterministic: bool = True, device: str = "cpu"
) -> SB3TeamPolicy:
    """Load a policy saved by :meth:`SB3TeamPolicy.save` (the SB3 zip and its JSON record).

    An SB3 zip is unpickled on load, and unpickling a file can run any code its author put in it, so
    this refuses unless ``trust=True``: pass it only for files you made or otherwise trust. To use
    someone else's policy, ask for its pickle-free weights (:meth:`SB3TeamPolicy.save_weights`,
    loaded by :func:`odg_env.eval.weights.load_mlp_policy`).

    Raises:
        FileNotFoundError: when the zip or its JSON record is missing.
        odg_env.eval.policy.UntrustedFileError: (a ``ValueError``) without ``trust=True``, before the
            file is opened.
    """
    model_path = Path(path)
    if model_path.suffix != ".zip":
        model_path = model_path.with_name(model_path.name + ".zip")
    rec_path = record_path(model_path)
    if not model_path.is_file():
        raise FileNotFoundError(f"no model at {model_path}")
    if not rec_path.is_file():
        raise FileNotFoundError(f"no JSON record beside the model: {rec_path}")
    if trust is not True:
        raise UntrustedFileError(
            f"refusing to load {model_path}: an SB3 zip is unpickled on load, which can run arbitrary "
            "code; pass trust=True (--trust-pickle on the command line) only for a file you made or "
            "trust, or use its pickle-free weights (.npz, SB3TeamPolicy.save_weights)"
        )
    record = json.loads(rec_path.read_text())
    if record.get("format") != RECORD_FORMAT:
        raise ValueError(f"{rec_path} is not an {RECORD_FORMAT} record (format {record.get('format')!r})")
    cfg = record["config"]
    config = ODGConfig.from_kwargs(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})
    from stable_baselines3 import SAC, TD3

    algorithms: dict[str, Any] = {"PPO": PPO, "SAC": SAC, "TD3": TD3}
    name = record.get("algorithm", "PPO")
    if name not in algorithms:
        raise ValueError(f"{rec_path}: unknown algorithm {name!r}, expected one of {sorted(algorithms)}")
    model = algorithms[name].load(model_path, device=device)
    return SB3TeamPolicy(model, config, record["team"], deterministic=deterministic, record=record)


class _TqdmCallback(BaseCallback):
    """A tqdm progress bar over environment steps."""

    def __init__(self, total: int, initial: int = 0, desc: str = "ppo") -> None:
        super().__init__()
        self.total = total
        self.initial = initial
        self.desc = desc
        self.bar: Any = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        # SB3 rounds the budget up to whole rollouts (one vec step for the off-policy learners).
        rollout = getattr(self.model, "n_steps", 1) * self.training_env.num_envs  # type: ignore[attr-defined]
        self.bar = tqdm(
            total=-(-self.total // rollout) * rollout, initial=self.initial, unit="step", desc=self.desc
        )

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def train_team(
    team: Team = "attacker",
    timesteps: int = 20_000,
    seed: int = 0,
    *,
    opponent: str | Policy = "scripted",
    config: ODGConfig | None = None,
    ppo: PPOSettings | None = None,
    progress: bool = False,
    verbose: int = 0,
    **config_kwargs: Any,
) -> SB3TeamPolicy:
    """Train one team's shared PPO policy against a fixed opponent.

    Args:
        team: The learner team.
        timesteps: Environment steps to train for, counted per agent slot (SB3's ``total_timesteps``).
        seed: Seeds SB3 (python, numpy and torch generators, as SB3 does) and the games (game ``i`` starts
            from ``seed + i``).
        opponent: The opponent's policy: ``"scripted"``, ``"random"``, ``"zero"``, ``"module:attr"`` or
            an object with ``act``.
        config: The game; keyword arguments (``preset="3v4"``, ``crash_mode=...``) override its fields.
        ppo: Hyper-parameters.
        progress: Show a tqdm progress bar.
        verbose: SB3 verbosity.

    Returns:
        The trained policy (``.model`` is the SB3 model); :meth:`SB3TeamPolicy.save` writes it.
    """
    check_team(team)
    if isinstance(timesteps, bool) or not isinstance(timesteps, int) or timesteps < 1:
        raise ValueError(f"timesteps must be a positive int, got {timesteps!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    settings = ppo if ppo is not None else PPOSettings()
    if not isinstance(settings, PPOSettings):
        raise TypeError(f"ppo must be a PPOSettings, got {type(settings).__name__}")
    cfg = make_config(config, **config_kwargs)

    import torch

    threads = torch.get_num_threads()
    if settings.torch_threads is not None:
        torch.set_num_threads(settings.torch_threads)
    try:
        vec = make_team_vec_env(team, opponent, config=cfg, num_copies=settings.num_copies, seed=seed)
        model = PPO(
            "MlpPolicy",
            vec,
            n_steps=settings.n_steps,
            batch_size=settings.batch_size,
            n_epochs=settings.n_epochs,
            learning_rate=settings.learning_rate,
            gamma=settings.gamma,
            gae_lambda=settings.gae_lambda,
            ent_coef=settings.ent_coef,
            clip_range=settings.clip_range,
            policy_kwargs={"net_arch": list(settings.hidden)},
            seed=seed,
            device="cpu",
            verbose=verbose,
        )
        callback = _TqdmCallback(timesteps) if progress else None
        model.learn(total_timesteps=timesteps, callback=callback)
        vec.close()
    finally:
        torch.set_num_threads(threads)
    record = {
        "timesteps": int(model.num_timesteps),
        "seed": seed,
        "opponent": opponent if isinstance(opponent, str) else type(opponent).__name__,
        "ppo": dataclasses.asdict(settings),
        "versions": _versions(),
    }
    return SB3TeamPolicy(model, cfg, team, record=record)


def compare_with_random(
    policy: SB3TeamPolicy, opponent: str | Policy = "scripted", *, episodes: int = 1000, seed: int = 10_000
) -> dict[str, Any]:
    """Evaluate ``policy`` and a random policy of the same team against ``opponent`` on the same episodes."""
    out: dict[str, Any] = {}
    for name, pol in (("trained", policy), ("random", "random")):
        pair = (opponent, pol) if policy.team == "attacker" else (pol, opponent)
        res = evaluate(pair[0], pair[1], policy.config, episodes=episodes, seed=seed)
        out[name] = {
            "team_return": getattr(res, f"{policy.team}_return").mean,
            "team_return_ci": [
                getattr(res, f"{policy.team}_return").low,
                getattr(res, f"{policy.team}_return").high,
            ],
            "win_rate": team_win_rate(res.per_episode["outcome"], policy.team),
            "outcomes": res.outcomes,
        }
    return out


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str] = {}
    for pkg in ("odg-env", "stable-baselines3", "supersuit", "pettingzoo", "torch", "numpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "unknown"
    return out


class _Parser(OneLineParser):
    name = "odg-baselines"


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="odg-baselines", description=__doc__.splitlines()[0])
    p.add_argument("--team", default="attacker", choices=["attacker", "defender"])
    p.add_argument("--timesteps", type=int_range(1), default=20_000)
    p.add_argument("--seed", type=int_range(0), default=0)
    p.add_argument("--opponent", default="scripted", help="random, scripted, zero or module:attr")
    p.add_argument("--preset", default="3v3", choices=sorted(PRESETS))
    p.add_argument("--crash-mode", default="freeze", choices=["freeze", "continue"])
    p.add_argument("--num-copies", type=int_range(1, 4096), default=PPOSettings.num_copies)
    p.add_argument(
        "--out",
        default=None,
        help="model path (default runs/sb3_ippo_<team>_<preset>_s<seed>.zip); the JSON record and the "
        "pickle-free .npz weights are written beside it",
    )
    p.add_argument("--eval-episodes", type=int_range(0), default=1000, help="0 skips the evaluation")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--export-weights",
        default=None,
        metavar="MODEL.zip",
        help="train nothing: write the pickle-free .npz weights of this saved model beside it "
        "(needs --trust-pickle: loading the zip unpickles it)",
    )
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="allow loading an SB3 zip, which is unpickled and can run arbitrary code: only for files "
        "you made or trust",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.export_weights is not None:
            policy = load_team_policy(args.export_weights, trust=args.trust_pickle)
            path = policy.save_weights(Path(args.export_weights).with_suffix(".npz"))
            print(json.dumps({"weights": str(path)}, indent=2))
            return 0
        out = args.out or f"runs/sb3_ippo_{args.team}_{args.preset}_s{args.seed}.zip"
        check_out_path(out)
        if args.eval_episodes > 0:
            check_record_memory(args.eval_episodes)
        policy = train_team(
            args.team,
            args.timesteps,
            args.seed,
            opponent=args.opponent,
            ppo=PPOSettings(num_copies=args.num_copies),
            progress=not args.no_progress,
            preset=args.preset,
            crash_mode=args.crash_mode,
        )
        extra: dict[str, Any] = {}
        if args.eval_episodes > 0:
            extra["evaluation"] = {
                "episodes": args.eval_episodes,
                "opponent": args.opponent,
                **compare_with_random(policy, args.opponent, episodes=args.eval_episodes),
            }
        path = policy.save(out, extra=extra)
        weights = policy.save_weights(path.with_suffix(".npz"))
    except (ValueError, TypeError, OSError) as err:
        fail("odg-baselines", str(err))
    summary = {"model": str(path), "record": str(record_path(path)), "weights": str(weights), **extra}
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
