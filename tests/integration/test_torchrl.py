"""TorchRL on the ODG: ``PettingZooWrapper`` (Parallel, AEC), ``GymEnv`` and ``GymWrapper``.

Each wrapper passes TorchRL's own ``check_env_specs`` and a 100-step rollout with resets; the Parallel
rollouts are replayed action by action on a plain ODG env, which must give the same observations,
rewards and episode ends. Run with ``pytest -m integration`` in a venv with the torchrl extra.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _helpers import load_example, run_example
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import odg_env

pytestmark = pytest.mark.integration

GROUPS = {
    "defender": ["defender_0", "defender_1", "defender_2"],
    "attacker": ["attacker_0", "attacker_1", "attacker_2"],
}


def _wrapper(use_mask: bool, seed: int = 3) -> PettingZooWrapper:
    """The example's Parallel env: use_mask=True on the plain env, False on fixed_roster."""
    return load_example("torchrl_pettingzoo").make_env("parallel", use_mask=use_mask, preset="3v3", seed=seed)


def _random_policy(env, seed: int):
    """A policy for ``env.rollout`` drawing uniform actions from its own generator (reproducible)."""
    gen = torch.Generator().manual_seed(seed)

    def policy(td):
        for group, names in env.group_map.items():
            td[group, "action"] = torch.rand((len(names), 2), generator=gen) * 2 - 1
        return td

    return policy


def _replay(rollout, use_mask: bool, seed: int) -> tuple[int, int]:
    """Step a plain env with the rollout's actions; compare everything. Returns (episodes, crashes)."""
    par = odg_env.parallel_env(preset="3v3")
    env = par if use_mask else odg_env.fixed_roster(par)
    obs, _ = env.reset(seed=seed)
    episodes = crashes = 0
    for t in range(rollout.batch_size[0]):
        step = rollout[t]
        for group, names in GROUPS.items():  # the observation the action was chosen on
            for i, a in enumerate(names):
                if a in env.agents:
                    np.testing.assert_allclose(
                        step[group, "observation"][i].numpy(), obs[a], rtol=0, atol=1e-6
                    )
                if use_mask:
                    assert bool(step[group, "mask"][i]) == (a in env.agents), (t, a)
        actions = {
            a: step[group, "action"][i].numpy()
            for group, names in GROUPS.items()
            for i, a in enumerate(names)
        }
        obs, rew, term, trunc, infos = env.step({a: actions[a] for a in env.agents})
        nxt = step["next"]
        for group, names in GROUPS.items():
            for i, a in enumerate(names):
                if a in rew:
                    assert float(nxt[group, "reward"][i]) == pytest.approx(rew[a], abs=1e-5), (t, a)
                    assert bool(nxt[group, "terminated"][i]) == term[a], (t, a)
                    assert bool(nxt[group, "truncated"][i]) == trunc[a], (t, a)
                    crashes += bool(infos[a]["crashed"])
                else:  # frozen before this step: zero reward, done
                    assert float(nxt[group, "reward"][i]) == 0.0
                    assert bool(nxt[group, "done"][i])
        ended = not env.agents
        assert bool(nxt["done"]) == ended, t
        if ended:
            episodes += 1
            obs, _ = env.reset()
    return episodes, crashes


@pytest.mark.parametrize("use_mask", [True, False], ids=["mask", "fixed_roster"])
def test_parallel_wrapper_matches_the_env(use_mask):
    env = _wrapper(use_mask)
    check_env_specs(env)
    assert env.group_map == GROUPS
    td0 = env.reset(seed=11)
    rollout = env.rollout(
        100, _random_policy(env, 0), auto_reset=False, tensordict=td0, break_when_any_done=False
    )
    assert rollout.batch_size == torch.Size([100])
    episodes, crashes = _replay(rollout, use_mask, seed=11)
    assert episodes >= 100 // 25  # max_cycles 25: at least one episode end per 25 steps
    assert episodes == int(rollout["next", "done"].sum())
    assert crashes > 0  # random play crashes agents in 100 steps, so the masks above were exercised


def test_parallel_without_mask_needs_a_fixed_roster():
    """Without fixed_roster, a crash removes an agent, which TorchRL refuses without use_mask."""
    torch.manual_seed(0)  # TorchRL draws the rollout's random actions from torch's global generator
    env = PettingZooWrapper(odg_env.parallel_env(preset="3v3"), use_mask=False, done_on_any=False, seed=0)
    with pytest.raises(ValueError, match="use_mask=True"):
        env.rollout(2000, break_when_any_done=False)  # 80 episodes: the first crash raises


def test_aec_wrapper():
    """The AEC API on the fixed roster (TorchRL's AEC step reads every observable agent's reward)."""
    torch.manual_seed(0)  # TorchRL draws the rollout's random actions from torch's global generator
    env = load_example("torchrl_pettingzoo").make_env("aec", preset="3v3", seed=0)
    check_env_specs(env)
    rollout = env.rollout(3000, break_when_any_done=False)  # 20 episodes: crashes happen in some
    assert rollout.batch_size == torch.Size([3000])
    down = sum(int(rollout["next", a, "info", "down"].sum()) for a in env.possible_agents)
    assert down > 0  # agents crashed and stayed in the roster, where the plain AEC env would drop them
    # AEC: one agent acts per step (TorchRL's default AEC groups are one per agent).
    acting = torch.stack([rollout[a, "mask"].squeeze(-1) for a in env.possible_agents], dim=-1)
    assert (acting.sum(-1) <= 1).all()
    assert int(rollout["next", "done"].sum()) >= 1


def test_aec_without_mask_is_refused_by_torchrl():
    with pytest.raises(ValueError, match="use_mask=True"):
        PettingZooWrapper(odg_env.env(preset="3v3"), use_mask=False)


@pytest.mark.parametrize("api", ["gym", "gym-wrapper"])
@pytest.mark.parametrize("env_id", ["odg_env/ODG-Defense-v0", "odg_env/ODG-Attack-v0"])
def test_gym_env_and_wrapper(api, env_id):
    env = load_example("torchrl_pettingzoo").make_env(api, env_id=env_id, preset="3v4", seed=0)
    check_env_specs(env)
    n_team = 3 if "Defense" in env_id else 4
    assert env.action_spec.shape == torch.Size([n_team, 2])
    rollout = env.rollout(100, break_when_any_done=False)
    assert rollout["observation"].shape[:2] == torch.Size([100, n_team])
    ends = rollout["next", "done"].squeeze(-1)
    assert int(ends.sum()) >= 100 // 25
    assert torch.equal(rollout["next", "terminated"] | rollout["next", "truncated"], rollout["next", "done"])


@pytest.mark.parametrize("args", [[], ["--api", "aec"]], ids=["parallel", "aec"])
def test_example_script(args):
    out = run_example("torchrl_pettingzoo.py", "--steps", "100", *args)
    assert "100 steps" in out
