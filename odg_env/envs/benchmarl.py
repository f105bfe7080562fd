"""The ODG as a BenchMARL task: BenchMARL's algorithms (MAPPO, IPPO, MADDPG, ...) on the game.

Needs the benchmarl extra (``pip install "odg-env[benchmarl]"``); ``import odg_env`` does not import this
module. :class:`ODGTask` is a BenchMARL ``TaskClass``: pass it wherever BenchMARL takes a task::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig
    from odg_env.envs.benchmarl import ODGTask

    task = ODGTask.make(preset="3v3", max_cycles=25)  # any ODGConfig field
    Experiment(task, MappoConfig.get_from_yaml(), MlpConfig.get_from_yaml(), seed=0,
               config=ExperimentConfig.get_from_yaml()).run()

The env is TorchRL's ``PettingZooWrapper`` around :func:`odg_env.fixed_roster` of the Parallel env (a
crashed agent keeps its slot with a zero observation and reward 0 until the episode ends, so BenchMARL's
algorithms, which expect a constant set of agents, need no mask). The agents form two groups,
``defender`` and ``attacker``, each with its own networks; the global state (``env.state()``) is given
to the critics that use one (MAPPO, MADDPG). Actions are continuous only. The infos of the step contract
(``step``, ``crashed``, ``hit_target``, ``collisions``, ``outcome``, and fixed_roster's ``down``) are each
group's ``info`` entries.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

from odg_env._extras import raise_missing_extra
from odg_env.config import ODGConfig
from odg_env.envs.fixed_roster import fixed_roster
from odg_env.envs.parallel import parallel_env

try:  # the benchmarl extra
    from benchmarl.environments.common import TaskClass
    from torchrl.data import Composite
    from torchrl.envs import EnvBase, PettingZooWrapper
except ModuleNotFoundError as err:
    raise_missing_extra(err, "benchmarl", "odg_env.envs.benchmarl")

__all__ = ["ODGTask"]


class ODGTask(TaskClass):  # type: ignore[misc]
    """The ODG as a BenchMARL task; ``config`` holds :class:`~odg_env.ODGConfig` fields.

    Args:
        name: The task's name in BenchMARL's logs and folders.
        config: Keyword arguments of :func:`odg_env.parallel_env` (``preset``, ``n_defenders``,
            ``max_cycles``, ``crash_mode``, ...), checked when the task is made.
    """

    def __init__(self, name: str = "ODG", config: dict[str, Any] | None = None) -> None:
        config = dict(config or {})
        env = parallel_env(**config)  # a bad field raises here, naming it, not inside BenchMARL
        self.odg_config: ODGConfig = env.config
        env.close()
        super().__init__(name=name, config=config)

    @classmethod
    def make(cls, name: str = "ODG", **config: Any) -> ODGTask:
        """``ODGTask(name, config)`` with the config as keywords."""
        return cls(name=name, config=config)

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        """A function that makes one TorchRL env of the task (BenchMARL batches it in a ``SerialEnv``)."""
        if not continuous_actions:
            raise ValueError("the ODG has continuous actions only (continuous_actions=False was asked)")
        config = copy.deepcopy(self.config)

        def make_env() -> EnvBase:
            return PettingZooWrapper(
                fixed_roster(parallel_env(**config)),
                use_mask=False,
                done_on_any=False,
                return_state=True,
                categorical_actions=True,
                seed=seed,
                device=device,
            )

        return make_env

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(self.odg_config.max_cycles)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(env.group_map)

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_entries(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return self._group_entries(env, "info")

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return "odg"

    def _group_entries(self, env: EnvBase, key: str) -> Composite:
        """The observation spec with only ``key`` left in each group (and no global state)."""
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            group_spec = spec[group]
            for k in list(group_spec.keys()):
                if k != key:
                    del group_spec[k]
        if "state" in spec.keys():  # noqa: SIM118 (a torchrl Composite, not a dict)
            del spec["state"]
        return spec
