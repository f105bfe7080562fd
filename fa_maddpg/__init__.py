"""FA-MADDPG (Li et al. 2023), the MADDPG baseline and a masked variant for the ODG game.

Modules: :mod:`~fa_maddpg.config` (``TrainConfig``), :mod:`~fa_maddpg.networks` (stacked per-agent
MLPs), :mod:`~fa_maddpg.buffer` (replay buffer and the storage rules of the three algorithms),
:mod:`~fa_maddpg.maddpg` (batched updates), :mod:`~fa_maddpg.looped` (the same math as a per-agent loop),
:mod:`~fa_maddpg.train`, :mod:`~fa_maddpg.evaluate`, :mod:`~fa_maddpg.checkpoint`,
:mod:`~fa_maddpg.policy` (trained actors as team policies), :mod:`~fa_maddpg.reproduce`,
:mod:`~fa_maddpg.plots` and :mod:`~fa_maddpg.cli` (``fa-maddpg train | evaluate | reproduce | plot``).
"""

from fa_maddpg.config import ALGORITHMS, TrainConfig
from fa_maddpg.train import train

__all__ = ["ALGORITHMS", "TrainConfig", "train"]
