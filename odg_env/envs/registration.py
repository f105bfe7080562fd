"""Gymnasium registration of the single-team ODG envs (run on ``import odg_env``).

Gymnasium 1.x has no plugin entry points, so the ids exist once ``odg_env`` is imported::

    import gymnasium
    import odg_env  # noqa: F401  (registers the ids)

    env = gymnasium.make("odg_env/ODG-Defense-v0", n_defenders=4, crash_mode="continue")
    envs = gymnasium.make_vec("odg_env/ODG-Attack-v0", num_envs=64, vectorization_mode="vector_entry_point")

or, without the import, ``gymnasium.make("odg_env:odg_env/ODG-Defense-v0")`` (Gymnasium imports the
module before the ``:``). Both ids have a string ``entry_point`` (:class:`odg_env.envs.team.ODGTeamEnv`)
and ``vector_entry_point`` (:class:`odg_env.envs.team_vector.ODGTeamVectorEnv`); ``max_episode_steps`` is left
unset because the envs truncate on their own at ``max_cycles`` (a ``TimeLimit`` would duplicate it).
"""

from __future__ import annotations

import gymnasium

#: Registered id -> the learner team.
ENV_IDS: dict[str, str] = {
    "odg_env/ODG-Defense-v0": "defender",
    "odg_env/ODG-Attack-v0": "attacker",
}


def register_envs() -> None:
    """Register :data:`ENV_IDS` with Gymnasium; ids already registered are left alone."""
    for env_id, team in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="odg_env.envs.team:ODGTeamEnv",
            vector_entry_point="odg_env.envs.team_vector:ODGTeamVectorEnv",
            kwargs={"team": team},
        )


register_envs()
