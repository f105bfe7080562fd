"""The defender table of BASELINES.md: 3v3 defenders against the scripted and FA-MADDPG attackers.

Every defender policy plays the same 1,000 episodes (seed 20000, as ``odg_baselines.compare``); the
rates carry 95% Wilson intervals (``odg_env.eval.stats.wilson_interval``).

    python results/ppo/defenders_3v3/table.py NAME=SPEC ... --out results/ppo/defenders_3v3/table.json
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from fa_maddpg.policy import load_policy
from odg_env.config import ODGConfig
from odg_env.eval.policy import PolicySpec
from odg_env.eval.runner import evaluate
from odg_env.eval.scripted import InterceptDefenders
from odg_env.eval.stats import wilson_interval
from odg_env.io import write_json_atomic


def rates(
    defenders: PolicySpec, attackers: PolicySpec, env: ODGConfig, episodes: int, seed: int
) -> dict[str, Any]:
    res = evaluate(defenders, attackers, env, episodes=episodes, seed=seed)
    out: dict[str, Any] = {"episodes": res.episodes, "outcomes": res.outcomes}
    for key in ("attackers_win", "defenders_win"):
        k = int(res.outcomes[key])
        out[key] = [k / res.episodes, *wilson_interval(k, res.episodes)]
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("policies", nargs="*", help="NAME=SPEC defender policies")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--seed", type=int, default=20_000)
    p.add_argument("--fa-maddpg", default="results/runs/3v3/fa_maddpg/seed0")
    p.add_argument("--no-anchors", action="store_true", help="skip the scripted rows")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    env = ODGConfig.from_kwargs(preset="3v3")
    fa = load_policy(a.fa_maddpg, "attacker")
    specs: dict[str, PolicySpec] = {}
    if not a.no_anchors:
        specs["scripted (assigned)"] = "scripted"
        specs["scripted (nearest, no assignment)"] = InterceptDefenders(env, assignment="nearest")
    specs.update(dict(s.split("=", 1) for s in a.policies))
    table = {"episodes": a.episodes, "seed": a.seed, "fa_maddpg": a.fa_maddpg, "rows": {}}
    for name, spec in specs.items():
        table["rows"][name] = {
            "vs_scripted": rates(spec, "scripted", env, a.episodes, a.seed),
            "vs_fa_maddpg": rates(spec, fa, env, a.episodes, a.seed),
        }
        print(name, json.dumps(table["rows"][name]), flush=True)
    write_json_atomic(a.out, table)


if __name__ == "__main__":
    main()
