"""The policy protocol shared by the Gymnasium views, the trainers, the scripted policies and the evaluation.

A *team policy* maps a batch of one team's observations to that team's actions::

    actions = policy.act(obs)   # obs: (B, n_team, obs_dim) float32 -> actions: (B, n_team, 2) in [-1, 1]

``obs`` holds, for each of ``B`` worlds, the observations of that team's agents in global order (see
:mod:`odg_env.envs.parallel` for the layout). Rows of frozen agents still hold an observation; their
actions are ignored. Anything with such an ``act`` method is a policy: a scripted controller, a trained
actor, a wrapper around another library's model.

Policies that keep state or randomness across steps may also implement ``reset(seed)``, called at the
start of an evaluation or an episode batch with an int seed or ``None``.

Policies take and return numpy arrays. A policy that works on torch tensors instead sets the class (or
instance) attribute ``accepts_tensors = True`` (see :func:`accepts_tensors`): an env on the simulator's
torch backend then calls it with the observations as tensors on the simulator's device and takes its
actions as a tensor, with no host copy; every other policy is given a host numpy copy.

Wherever the project takes a policy (the Gymnasium envs' ``opponent``, :func:`odg_env.eval.runner.evaluate`,
the leaderboard, the GIF recorder, the SB3 baseline's opponent, the command line) it takes a
:data:`PolicySpec` and turns it into a policy with the one :func:`resolve_policy`: a policy object, a
scripted anchor name of :mod:`odg_env.eval.scripted` (``"random"``, ``"scripted"``, ``"zero"``),
``"module:attr"`` where ``attr`` is a policy object or a factory ``attr(config, team) -> Policy``, or the
path of a weights file: ``*.npz`` in the pickle-free format of :mod:`odg_env.eval.weights` (the safe,
preferred way to hand over trained weights), or ``*.zip``, an SB3 model of :mod:`odg_baselines.sb3_ippo`,
which is unpickled on load and therefore refused unless ``trust_pickle=True`` (``--trust-pickle``); a
directory, an :mod:`fa_maddpg` run folder (its ``policy.npz``, else its ``checkpoint.pt``, read with
``torch.load(weights_only=True)``); or ``"opponent:<algorithm>[-seed<k>]"``, a reference opponent
shipped with the package (:mod:`odg_env.eval.opponents`). In a spec string, ``{preset}`` and
``{crash_mode}`` are replaced by the game's (``"runs/{preset}/fa_maddpg/seed0"`` names one run per
preset). Only the module a ``"module:attr"`` spec names is imported.
"""

from __future__ import annotations

import importlib
import os
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig

Team = Literal["defender", "attacker"]
TEAMS: tuple[Team, ...] = ("defender", "attacker")


@runtime_checkable
class Policy(Protocol):
    """Anything that maps ``(B, n_team, obs_dim)`` observations to ``(B, n_team, 2)`` actions."""

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float32]: ...


def accepts_tensors(policy: object) -> bool:
    """Whether ``policy`` declares ``accepts_tensors = True``: its ``act`` takes and returns torch tensors.

    Such a policy is called by the envs on the simulator's torch backend with ``(B, n_team, obs_dim)``
    float32 tensors on the simulator's device and must return ``(B, n_team, 2)`` real tensors (any device;
    moved to the simulator's). Anything else (the scripted anchors, trained numpy actors) gets numpy.
    """
    return getattr(policy, "accepts_tensors", False) is True


def check_team(team: str) -> Team:
    """Validate a team name."""
    if team not in TEAMS:
        raise ValueError(f"team must be one of {TEAMS}, got {team!r}")
    return team  # type: ignore[return-value]


def other_team(team: Team) -> Team:
    """The opponent of ``team``."""
    return "attacker" if check_team(team) == "defender" else "defender"


def team_rows(config: ODGConfig, team: Team) -> slice:
    """``team``'s rows in the global agent order (defenders first, then attackers)."""
    nd = config.n_defenders
    return slice(0, nd) if check_team(team) == "defender" else slice(nd, config.n_agents)


def check_policy_output(
    actions: object, shape: tuple[int, int, int], who: str = "policy"
) -> NDArray[np.float32]:
    """Validate what a policy returned: an array of ``shape``, finite. Returns it as float32."""
    try:
        a = np.asarray(actions, dtype=np.float32)
    except (TypeError, ValueError) as err:
        raise TypeError(f"{who} returned non-numeric actions: {type(actions).__name__}") from err
    if a.shape != shape:
        raise ValueError(f"{who} returned actions of shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{who} returned non-finite actions")
    return a


#: What :func:`resolve_policy` accepts: a policy object, an anchor name or ``"module:attr"``.
PolicySpec = str | Policy


class UntrustedFileError(ValueError):
    """Refusal to load a file that is unpickled on load (it could run arbitrary code) without consent."""


def resolve_policy(
    spec: PolicySpec,
    config: ODGConfig,
    team: Team,
    seed: int | None = None,
    *,
    who: str = "policy",
    trust_pickle: bool = False,
) -> Policy:
    """Turn a policy spec into a policy for ``team`` of ``config``.

    Args:
        spec: A policy object (returned as is), a scripted anchor name (``"random"``, ``"scripted"``,
            ``"zero"``; see :func:`odg_env.eval.scripted.make_policy`) or ``"module:attr"``, where
            ``attr`` (dotted for nested attributes) is a policy object or a factory
            ``attr(config, team) -> Policy``; or a file: ``*.npz`` weights of :mod:`odg_env.eval.weights`
            (no pickle), or ``*.zip``, an SB3 model saved by :mod:`odg_baselines.sb3_ippo` (a pickle: only
            with ``trust_pickle``).
        config: The game the policy plays (given to the anchors and factories).
        team: The team it plays, ``"defender"`` or ``"attacker"``.
        seed: Seed of a random anchor's generator (``None``: fresh entropy until ``reset(seed)``).
        who: How error messages name the argument, e.g. ``"opponent"`` or ``"defender_policy"``.
        trust_pickle: Allow ``*.zip`` specs, which unpickle the file (run only files you trust).

    Raises:
        UntrustedFileError: (a ``ValueError``) for a ``*.zip`` spec without ``trust_pickle``.
        ValueError: for an unknown team or anchor name, a module that does not import or a missing
            attribute (the message quotes the spec).
        TypeError: for an object without an ``act`` method, or a ``module:attr`` that gives none.
    """
    # The anchors are built on this module's protocol, so they are imported when first needed.
    from odg_env.eval.scripted import POLICY_NAMES, make_policy

    check_team(team)
    if not isinstance(spec, str):
        if not callable(getattr(spec, "act", None)):
            raise TypeError(
                f"{who} must be a policy name or an object with an act(obs) method, got {type(spec).__name__}"
            )
        return spec
    if spec in POLICY_NAMES:
        return make_policy(spec, config, team, seed=seed)
    if "{" in spec:
        spec = format_spec(spec, config)
    if spec.startswith("opponent:"):
        from odg_env.eval.opponents import opponent_path
        from odg_env.eval.weights import load_mlp_policy

        return load_mlp_policy(opponent_path(spec.removeprefix("opponent:"), config, team), config, team)
    if os.path.isdir(spec):
        return _load_run_folder(spec, config, team, who)
    if spec.lower().endswith((".npz", ".zip")):
        return _load_policy_file(spec, config, team, who, trust_pickle)
    if ":" not in spec:
        raise ValueError(
            f"{who} must be one of {POLICY_NAMES}, 'module:attr' or a policy object, got {spec!r}"
        )
    module_name, attr = spec.split(":", 1)
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"cannot import module {module_name!r} of {who} {spec!r}: {err}") from err
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {module_name!r} has no attribute {attr!r} ({who} {spec!r})")
        obj = getattr(obj, part)
    if isinstance(obj, type) or not callable(getattr(obj, "act", None)):
        if not callable(obj):
            raise TypeError(f"{who} {spec!r} is neither a policy nor a factory(config, team)")
        obj = obj(config, team)
    if not callable(getattr(obj, "act", None)):
        raise TypeError(f"{who} {spec!r} did not give a policy with an act(obs) method")
    return obj  # type: ignore[no-any-return]


def format_spec(spec: str, config: ODGConfig) -> str:
    """``spec`` with ``{preset}`` (e.g. ``3v4``) and ``{crash_mode}`` replaced by ``config``'s.

    Raises:
        ValueError: for any other ``{...}`` field in the spec.
    """
    fields = {"preset": f"{config.n_defenders}v{config.n_attackers}", "crash_mode": config.crash_mode}
    try:
        return spec.format(**fields)
    except (KeyError, IndexError, ValueError) as err:
        raise ValueError(
            f"policy spec {spec!r} may hold only the fields {{preset}} and {{crash_mode}}: {err!r}"
        ) from None


def _load_run_folder(path: str, config: ODGConfig, team: Team, who: str) -> Policy:
    """An :mod:`fa_maddpg` run directory: its trained actors of ``team``.

    A folder with ``policy.npz`` (the actors only) is read with numpy alone, as a per-agent
    :class:`~odg_env.eval.weights.MLPPolicy` (ReLU hidden layers, tanh output: the actors' network);
    one with only ``checkpoint.pt`` is read by :func:`fa_maddpg.policy.load_policy` (torch,
    ``weights_only=True``).
    """
    import json
    from pathlib import Path

    from odg_env.eval.weights import MLPPolicy

    policy: Any
    npz = Path(path) / "policy.npz"
    try:
        if npz.is_file():
            from fa_maddpg.config import TrainConfig

            with np.load(npz, allow_pickle=False) as z:
                train = TrainConfig.from_dict(json.loads(str(z["config_json"])))
                arrays = {k: z[k] for k in z.files if k[0] in "wb" and k[1:].isdigit()}
            run = train.env_config()
            n_run = run.n_defenders if team == "defender" else run.n_attackers
            n_game = config.n_defenders if team == "defender" else config.n_attackers
            if (n_run, run.obs_dim) != (n_game, config.obs_dim):
                raise ValueError(
                    f"{who} {path!r} was trained for {n_run} {team}s with observations of size "
                    f"{run.obs_dim}; this game has {config.n_defenders}v{config.n_attackers} (obs_dim "
                    f"{config.obs_dim})"
                )
            rows = team_rows(run, team)
            layers = [
                (arrays[f"w{k}"][rows].transpose(0, 2, 1), arrays[f"b{k}"][rows][:, 0, :])
                for k in range(train.layers + 1)
            ]
            return MLPPolicy(layers, "relu", team, config, per_agent=True, output="tanh")
        if not (Path(path) / "checkpoint.pt").is_file():
            raise FileNotFoundError("it holds neither")
        from fa_maddpg.policy import load_policy

        policy = load_policy(path, team)
    except (FileNotFoundError, KeyError, OSError) as err:
        raise ValueError(
            f"{who} {path!r} is a directory but not an fa_maddpg run folder (policy.npz or checkpoint.pt): {err}"
        ) from None
    if policy.n_agents != (config.n_defenders if team == "defender" else config.n_attackers) or (
        policy.obs_dim != config.obs_dim
    ):
        raise ValueError(
            f"{who} {path!r} was trained for {policy.n_agents} {team}s with observations of size "
            f"{policy.obs_dim}; this game has {config.n_defenders}v{config.n_attackers} (obs_dim "
            f"{config.obs_dim})"
        )
    return policy  # type: ignore[no-any-return]


def _load_policy_file(path: str, config: ODGConfig, team: Team, who: str, trust_pickle: bool) -> Policy:
    """A ``*.npz`` (pickle-free weights) or ``*.zip`` (SB3, pickled) policy spec."""
    if path.lower().endswith(".npz"):
        from odg_env.eval.weights import load_mlp_policy

        try:
            return load_mlp_policy(path, config, team)
        except FileNotFoundError as err:
            raise ValueError(f"{who} {path!r}: {err}") from None
    try:
        from odg_baselines.sb3_ippo import load_team_policy
    except ImportError as err:
        raise ValueError(
            f"{who} {path!r} is an SB3 model, which needs the baselines extra "
            f'(pip install "odg-env[baselines]"): {err}'
        ) from None
    try:
        policy = load_team_policy(path, trust=trust_pickle)
    except FileNotFoundError as err:
        raise ValueError(f"{who} {path!r}: {err}") from None
    if policy.team != team:
        raise ValueError(f"{who} {path!r} is a {policy.team} policy, asked to play the {team}s")
    if policy.config.obs_dim != config.obs_dim:
        raise ValueError(
            f"{who} {path!r} was trained on observations of size {policy.config.obs_dim}; "
            f"this game gives {config.obs_dim}"
        )
    return policy
