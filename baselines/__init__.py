"""Stable-Baselines3 baselines for the ODG, trained through SuperSuit (``odg_baselines``).

The repository folder ``baselines/`` installs as the package ``odg_baselines``: a top-level module
named ``baselines`` would collide with the well-known package of that name.

- :mod:`odg_baselines.team_env`: one team of the fixed-roster ParallelEnv against a fixed opponent
  policy, and the SuperSuit vector env (one slot per learner agent) that SB3 trains on;
- :mod:`odg_baselines.vec_env`: :class:`~odg_baselines.vec_env.ODGVecEnv`, an SB3 ``VecEnv`` over the
  native Gymnasium vector env (``make_vec(..., vectorization_mode="vector_entry_point")``): SB3 trains
  on one simulator of many worlds (``make_sb3_vec_env``);
- :mod:`odg_baselines.sb3_ippo`: independent PPO learners with one shared policy per team (IPPO with
  parameter sharing): ``train_team``, SB3 zip save/load, and export as a team policy object
  (``act(obs)`` of :mod:`odg_env.eval.policy`). ``odg-baselines --team attacker`` (or
  ``python -m odg_baselines``).

Needs the ``baselines`` extra: ``pip install "odg-env[baselines]"``. Without it, importing either
module raises a ``ModuleNotFoundError`` that names the extra, and ``odg-baselines`` prints it as one
error line (exit status 2).
"""
