"""The ODG in TorchRL: ``PettingZooWrapper`` (Parallel or AEC) or ``GymEnv``, a spec check and a rollout.

Needs the torchrl extra (``pip install "odg-env[torchrl]"``). Examples::

    python examples/torchrl_pettingzoo.py                       # Parallel, use_mask=True, 100 steps
    python examples/torchrl_pettingzoo.py --no-mask             # Parallel through fixed_roster
    python examples/torchrl_pettingzoo.py --api aec
    python examples/torchrl_pettingzoo.py --api gym --id odg_env/ODG-Attack-v0

In the Parallel API a crashed agent leaves ``agents``: either ``use_mask=True`` (its ``mask`` entry turns
False) with ``done_on_any=False`` (the episode ends when the game ends, not at the first crash), or
``use_mask=False`` on :func:`odg_env.fixed_roster`, where every agent keeps its slot until the end.
TorchRL groups the agents by name: groups ``defender`` and ``attacker``.

The AEC API goes through the fixed roster too, converted by PettingZoo's ``parallel_to_aec``: TorchRL's
AEC step reads the reward of every agent that can be observed, so an agent must not leave the roster
before the episode ends (with ``odg_env.env()``, whose crashed agents leave it, the first crash of a
rollout is a ``KeyError`` inside TorchRL).
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium
from pettingzoo.utils import parallel_to_aec
from torchrl.envs import EnvBase, GymEnv, GymWrapper, PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import odg_env


def make_env(
    api: str = "parallel",
    use_mask: bool = True,
    preset: str = "3v3",
    env_id: str = "odg_env/ODG-Defense-v0",
    seed: int = 0,
) -> EnvBase:
    """One ODG env as a TorchRL env.

    Args:
        api: ``"parallel"``, ``"aec"`` (PettingZoo, through ``PettingZooWrapper``), ``"gym"``
            (``GymEnv(env_id)``) or ``"gym-wrapper"`` (``GymWrapper(gymnasium.make(env_id))``).
        use_mask: PettingZoo only. ``False`` wraps the Parallel env in ``fixed_roster``; TorchRL itself
            requires ``True`` for an AEC env (which is always on the fixed roster, see above).
        preset: The team sizes (``"3v3"``, ``"3v4"``, ...).
        env_id: The Gymnasium id for the ``gym`` APIs.
        seed: The seed of the first reset.
    """
    if api == "parallel":
        par = odg_env.parallel_env(preset=preset)
        return PettingZooWrapper(
            par if use_mask else odg_env.fixed_roster(par), use_mask=use_mask, done_on_any=False, seed=seed
        )
    if api == "aec":
        aec = parallel_to_aec(odg_env.fixed_roster(odg_env.parallel_env(preset=preset)))
        return PettingZooWrapper(aec, use_mask=use_mask, seed=seed)
    if api == "gym":
        env = GymEnv(env_id, preset=preset)
    elif api == "gym-wrapper":
        env = GymWrapper(gymnasium.make(env_id, preset=preset))
    else:
        raise ValueError(f"api must be parallel, aec, gym or gym-wrapper, got {api!r}")
    env.set_seed(seed)
    return env


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Check the specs, roll out random actions, print and return a summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--api", choices=["parallel", "aec", "gym", "gym-wrapper"], default="parallel")
    parser.add_argument("--no-mask", action="store_true", help="use_mask=False (Parallel: on fixed_roster)")
    parser.add_argument("--preset", default="3v3")
    parser.add_argument("--id", default="odg_env/ODG-Defense-v0", help="Gymnasium id for --api gym")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    env = make_env(args.api, not args.no_mask, args.preset, args.id, args.seed)
    check_env_specs(env)
    rollout = env.rollout(args.steps, break_when_any_done=False)  # resets each finished episode
    summary = {
        "api": args.api,
        "steps": rollout.batch_size[0],
        "episodes": int(rollout["next", "done"].sum()),
    }
    print(f"{args.api}: {summary['steps']} steps, {summary['episodes']} episodes ended")
    env.close()
    return summary


if __name__ == "__main__":
    main()
