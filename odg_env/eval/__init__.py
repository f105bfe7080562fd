"""Team policies and their evaluation.

- :mod:`odg_env.eval.policy`: the team-policy protocol and the one resolver of policy specs;
- :mod:`odg_env.eval.scripted`: the scripted reference policies (the anchors);
- :mod:`odg_env.eval.stats`: bootstrap confidence intervals;
- :mod:`odg_env.eval.runner`: batched evaluation of a defender policy against an attacker policy;
- :mod:`odg_env.eval.leaderboard`: submitted policies ranked against the anchors.
"""
