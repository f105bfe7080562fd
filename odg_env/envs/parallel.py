"""
# ODG: the crash-tolerant multi-agent offensive-defensive game

| Import               | `from odg_env import odg_v0`                              |
|----------------------|-----------------------------------------------------------|
| Actions              | Continuous                                                |
| Parallel API         | Yes                                                       |
| Manual Control       | No                                                        |
| Agents               | `agents= ['defender_0', ..., 'attacker_0', ...]`          |
| Agents               | `n_defenders + n_attackers` (3 + 3 by default)            |
| Action Shape         | `(2,)`                                                    |
| Action Values        | `Box(-1.0, 1.0, (2,), float32)`                           |
| Observation Shape    | `(4 + 2 (N - 1),)`, `(4 + 3 (N - 1),)` with `alive_flags` |
| Observation Values   | `(-inf, inf)`                                             |
| State Shape          | `(5 N + 2,)`                                              |

The game of Li et al. (2023), *The Study of Crash-Tolerant, Multi-Agent Offensive and Defensive Games
Using Deep Reinforcement Learning* (Electronics 12, 327). On a 2-D plane, `n_attackers` attacking agents
try to hit a fixed target while `n_defenders` defending agents try to intercept them. All agents are
circles. A defender and an attacker that touch both crash; a crashed agent is *frozen*: it stays where
it is, takes no more part in the game and its teammates see it as the sentinel `(-1, -1)`.

Presets for the paper's Table 2: `preset="3v3"`, `"3v4"`, `"3v5"`, `"4v3"` (defenders v attackers);
any other sizes through `n_defenders` and `n_attackers`.

### Agents

The global agent order is `defender_0 ... defender_{n-1}, attacker_0 ... attacker_{m-1}`: it is the
order of `possible_agents`, of the global state and of every batched array.

### Action space

`Box(-1, 1, (2,), float32)`: the force `(F_x, F_y)` of the paper's equation (1), as a fraction of
`max_force` on each axis. Actions outside `[-1, 1]` are clipped (the MPE2 and Gymnasium `ClipAction`
convention); NaN or infinite actions and a shape other than `(2,)` raise a `ValueError` naming the
agent, actions that are not real numbers (bools, strings, complex numbers, object arrays, `None`) a
`TypeError` naming it. The Parallel env's `step` takes an action for each agent in `agents`; actions of
agents that are already done are ignored (as PettingZoo's `aec_to_parallel` does; TorchRL's
`PettingZooWrapper` sends one for every agent), a name outside `possible_agents` raises a `ValueError`.
The AEC env checks each action at its agent's `step`; an agent that is done takes `None`.

Seeds: `reset(seed=...)` takes a non-negative int (numpy ints too) or `None`; anything else raises a
`TypeError` naming `seed` (a negative int a `ValueError`).

### Observation space

Agent `i` observes, as float32:

| slice                     | content                                                          |
|---------------------------|------------------------------------------------------------------|
| `[0:2]`                   | own position relative to the target                              |
| `[2:4]`                   | own velocity                                                     |
| `[4:4 + 2 (N - 1)]`       | positions relative to the target of the other `N - 1` agents     |
| `[4 + 2 (N - 1):]`        | with `alive_flags=True`: one alive bit per other agent           |

The other agents come in a fixed order: teammates in index order (skipping `i`), then opponents in index
order. For `defender_1` of a 3v3 game: `defender_0, defender_2, attacker_0, attacker_1, attacker_2`.
A crashed (frozen) agent's entry is the `sentinel`, `(-1, -1)` by default (the paper's convention).
Since `(-1, -1)` is also a reachable relative position, `alive_flags=True` makes death unambiguous.

### State

`state()` returns, as float32, `(x, y, vx, vy, alive)` of every agent in global order (absolute
positions; a frozen agent keeps its frozen position and has zero velocity), then the target's `(x, y)`.

### Dynamics

A double integrator (paper eq. 1) stepped by MPE's semi-implicit Euler scheme. In every step, in
this order:

1. `force = clip(action, -1, 1) * max_force` for each live agent;
2. plus the MPE soft contact force `contact_force * d / |d| * softplus(-(|d| - r_sum) / margin) * margin`
   between live agents of a pair kind that does not crash (same-team pairs by default), and between
   defenders and the target (`target_collides`), all at the pre-step positions;
3. `v <- v (1 - damping) + force / mass * dt`, then `|v|` clipped to `max_speed`;
4. `p <- p + v dt` (the new velocity moves the agent).

Contacts, crashes, hits and rewards are then evaluated at the new positions. Agents are not confined
to the canvas (as in MPE); the canvas only bounds the initial positions.

Initial state: at every reset the target (if `random_target`) and then every agent, in global order,
are placed uniformly in `[-canvas, canvas]^2` so that no two circles overlap; velocities are zero.

### Collisions and crash handling

Two agents touch when their centre distance is below the sum of their radii; an attacker *hits* the
target when its distance to the target is below its radius plus `target_radius`. Which pairs crash is
`crash_pairs` (default: defender-attacker pairs only; same-team contact is a soft push).

`crash_mode="freeze"` (default, the paper's frozen agent): an agent that crashes is terminated on the
step it crashes (and gets that step's reward, collision term included), then removed from `agents` (the
PettingZoo convention). It stays where it froze with zero velocity, exerts and receives no forces,
collides with nothing, takes no actions and gets no more reward; other agents observe the sentinel.

`crash_mode="continue"` (the assumption of the paper's MADDPG baseline: agents "run normally" after a
collision): contacts give the same rewards but nobody crashes or leaves. The physics is the same as in
`"freeze"` mode: a pair that would crash exerts no contact force, so the two agents pass through each
other, and every step in which they overlap scores the collision terms again.

### Rewards

Paper equations (5)-(7). With `d` the Euclidean distance at the end of the step and `j` running over the
opponents alive at the *start* of the step:

- attacker `i`: `r = -d(i, target) + min_j d(i, defender_j) + 5 [i hits the target] - 5 [i touches a
  defender]`;
- defender `i`: `r = min_j d(target, attacker_j) - 5 [an attacker hits the target]
  - sum_j d(i, attacker_j) - 1 [i touches an attacker]`;
- eq. (7), `shared_defender_reward=True`: every defender receives the mean of these defender rewards
  over the defenders alive at the start of the step.

Choices the paper leaves open: each collision term is paid once per step however many contacts cause
it; the minimum over an empty set (every defender frozen) contributes 0; agents frozen before the step
get no reward (PettingZoo removes them). The five magnitudes are parameters.

### Episode end

- An attacker hits the target: every live agent terminates, outcome `attackers_win` (this wins even if
  that attacker is intercepted in the same step).
- Every attacker has crashed: every live agent terminates, outcome `defenders_win`.
- `max_cycles` steps (default 25) without either: every live agent is truncated, outcome `timeout`.
  An agent that crashes on that last step is terminated *and* truncated.

A crashed agent's velocity is zeroed on the step it crashes, so its last observation shows zero velocity.
Stepping after the episode has ended raises a `RuntimeError`.

### Step contract

What `reset` and `step` return is read unchanged by PettingZoo's own tools, SuperSuit (through
`fixed_roster`), TorchRL's `PettingZooWrapper` and RLlib's `ParallelPettingZooEnv`:

- The keys of `observations`, `rewards`, `terminations`, `truncations` and `infos` are the agents live
  at the start of the step (`agents` before the call); an agent that terminates or is truncated is
  then removed from `agents`.
- The final step ends the episode for every agent still present in one sense: on a win
  (`attackers_win`, `defenders_win`) every one of them has `terminated=True`; on the `max_cycles`
  timeout every one of them has `truncated=True`, and one that crashes on that very step has
  `terminated=True` as well. So `all(terminations.values())` or `all(truncations.values())` holds on
  the last step and on no earlier one (RLlib's `__all__` and TorchRL's done flags are exactly these).
  Both flags at once is what Gymnasium's own `TimeLimit` wrapper returns when a terminal state falls on
  the last allowed step ("terminated" says the agent reached a terminal state of the game, which a
  crash is: no bootstrapping from a frozen agent; "truncated" says the time limit cut the episode), and
  PettingZoo's API reads an agent as done when either flag is set. Before the last step an agent that
  crashes is terminated only.
- `infos[agent]` holds the same keys with numeric values at `reset` and at every step, for every
  agent (the keys are `odg_env.envs.parallel.INFO_KEYS`):

  | key          | type   | value                                                                  |
  |--------------|--------|------------------------------------------------------------------------|
  | `step`       | `int`  | steps played in the episode (0 at reset)                               |
  | `crashed`    | `bool` | the agent crashed on this step                                         |
  | `hit_target` | `bool` | the agent (an attacker) hit the target on this step                    |
  | `collisions` | `int`  | its contacts this step that crash (by `crash_pairs`) or score (a       |
  |              |        | defender-attacker contact), in either crash mode                       |
  | `outcome`    | `int`  | `odg_env.OUTCOMES[outcome]` is its name: 0 `running` until the last    |
  |              |        | step, then 1 `attackers_win`, 2 `defenders_win` or 3 `timeout`         |

  What is static stays out of the infos: an agent's team is in its name (`possible_agents`,
  `defender_i` or `attacker_i`). Whom an agent touched is `env.collided_with` (a dict from each agent
  of the last step to the names of the agents it touched, in global order; empty lists after reset).
  `fixed_roster` adds `down` and `crash_observation`, at reset too.
- SuperSuit's vec env (`pettingzoo_env_to_vec_env_v1`) needs a constant set of agents: give it
  `fixed_roster(parallel_env(...))`. The raw env under it raises
  `odg_env.envs.fixed_roster.NeedsFixedRosterError` (a `RuntimeError` naming `fixed_roster`) at its
  first crash, and so does a step after the end under SuperSuit's `black_death_v3` (which misses the
  end of every ODG episode).

The batched core reports the same per step as arrays (`StepResult.events`: `contacts`, `crashed`,
`hit_target`, `intercepted` for attackers touching a defender, `defender_hit` for defenders touching an
attacker); its `truncated` array keeps the simulator's own meaning (an agent that crashes on the last
step is `terminated` there only).

### Arguments

``` python
odg_v0.parallel_env(n_defenders=3, n_attackers=3, max_cycles=25, crash_mode="freeze",
                    crash_pairs=("defender-attacker",), agent_radius=0.05, target_radius=0.1,
                    mass=1.0, max_force=3.0, max_speed=1.0, dt=0.1, damping=0.25,
                    contact_force=100.0, contact_margin=1e-3, target_collides=True,
                    target_position=(0.0, 0.0), random_target=False, canvas=1.0,
                    sentinel=(-1.0, -1.0), alive_flags=False, shared_defender_reward=True,
                    target_hit_reward=5.0, intercept_penalty=5.0, defender_target_penalty=5.0,
                    defender_collision_penalty=1.0, preset=None, render_mode=None)
```

Every keyword is a field of `odg_env.ODGConfig` (or pass `config=ODGConfig(...)`); a bad value raises a
`ValueError` naming the field, a value of the wrong type a `TypeError` naming it, and an unknown name a
`TypeError` (`got an unexpected keyword argument 'name'`, Python's convention).

Every number has a documented range, chosen so that everything derived from it stays finite in
float32 (the `ODGConfig` docstring and `odg_env.config.RANGES`):

| parameter                                   | range                          |
|---------------------------------------------|--------------------------------|
| `n_defenders`, `n_attackers`                | 1 to 1000 each                 |
| `max_cycles`                                | 1 to 1,000,000                 |
| `agent_radius`, `target_radius`             | 1e-4 to 1e3                    |
| `canvas`                                    | 1e-3 to 1e4                    |
| `mass`                                      | 1e-3 to 1e3                    |
| `max_force`, `max_speed`                    | 1e-6 to 1e4                    |
| `dt`                                        | 1e-4 to 10                     |
| `damping`                                   | 0 to 1 (1 excluded)            |
| `contact_force`                             | 1e-6 to 1e6                    |
| `contact_margin`                            | 1e-6 to 1e2                    |
| `target_position`, `sentinel`               | each coordinate in [-1e4, 1e4] |
| the four reward and penalty magnitudes      | -1e6 to 1e6                    |

The agents and the target may cover at most 40% of the canvas. Team sizes: a step costs `O(N^2)` in
the number of agents `N` (pairwise contacts): one 3v3 step takes well under a millisecond, a 100v100
step several milliseconds and a 300v300 step tens of milliseconds on one CPU core; the batched core refuses a batch whose memory estimate exceeds the memory
available (`odg_env.sim.estimate_memory`), with the estimate. `agent_radius`, `mass`, `max_force` and `max_speed` take one
number or a `(defenders, attackers)` pair. Defaults the paper fixes: the reward terms, the sentinel, the
shared defender reward, equal radii and masses. Defaults from MPE (`simple_tag`) where the paper is silent:
`dt`, `damping`, contact constants, `max_cycles`, radius `0.05`; our choices: `target_radius=0.1`,
`max_force=3.0` and `max_speed=1.0` for both teams.

### Version History

* v0, unreleased (breaking): the step contract above. Infos hold the same numeric keys at reset
  and every step (`step`, `crashed`, `hit_target`, `collisions`, `outcome` as an int code); the string
  `team` and the list `collided_with` left them (`env.collided_with` has the names). An agent that
  crashes on the `max_cycles` step is terminated and truncated.
* v0: Initial release (odg-env 0.1.0).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from odg_env.config import ODGConfig, make_config
from odg_env.envs._common import REAL_KINDS, OneWorldShell, check_render_mode, check_seed
from odg_env.envs._supersuit import check_stepped_after_end, check_supersuit_driver
from odg_env.render.renderer import RENDER_MODES, LazyRenderer
from odg_env.sim import BatchedODG
from odg_env.sim.state import RUNNING, TIMEOUT, Events

AgentID = str
#: The keys of every ``infos[agent]`` dict, at reset and at every step (see "Step contract").
INFO_KEYS: tuple[str, ...] = ("step", "crashed", "hit_target", "collisions", "outcome")
#: What ``ParallelEnv.step`` returns: observations, rewards, terminations, truncations, infos.
ParallelStep = tuple[
    dict[AgentID, NDArray[np.float32]],
    dict[AgentID, float],
    dict[AgentID, bool],
    dict[AgentID, bool],
    dict[AgentID, dict[str, Any]],
]


class ODGParallelEnv(OneWorldShell, ParallelEnv[AgentID, NDArray[np.float32], NDArray[np.float32]]):
    """PettingZoo ``ParallelEnv`` of the ODG; see the module docstring for the full documentation."""

    metadata: ClassVar[dict[str, Any]] = {
        "name": "odg_v0",
        "render_modes": list(RENDER_MODES),
        "is_parallelizable": True,
        "render_fps": 10,
    }

    def __init__(
        self, config: ODGConfig | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        self.config = make_config(config, **kwargs)
        self.render_mode = check_render_mode(render_mode)
        self.sim = BatchedODG(self.config, num_worlds=1)
        c = self.config
        self.possible_agents: list[AgentID] = c.agent_names
        self.agents: list[AgentID] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        # The agents of the last reset or step and their contact rows (env.collided_with reads them).
        self._last_agents: list[AgentID] = []
        self._events: Events | None = None
        obs_space = spaces.Box(-np.inf, np.inf, (c.obs_dim,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        # One space object per agent (PettingZoo requires the same object on every call, and separate
        # objects so that each agent's action space can be seeded on its own).
        self.observation_spaces = {a: _copy_box(obs_space) for a in self.possible_agents}
        self.action_spaces = {a: _copy_box(act_space) for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (c.state_dim,), np.float32)
        # (1, N, 2) actions, laid out world-last in memory as the kernels read them.
        self._actions = np.zeros((2, c.n_agents, 1)).T
        self._renderer = LazyRenderer(
            self.config, render_mode, self.metadata["render_fps"], "when making the env"
        )

    def observation_space(self, agent: AgentID) -> spaces.Space[Any]:
        return self.observation_spaces[agent]

    def action_space(self, agent: AgentID) -> spaces.Space[Any]:
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[AgentID, NDArray[np.float32]], dict[AgentID, dict[str, Any]]]:
        obs = self.sim.reset(seed=check_seed(seed))[0]
        self.agents = self.possible_agents[:]
        self._last_agents, self._events = self.agents, None
        infos = {a: _info(0, False, False, 0, RUNNING) for a in self.agents}
        if self.render_mode == "human":
            self.render()
        return {a: obs[self._index[a]] for a in self.agents}, infos

    def step(self, actions: dict[AgentID, Any]) -> ParallelStep:
        if not self.agents:
            check_stepped_after_end()  # SuperSuit's black death missed the end: say so, naming fixed_roster
            raise RuntimeError("the episode has ended (or reset() was never called); call reset() first")
        live = self.agents
        index = self._index
        batch = self._actions  # (1, N, 2) float64; frozen agents' rows stay 0 (the simulator ignores them)
        # Fast path for well-formed input; anything unusual goes through _fill_actions (outside the
        # except block, so an error is reported alone), which raises the precise error.
        checked = False
        try:
            if isinstance(actions, dict) and len(actions) == len(live):
                arr = np.asarray([actions[a] for a in live])
                # (math.isfinite over a list is cheaper than np.isfinite(...).all() for a dozen values.)
                if (
                    arr.dtype.kind in REAL_KINDS
                    and arr.shape == (len(live), 2)
                    and all(map(math.isfinite, arr.ravel().tolist()))
                ):
                    if len(live) == len(index):  # everyone alive, in global order: arr is the batch
                        batch[0] = arr
                    else:
                        batch.fill(0.0)
                        batch[0, [index[a] for a in live]] = arr
                    checked = True
        except (KeyError, TypeError, ValueError):
            checked = False
        if not checked:
            batch.fill(0.0)
            self._fill_actions(actions)
        # Every action was checked here (real, finite, shape (2,)), each error naming its agent.
        out = self.sim._step_checked(batch)
        ev = out.events
        obs = out.obs[0]
        # (The one world's values as Python lists and numbers: tolist()[0] and item() of the (1, ...)
        # arrays, which is cheaper than taking a view of the world first.)
        rew = out.rewards.tolist()[0]
        term = out.terminated.tolist()[0]
        trunc = out.truncated.tolist()[0]
        crashed = ev.crashed.tolist()[0]
        hit = ev.hit_target.tolist()[0]
        collisions = ev.collisions.tolist()[0]
        self._last_agents, self._events = live, ev  # (collided_with builds the contacts when asked)
        code = out.outcome.item()
        step = self.sim.steps.item()
        if len(live) == len(index):  # everyone alive: the rows are the agents
            rows = obs  # (zip below stops at the last agent: it asks for no row past it)
        else:
            pick = [index[a] for a in live]
            rows = [obs[i] for i in pick]
            rew, term, trunc, crashed, hit, collisions = (
                [x[i] for i in pick] for x in (rew, term, trunc, crashed, hit, collisions)
            )
        # (zip without strict=: every sequence has an entry per live agent, and the keyword would cost
        # more than the dict built.)
        observations = dict(zip(live, rows))  # noqa: B905
        rewards = dict(zip(live, rew))  # noqa: B905
        terminations = dict(zip(live, term))  # noqa: B905
        # A timeout truncates every agent present (and one that crashed on it is terminated too).
        truncations = dict.fromkeys(live, True) if code == TIMEOUT else dict(zip(live, trunc))  # noqa: B905
        infos = {
            a: {"step": step, "crashed": c, "hit_target": h, "collisions": k, "outcome": code}
            for a, c, h, k in zip(live, crashed, hit, collisions)  # noqa: B905
        }
        if True in term or True in trunc:
            self.agents = [a for a, t, u in zip(live, term, trunc, strict=False) if not (t or u)]
            check_supersuit_driver(
                self, self.possible_agents, self.agents, [a for a in live if a not in self.agents]
            )
        else:
            self.agents = live[:]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    @property
    def collided_with(self) -> dict[AgentID, list[AgentID]]:
        """Whom each agent of the last step touched: its contacts that crash or score, by name.

        The keys are the agents of the last ``step`` (or of ``reset``, all with empty lists); the names
        are in global order. ``infos[agent]["collisions"]`` is the length of each list.
        """
        if self._events is None:
            return {a: [] for a in self._last_agents}
        contacts = self._events.contacts[0]
        names = self.possible_agents
        index = self._index
        return {a: [names[j] for j in np.flatnonzero(contacts[index[a]])] for a in self._last_agents}

    def _fill_actions(self, actions: dict[AgentID, Any]) -> None:
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict from agent name to action, got {type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        # Actions of agents that are done are ignored (PettingZoo's aec_to_parallel does the same, and
        # TorchRL's PettingZooWrapper sends an action for every agent of a group); unknown names raise.
        unknown = [a for a in actions if a not in self._index]
        if missing:
            raise ValueError(f"no action given for live agents {missing}")
        if unknown:
            raise ValueError(f"actions given for unknown agents {unknown}; agents are {self.possible_agents}")
        for a in self.agents:
            self._actions[0, self._index[a]] = self.check_action(a, actions[a])

    def check_action(self, agent: AgentID, action: Any) -> NDArray[np.float64]:
        """One agent's action as a ``(2,)`` float64 array, or the error that names the agent.

        Raises:
            TypeError: for an action that is not real numbers (bools, strings, complex, objects).
            ValueError: for a shape other than ``(2,)`` or a NaN or infinite action.
        """
        try:
            act = np.asarray(action)
        except (TypeError, ValueError):
            act = np.asarray(None)
        if act.dtype.kind not in REAL_KINDS:  # bools, strings, complex, objects
            raise TypeError(f"action of {agent} must be real numbers, got {action!r}")
        act = act.astype(np.float64)
        if act.shape != (2,):
            raise ValueError(f"action of {agent} must have shape (2,), got shape {act.shape}")
        if not np.isfinite(act).all():
            raise ValueError(f"action of {agent} is not finite: {act.tolist()}")
        return act

    def state(self) -> NDArray[np.float32]:
        return self.sim.state()[0]


def _info(step: int, crashed: bool, hit_target: bool, collisions: int, outcome: int) -> dict[str, Any]:
    """One agent's info dict: the keys of :data:`INFO_KEYS`, numbers only."""
    return {
        "step": step,
        "crashed": crashed,
        "hit_target": hit_target,
        "collisions": collisions,
        "outcome": outcome,
    }


def _copy_box(box: spaces.Box) -> spaces.Box:
    return spaces.Box(box.low, box.high, box.shape, box.dtype)  # type: ignore[arg-type]


def parallel_env(
    config: ODGConfig | None = None, render_mode: str | None = None, **kwargs: Any
) -> ODGParallelEnv:
    """The ODG as a PettingZoo ``ParallelEnv``; keyword arguments are :class:`ODGConfig` fields."""
    return ODGParallelEnv(config=config, render_mode=render_mode, **kwargs)


class ODGAECEnv(parallel_to_aec_wrapper):  # type: ignore[misc]
    """PettingZoo's ``parallel_to_aec`` conversion of :class:`ODGParallelEnv`, checking each action as
    it is given: a bad action raises at the ``step`` of the agent it belongs to (a ``TypeError`` or
    ``ValueError`` naming that agent), not at the last agent's step, and an agent that is done must be
    given ``None`` (a ``ValueError`` naming it otherwise, where PettingZoo asserts).
    """

    env: ODGParallelEnv

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if agent is not None and agent in self.terminations:
            if self.terminations[agent] or self.truncations[agent]:
                if action is not None:
                    raise ValueError(
                        f"{agent} is terminated or truncated: its action must be None, got {action!r}"
                    )
            else:
                action = self.env.check_action(agent, action)
        super().step(action)


def raw_env(config: ODGConfig | None = None, render_mode: str | None = None, **kwargs: Any) -> ODGAECEnv:
    """The ODG as an AEC env without the order-enforcing wrapper."""
    return ODGAECEnv(parallel_env(config, render_mode, **kwargs))


def env(config: ODGConfig | None = None, render_mode: str | None = None, **kwargs: Any) -> Any:
    """The ODG as a PettingZoo AEC env (``parallel_to_aec`` of :func:`parallel_env`, in PettingZoo's
    order-enforcing wrapper), checking every action at its agent's ``step``."""
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    return OrderEnforcingWrapper(raw_env(config, render_mode, **kwargs))


# ``odg_env.env`` is this function (the PettingZoo convention), so ``help(odg_env.env)`` shows its
# docstring: let it carry the documentation of the game, which is this module's docstring (both are
# None under ``python -OO``).
if env.__doc__ and __doc__:
    env.__doc__ += (
        f"\n\nThe documentation of the game (``python -m pydoc odg_env.envs.parallel``):\n{__doc__}"
    )
