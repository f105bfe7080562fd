"""Save one episode of the ODG as an animated GIF.

>>> from odg_env.render.gif import save_episode_gif
>>> save_episode_gif("episode.gif", preset="3v3", seed=0)  # doctest: +SKIP
PosixPath('episode.gif')

or from the shell: ``odg-env gif --out episode.gif --preset 3v3 --seed 0``.

Each team is driven by a policy, any spec of :func:`odg_env.eval.policy.resolve_policy`: an anchor name
(``"scripted"``, ``"random"``, ``"zero"``), ``"module:attr"`` or any object with the team-policy ``act``
method of :mod:`odg_env.eval.policy`.
Policies see every row of their team, frozen agents included (the env ignores those actions). The GIF
has one frame for the reset and one per step; the last frame is held for a second. It needs the
``render`` extra (pygame-ce, imageio, pillow).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odg_env.config import ODGConfig, make_config
from odg_env.envs.parallel import parallel_env
from odg_env.eval.policy import TEAMS, PolicySpec, check_policy_output, resolve_policy, team_rows
from odg_env.io import atomic_path


def record_episode(
    *,
    config: ODGConfig | None = None,
    defender_policy: PolicySpec = "scripted",
    attacker_policy: PolicySpec = "scripted",
    seed: int = 0,
    size: int = 480,
    **config_kwargs: Any,
) -> tuple[list[NDArray[np.uint8]], str]:
    """Play one episode and return its frames (``(size, size, 3)`` uint8 each) and its outcome.

    Args:
        config: Base config; ``config_kwargs`` (``preset=...``, any :class:`ODGConfig` field) override it.
        defender_policy: Policy name or object for the defenders.
        attacker_policy: Policy name or object for the attackers.
        seed: Seed of the episode (the env's reset) and of random policies (``seed`` and ``seed + 1``).
        size: Frame width and height in pixels.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise TypeError(f"seed must be an int, got {seed!r}")
    cfg = make_config(config, **config_kwargs)
    if isinstance(size, bool) or not isinstance(size, int | np.integer) or not 64 <= size <= 4096:
        raise ValueError(f"size must be an int in [64, 4096] pixels, got {size!r}")
    check_frames_memory(cfg.max_cycles + 1, int(size))
    policies = {
        "defender": resolve_policy(defender_policy, cfg, "defender", int(seed), who="defender_policy"),
        "attacker": resolve_policy(attacker_policy, cfg, "attacker", int(seed) + 1, who="attacker_policy"),
    }
    for k, p in enumerate(policies.values()):
        reset = getattr(p, "reset", None)
        if callable(reset):
            reset(int(seed) + k)
    from odg_env.render.renderer import Renderer

    env = parallel_env(config=cfg)
    renderer = Renderer(cfg, "rgb_array", size=size)
    teams = {team: team_rows(cfg, team) for team in TEAMS}
    try:
        env.reset(seed=int(seed))
        frames = [_frame(renderer, env)]
        while env.agents:
            obs = env.sim.observe()  # (1, N, obs_dim): every row, frozen agents included
            actions = np.zeros((cfg.n_agents, 2), np.float32)
            for team, rows in teams.items():
                out = policies[team].act(obs[:, rows])
                n_team = rows.stop - rows.start
                actions[rows] = check_policy_output(out, (1, n_team, 2), f"{team}_policy")[0]
            env.step({a: actions[i] for i, a in enumerate(env.possible_agents) if a in env.agents})
            frames.append(_frame(renderer, env))
        outcome = env.world.outcome
    finally:
        renderer.close()
        env.close()
    return frames, outcome


def check_frames_memory(frames: int, size: int) -> None:
    """Refuse an episode whose frames (held twice while the GIF is encoded) exceed the memory available."""
    from odg_env.sim import make_backend
    from odg_env.sim.batched import available_memory

    need = 2 * frames * size * size * 3
    free = available_memory(make_backend("numpy"))
    if free is not None and need > free:
        raise ValueError(
            f"a GIF of up to {frames} frames of {size}x{size} pixels needs about {need / 2**30:.2f} GiB, "
            f"more than the {free / 2**30:.2f} GiB available; lower max_cycles or size"
        )


def _frame(renderer: Any, env: Any) -> NDArray[np.uint8]:
    frame = renderer.render(env.world)
    if frame is None:  # pragma: no cover - rgb_array mode always returns a frame
        raise RuntimeError("the renderer returned no frame")
    return np.asarray(frame, dtype=np.uint8)


def save_episode_gif(
    path: str | os.PathLike[str],
    *,
    config: ODGConfig | None = None,
    defender_policy: PolicySpec = "scripted",
    attacker_policy: PolicySpec = "scripted",
    seed: int = 0,
    fps: float = 10,
    size: int = 480,
    hold_s: float = 1.0,
    **config_kwargs: Any,
) -> Path:
    """Play one full episode and write it to ``path`` as a looping GIF (atomically); return the path.

    Args:
        path: Where to write the GIF (parent directories are created).
        config: Base config; ``config_kwargs`` (``preset="3v4"``, ``crash_mode=...``, ...) override it.
        defender_policy: ``"scripted"``, ``"random"``, ``"zero"``, ``"module:attr"`` or a policy object.
        attacker_policy: Same for the attackers.
        seed: Seed of the episode and of random policies.
        fps: Frames per second of the GIF.
        size: Frame width and height in pixels.
        hold_s: How long the last frame (with the outcome) stays before the GIF loops.

    Raises:
        ValueError: for a bad ``fps``, ``hold_s``, ``size``, policy name or config field, or an episode
            whose frames would not fit in memory (the message gives the estimate).
    """
    if isinstance(fps, bool) or not isinstance(fps, int | float) or not 0 < fps <= 100:
        raise ValueError(f"fps must be a number in (0, 100], got {fps!r}")
    if isinstance(hold_s, bool) or not isinstance(hold_s, int | float) or not 0 <= hold_s <= 60:
        raise ValueError(f"hold_s must be a number of seconds in [0, 60], got {hold_s!r}")
    try:
        import imageio.v3 as iio
    except ImportError as err:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled('saving GIFs needs imageio: pip install "odg-env[render]"') from err
    out = Path(path)
    frames, _ = record_episode(
        config=config,
        defender_policy=defender_policy,
        attacker_policy=attacker_policy,
        seed=seed,
        size=size,
        **config_kwargs,
    )
    frames += [frames[-1]] * round(hold_s * fps)
    with atomic_path(out, suffix=".gif") as tmp:
        iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
    return out
