"""The API shells around the simulator: PettingZoo, Gymnasium and the fixed-roster wrapper.

- :mod:`odg_env.envs.parallel`: the PettingZoo Parallel env and the AEC factories (``odg_v0``); its
  module docstring is the documentation of the game;
- :mod:`odg_env.envs.team`: one team as a Gymnasium env (``odg_env/ODG-Defense-v0``, ``-Attack-v0``);
- :mod:`odg_env.envs.team_vector`: its native batched ``VectorEnv``;
- :mod:`odg_env.envs.fixed_roster`: a constant set of agents for SuperSuit and Stable-Baselines3;
- :mod:`odg_env.envs.registration`: the Gymnasium ids.
"""
