"""Team policies and their evaluation.

- :mod:`odg_env.eval.policy`: the team-policy protocol and the one resolver of policy specs;
- :mod:`odg_env.eval.scripted`: the scripted reference policies (the anchors);
- :mod:`odg_env.eval.stats`: intervals for means and rates (bootstrap, Wilson, Clopper-Pearson), paired
  differences, seed aggregates (rliable), ranks that show ties;
- :mod:`odg_env.eval.ratings`: Bradley-Terry ratings and Nash averaging of a defenders-by-attackers matrix;
- :mod:`odg_env.eval.runner`: batched evaluation of a defender policy against an attacker policy;
- :mod:`odg_env.eval.leaderboard`: submitted policies ranked against the anchors.
"""
