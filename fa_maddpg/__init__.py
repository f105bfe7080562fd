"""FA-MADDPG (Li et al. 2023), the MADDPG baseline and a masked variant for the ODG game.

Every agent of both teams has its own actor (its observation -> a 2-D force through ``tanh``) and its
own centralized critic over all agents' observations and actions, opponents included; target networks
with soft updates; centralized training, decentralized execution. The three algorithms differ only in
the crash mode they train in and in what they store (:mod:`fa_maddpg.buffer`):

| algorithm   | trains in    | replay buffer                                                         |
|-------------|--------------|-----------------------------------------------------------------------|
| `fa_maddpg` | `"freeze"`   | only each episode's transitions up to its first crash (Algorithm 1)   |
| `maddpg`    | `"continue"` | everything (the paper's "agents still run normally after a collision") |
| `masked`    | `"freeze"`   | everything, frozen agents as a sentinel input, their losses masked    |

All three are evaluated the same way, in ``"freeze"`` (:mod:`fa_maddpg.evaluate`).

Decisions the paper leaves open (each documented where it is made):

- episode length: the game's ``max_cycles=25`` (MPE); exploration: Gaussian noise, sigma 0.1, on the
  ``tanh`` action, clipped to ``[-1, 1]``;
- from the original MADDPG code: updates start once the buffer holds ``batch_size * max_cycles``
  transitions, one update after every 100 *environment steps* (the paper says "samples added to the
  buffer", which for FA-MADDPG would be fewer), gradients clipped to norm 0.5 per weight tensor, uniform
  sampling with replacement; unlike that code, targets start as copies of the online networks, all
  agents are updated simultaneously on one shared minibatch, and the actor regulariser is off by
  default (``actor_reg=1e-3`` restores it);
- FA-MADDPG's crash transition is kept with every agent done (``strict_crash_transition=True`` drops
  it); timeouts are truncations and bootstrap;
- the "average reward of all normal agents" is the mean over all agents of each agent's summed reward
  over the steps in which it was alive.

Modules: :mod:`~fa_maddpg.config` (``TrainConfig``), :mod:`~fa_maddpg.networks` (stacked per-agent
MLPs), :mod:`~fa_maddpg.buffer` (replay buffer and storage rules), :mod:`~fa_maddpg.maddpg` (batched
updates), :mod:`~fa_maddpg.looped` (the same math as a per-agent loop), :mod:`~fa_maddpg.train`,
:mod:`~fa_maddpg.evaluate`, :mod:`~fa_maddpg.checkpoint`, :mod:`~fa_maddpg.policy` (trained actors
as team policies), :mod:`~fa_maddpg.reproduce`, :mod:`~fa_maddpg.plots` and :mod:`~fa_maddpg.cli`
(``fa-maddpg train | evaluate | reproduce | plot``).

Example:
    >>> from fa_maddpg import TrainConfig, train
    >>> cfg = TrainConfig(algorithm="fa_maddpg", scenario="3v3", episodes=8000, out_dir="runs/fa")
    >>> summary = train(cfg)  # doctest: +SKIP
"""

from fa_maddpg.config import ALGORITHMS, TrainConfig
from fa_maddpg.train import train

__all__ = ["ALGORITHMS", "TrainConfig", "train"]
