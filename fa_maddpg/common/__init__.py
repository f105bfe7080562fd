"""The training machinery shared by every trainer of the project, independent of the algorithm.

| module                                       | concern                                                         |
|----------------------------------------------|-----------------------------------------------------------------|
| :mod:`~fa_maddpg.common.interface`           | :class:`Trainer` and :class:`RunConfig`: what the machinery needs of a trainer |
| :mod:`~fa_maddpg.common.run_dir`             | the run folder (config.json, log.jsonl, ckpt-*/ ...), its lock, its cleanup, the grid layout |
| :mod:`~fa_maddpg.common.checkpoint`          | atomic files; crash-safe checkpoint folders with a verified manifest; simulator state |
| :mod:`~fa_maddpg.common.faults`              | the fault-injection test hook (``FA_MADDPG_FAULT``)              |
| :mod:`~fa_maddpg.common.logs`                | the per-episode JSON Lines log: append, sync, cut back on resume, pack |
| :mod:`~fa_maddpg.common.episodes`            | running-episode accumulators and the log record of an episode    |
| :mod:`~fa_maddpg.common.seeding`             | the independent seed streams of a run                            |
| :mod:`~fa_maddpg.common.evaluation`          | the execution evaluation of a run; mean and CI over seeds        |
| :mod:`~fa_maddpg.common.plots`               | the paper's Figures 4, 6 and 7 from run directories              |
| :mod:`~fa_maddpg.common.grid`                | scenarios x algorithms x seeds in worker processes, resumable; aggregation |

None of these modules imports an algorithm, its networks or its config: a trainer (the MADDPG family in
:mod:`fa_maddpg`) keeps its own flat training loop, calls these helpers from it, and hands the grid and
the evaluation a :class:`Trainer` (:data:`fa_maddpg.trainer.TRAINER`). Importing this package imports
neither torch nor matplotlib; the modules that need them import them.
"""

from fa_maddpg.common.interface import RunConfig, Trainer

__all__ = ["RunConfig", "Trainer"]
