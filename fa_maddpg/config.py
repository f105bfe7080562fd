"""The one configuration dataclass of a training run, :class:`TrainConfig`.

The CLI fills it from its flags (one flag per field), ``train(config)`` consumes it, and it is stored as
``config.json`` beside every run and inside every checkpoint. Defaults are the paper's (Li et al. 2023,
Section 4.1 and Table 1) where the paper gives a value, and the original MADDPG code's
(``openai/maddpg``) where it does not; each field says which.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any, Literal

from odg_env import PRESETS, ODGConfig

Algorithm = Literal["fa_maddpg", "maddpg", "masked"]
ALGORITHMS: tuple[str, ...] = ("fa_maddpg", "maddpg", "masked")

ContinueContact = Literal["pass", "bounce"]
CONTINUE_CONTACTS: tuple[str, ...] = ("pass", "bounce")

SimBackend = Literal["auto", "numpy", "torch"]
SIM_BACKENDS: tuple[str, ...] = ("auto", "numpy", "torch")

#: The crash mode each algorithm trains in. Evaluation is always in ``"freeze"``.
TRAIN_CRASH_MODE: dict[str, str] = {"fa_maddpg": "freeze", "maddpg": "continue", "masked": "freeze"}


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return value


def _check_float(name: str, value: Any, low: float, high: float, *, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < low or v > high or (low_open and v == low):
        bracket = "(" if low_open else "["
        raise ValueError(f"{name} must be in {bracket}{low}, {high}], got {value!r}")
    return v


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines one training run (and its evaluation).

    Attributes:
        algorithm: ``"fa_maddpg"`` (paper's Algorithm 1, trains in ``crash_mode="freeze"`` and keeps only
            pre-crash data), ``"maddpg"`` (the baseline, trains in ``"continue"``), ``"masked"``
            (trains in ``"freeze"``, keeps every transition with per-agent alive masks).
        scenario: One of the paper's Table 2 presets, ``"3v3"``, ``"3v4"``, ``"3v5"``, ``"4v3"``
            (defenders v attackers).
        env: Extra :class:`odg_env.ODGConfig` fields (for example ``{"max_cycles": 25}``); the crash
            mode is set by ``algorithm`` and may not be given here.
        seed: Seeds the network initialisation, the exploration noise, the minibatch sampling and the
            training worlds (all derived from it through ``numpy.random.SeedSequence``).
        episodes: Training episodes (paper: 8000).
        lr_actor: Adam learning rate of the actors (paper: 0.01).
        lr_critic: Adam learning rate of the critics (paper: 0.01).
        tau: Soft-update rate of the target networks (paper: 0.01).
        gamma: Discount factor (paper: 0.95).
        buffer_size: Replay capacity in transitions (paper: 1e6). The arrays are allocated for
            ``min(buffer_size, most transitions the run can produce)``, which behaves identically.
        batch_size: Minibatch size (paper: 1024).
        update_every: One gradient update of every agent after every this many environment steps
            (paper: 100).
        learning_starts: Transitions in the buffer before the first update; ``None`` means
            ``batch_size * max_cycles`` (original MADDPG code).
        hidden: Hidden units per layer of actors and critics (paper: 64).
        layers: Hidden layers of actors and critics (paper: 2), ReLU activations.
        grad_clip: Norm to which every weight tensor's gradient is clipped, per agent
            (original MADDPG code: 0.5, ``tf.clip_by_norm`` per variable); ``0`` disables clipping.
        actor_reg: Weight of the original MADDPG actor regulariser ``mean(pre_tanh_action ** 2)``
            (original code: 1e-3; default 0, off).
        noise_sigma: Standard deviation of the Gaussian exploration noise added to the ``tanh``
            action, after which the action is clipped to ``[-1, 1]`` (the paper leaves it open).
        strict_crash_transition: FA-MADDPG only. ``False`` (default) keeps the transition in which
            the first crash of an episode happens, with every agent marked done; ``True`` drops it
            (the strict reading of "only the data before the crash").
        continue_contact: MADDPG only (its ``"continue"`` training mode, where nobody crashes): ``"pass"``
            (default) lets opponents that touch pass through each other, as in ``"freeze"`` mode, where
            they would crash (one physics for both modes); ``"bounce"`` makes every pair of touching
            agents push each other apart with the MPE soft contact force (``crash_pairs`` emptied for
            training; the collision rewards are unchanged). The execution evaluation is never affected.
            The paper does not say which its baseline had.
        num_envs: Parallel training worlds of :class:`odg_env.BatchedODG`. ``1`` is the paper's
            protocol; more is a documented deviation (same number of episodes and updates per env
            step, but episodes run concurrently).
        eval_steps: Environment steps of the execution evaluation (paper Section 4.2.2: 50,000).
        checkpoint_every: Write a resumable checkpoint every this many episodes (``0``: only at the end).
        device: Torch device of the run, ``"cpu"`` (default), ``"cuda"`` or ``"cuda:N"`` (or ``"mps"``).
            With the default ``sim_backend`` the CPU runs today's loop (the numpy simulator, numpy
            rollouts, a host replay buffer), and any other device runs the whole loop there.
        sim_backend: Where the loop keeps its data. ``"torch"``: the simulator runs on torch on
            ``device`` (float64 on the CPU, the numpy simulator's game, float32 on a GPU), and
            observations, actions, rewards, done flags, the replay buffer and the networks stay on the
            device; exploration noise is drawn there from a torch generator
            (:func:`fa_maddpg.common.seeding.noise_seed`), so with noise the run differs from the numpy
            loop's (same spawns, other noise), and with ``noise_sigma=0`` on the CPU it is the numpy
            loop's run. ``"numpy"``: the numpy simulator on the host and, for a GPU ``device``, only the
            networks and the updates there. ``"auto"`` (default): ``"numpy"`` on ``"cpu"``, ``"torch"``
            elsewhere.
        torch_threads: ``torch.set_num_threads`` for the run.
        out_dir: Run directory (config.json, log.jsonl, the checkpoint, eval.json).
        progress: Show a tqdm progress bar.
    """

    algorithm: Algorithm = "fa_maddpg"
    scenario: str = "3v3"
    env: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    episodes: int = 8000
    lr_actor: float = 0.01
    lr_critic: float = 0.01
    tau: float = 0.01
    gamma: float = 0.95
    buffer_size: int = 1_000_000
    batch_size: int = 1024
    update_every: int = 100
    learning_starts: int | None = None
    hidden: int = 64
    layers: int = 2
    grad_clip: float = 0.5
    actor_reg: float = 0.0
    noise_sigma: float = 0.1
    strict_crash_transition: bool = False
    continue_contact: ContinueContact = "pass"
    num_envs: int = 1
    eval_steps: int = 50_000
    checkpoint_every: int = 1000
    device: str = "cpu"
    sim_backend: SimBackend = "auto"
    torch_threads: int = 1
    out_dir: str = "runs/default"
    progress: bool = True

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.scenario not in PRESETS:
            raise ValueError(f"scenario must be one of {sorted(PRESETS)}, got {self.scenario!r}")
        if not isinstance(self.env, dict):
            raise TypeError(f"env must be a dict of ODGConfig fields, got {self.env!r}")
        for key in ("crash_mode", "preset", "n_defenders", "n_attackers"):
            if key in self.env:
                raise ValueError(f"env may not set {key!r}: it follows from algorithm and scenario")
        self.env_config()  # validates the env fields (ValueError naming them)
        _check_int("seed", self.seed, 0)
        for name in ("episodes", "buffer_size", "batch_size", "update_every", "hidden", "layers"):
            _check_int(name, getattr(self, name), 1)
        _check_int("num_envs", self.num_envs, 1)
        _check_int("eval_steps", self.eval_steps, 1)
        _check_int("checkpoint_every", self.checkpoint_every, 0)
        _check_int("torch_threads", self.torch_threads, 1)
        if self.learning_starts is not None:
            _check_int("learning_starts", self.learning_starts, 1)
        for name in ("lr_actor", "lr_critic"):
            _check_float(name, getattr(self, name), 0.0, 10.0, low_open=True)
        _check_float("tau", self.tau, 0.0, 1.0, low_open=True)
        _check_float("gamma", self.gamma, 0.0, 1.0)
        _check_float("grad_clip", self.grad_clip, 0.0, math.inf)
        _check_float("actor_reg", self.actor_reg, 0.0, math.inf)
        _check_float("noise_sigma", self.noise_sigma, 0.0, math.inf)
        for name in ("strict_crash_transition", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if not isinstance(self.device, str) or not re.fullmatch(r"cpu|mps|cuda(:\d+)?", self.device):
            raise ValueError(f"device must be 'cpu', 'cuda', 'cuda:N' or 'mps', got {self.device!r}")
        if self.continue_contact not in CONTINUE_CONTACTS:
            raise ValueError(
                f"continue_contact must be one of {CONTINUE_CONTACTS}, got {self.continue_contact!r}"
            )
        if self.continue_contact == "bounce" and self.train_crash_mode != "continue":
            raise ValueError(
                f"continue_contact='bounce' applies to the 'continue' training mode (algorithm 'maddpg'), "
                f"not to algorithm {self.algorithm!r}"
            )
        if self.sim_backend not in SIM_BACKENDS:
            raise ValueError(f"sim_backend must be one of {SIM_BACKENDS}, got {self.sim_backend!r}")
        if not isinstance(self.out_dir, str) or not self.out_dir:
            raise ValueError(f"out_dir must be a non-empty path string, got {self.out_dir!r}")

    # ------------------------------------------------------------------ derived
    @property
    def train_crash_mode(self) -> str:
        return TRAIN_CRASH_MODE[self.algorithm]

    def env_config(self, crash_mode: str | None = None) -> ODGConfig:
        """The game config of this run (``crash_mode`` defaults to the training crash mode).

        In ``"continue"`` mode with ``continue_contact="bounce"`` no pair crashes, so every pair pushes.
        """
        mode = crash_mode or self.train_crash_mode
        env = dict(self.env)
        if mode == "continue" and self.continue_contact == "bounce":
            env["crash_pairs"] = ()
        return ODGConfig.from_kwargs(preset=self.scenario, crash_mode=mode, **env)

    @property
    def loop_backend(self) -> str:
        """``"numpy"`` or ``"torch"``: :attr:`sim_backend` with ``"auto"`` resolved by :attr:`device`."""
        if self.sim_backend == "auto":
            return "numpy" if self.device == "cpu" else "torch"
        return self.sim_backend

    @property
    def start_size(self) -> int:
        """Buffer fill before the first update."""
        if self.learning_starts is not None:
            return self.learning_starts
        return self.batch_size * self.env_config().max_cycles

    def replace(self, **changes: Any) -> TrainConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise a ``ValueError`` naming them."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown TrainConfig fields: {unknown}")
        return cls(**data)
