"""Stable-Baselines3 baselines for the ODG, trained through SuperSuit.

- :mod:`baselines.team_env`: one team of the fixed-roster ParallelEnv against a fixed opponent policy,
  and the SuperSuit vector env (one slot per learner agent) that SB3 trains on;
- :mod:`baselines.sb3_ippo`: independent PPO learners with one shared policy per team (IPPO with
  parameter sharing): ``train_team``, SB3 zip save/load, and export as a team policy object
  (``act(obs)`` of :mod:`odg_env.eval.policy`). ``python -m baselines.sb3_ippo --team attacker``.

Needs the ``baselines`` extra: ``pip install "odg-env[baselines]"``.
"""
