"""Overlap-free initial placement, batched over worlds, one random generator per world.

Every world owns its own :class:`numpy.random.Generator`, so world ``k`` of a batch seeded with ``s``
spawns exactly like a single env seeded with ``s`` (the vector env's promise), whatever else is in the
batch. Entities are placed in a fixed order, the target first (when it is random), then the agents in the
global agent order; each draws a block of candidate centres uniform in the canvas and takes the first
that overlaps nothing placed before it (centre distance ``>=`` the sum of radii). The rare entity whose
whole block fails draws further blocks from its own world's generator.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

#: Candidate centres drawn per entity in one block.
CANDIDATES = 8
#: Blocks an entity may draw before the placement is declared impossible.
MAX_BLOCKS = 10_000


def spawn(
    rngs: Sequence[np.random.Generator],
    radii: NDArray[np.float64],
    target_radius: float,
    target_position: tuple[float, float],
    random_target: bool,
    canvas: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Place the target and ``N`` agents for ``W = len(rngs)`` worlds.

    Args:
        rngs: One generator per world to spawn.
        radii: ``(N,)`` agent radii.
        target_radius, target_position, random_target, canvas: see :class:`odg_env.ODGConfig`.

    Returns:
        ``(W, N, 2)`` agent positions and ``(W, 2)`` target positions.
    """
    w, n = len(rngs), len(radii)
    n_entities = n + (1 if random_target else 0)
    # One draw per world: (entities, candidates, 2) candidate centres.
    draws = (
        np.stack([rng.uniform(-canvas, canvas, size=(n_entities, CANDIDATES, 2)) for rng in rngs])
        if w
        else np.zeros((0, n_entities, CANDIDATES, 2))
    )
    all_radii = np.concatenate([[target_radius], radii])
    placed = np.empty((w, n + 1, 2))
    first = 0
    if random_target:
        placed[:, 0] = draws[:, 0, 0]
        first = 1
    else:
        placed[:, 0] = target_position
    for k in range(n):
        cand = draws[:, first + k]  # (W, C, 2)
        prev = placed[:, : k + 1]  # (W, k+1, 2)
        gap = cand[:, :, None, :] - prev[:, None, :, :]
        dist = np.sqrt(gap[..., 0] ** 2 + gap[..., 1] ** 2)  # (W, C, k+1)
        ok = (dist >= all_radii[None, None, : k + 1] + radii[k]).all(axis=2)  # (W, C)
        choice = ok.argmax(axis=1)
        placed[:, k + 1] = cand[np.arange(w), choice]
        for world in np.flatnonzero(~ok.any(axis=1)):
            placed[world, k + 1] = _place_one(
                rngs[int(world)], placed[world, : k + 1], all_radii[: k + 1], radii[k], canvas
            )
    return placed[:, 1:], placed[:, 0]


def _place_one(
    rng: np.random.Generator,
    prev: NDArray[np.float64],
    prev_radii: NDArray[np.float64],
    radius: float,
    canvas: float,
) -> NDArray[np.float64]:
    for _ in range(MAX_BLOCKS):
        cand = rng.uniform(-canvas, canvas, size=(CANDIDATES, 2))
        gap = cand[:, None, :] - prev[None, :, :]
        ok = (np.sqrt((gap**2).sum(-1)) >= prev_radii[None] + radius).all(axis=1)
        if ok.any():
            return cand[ok.argmax()]
    raise RuntimeError(
        f"could not place an agent of radius {radius} without overlap after "
        f"{MAX_BLOCKS * CANDIDATES} tries; the canvas is too crowded"
    )
