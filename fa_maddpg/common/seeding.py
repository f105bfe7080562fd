"""Seeds of a run: independent streams from one integer, through ``numpy.random.SeedSequence``.

One run seed gives three streams: the seed of the ``torch.Generator`` that initialises the networks, the
``numpy.random.Generator`` of the learner (exploration noise, minibatch sampling) and one seed per
training world (one generator per world, owned by :class:`odg_env.BatchedODG`). A loop that keeps its
data on a torch device draws its exploration noise there, from a fourth stream, :func:`noise_seed`. No
global RNG is used.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Seeds(NamedTuple):
    """The streams of one run seed."""

    torch: int  # seed of the torch.Generator of the network initialisation
    learner: np.random.Generator  # the learner's numpy generator
    worlds: list[int]  # one seed per training world


def seeds(seed: int, num_envs: int) -> Seeds:
    """Independent streams from one seed: torch init seed, the learner's generator, the world seeds.

    Args:
        seed: The run seed (a non-negative int).
        num_envs: Training worlds.

    Raises:
        TypeError, ValueError: for a seed or a world count that is not a non-negative (positive) int.
    """
    for name, value, low in (("seed", seed, 0), ("num_envs", num_envs, 1)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise TypeError(f"{name} must be an int, got {value!r}")
        if value < low:
            raise ValueError(f"{name} must be >= {low}, got {value!r}")
    s_torch, s_learner, s_env = np.random.SeedSequence(seed).spawn(3)
    torch_seed = int(s_torch.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
    world_seeds = [int(s) for s in s_env.generate_state(num_envs, dtype=np.uint32)]
    return Seeds(torch_seed, np.random.default_rng(s_learner), world_seeds)


def noise_seed(seed: int) -> int:
    """The seed of a device ``torch.Generator`` of exploration noise: a fourth stream of ``seed``.

    ``SeedSequence(seed).spawn(4)[3]``, independent of the three of :func:`seeds` (which are the first
    three children of the same sequence, so adding it changed none of them).
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    child = np.random.SeedSequence(seed).spawn(4)[3]
    return int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
