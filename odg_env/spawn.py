"""Overlap-free initial placement, batched over worlds, one random generator per world.

Every world owns its own :class:`numpy.random.Generator`, so world ``k`` of a batch seeded with ``s``
spawns exactly like a single env seeded with ``s`` (the vector env's promise), whatever else is in the
batch. Entities are placed in a fixed order, the target first (when it is random), then the agents in the
global agent order; each draws a block of candidate centres uniform in the canvas and takes the first
that overlaps nothing placed before it (centre distance ``>=`` the sum of radii). The rare entity whose
whole block fails draws further blocks from its own world's generator.
"""

from __future__ import annotations

import math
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
    if w == 1:
        return _spawn_one(rngs[0], radii, target_radius, target_position, random_target, canvas)
    n_entities = n + (1 if random_target else 0)
    # One draw per world of (entities, candidates, 2) centres, exactly rng.uniform(-canvas, canvas)
    # (which is low + (high - low) * next_double), the affine map applied to all worlds at once.
    draws = np.empty((w, n_entities, CANDIDATES, 2))
    for k, rng in enumerate(rngs):
        rng.random(out=draws[k])
    draws *= canvas - (-canvas)
    draws += -canvas
    # World-minor copies, so that every operation below runs over rows of W worlds.
    cand_t = np.ascontiguousarray(draws.transpose(1, 3, 2, 0))  # (entities, 2, C, W)
    all_radii = np.concatenate([[target_radius], radii])
    placed = np.empty((2, n + 1, w))  # (xy, entity, W)
    first = 0
    if random_target:
        placed[:, 0] = cand_t[0, :, 0]
        first = 1
    else:
        placed[:, 0] = np.asarray(target_position, dtype=np.float64)[:, None]
    worlds = np.arange(w)
    for k in range(n):
        cand = cand_t[first + k]  # (2, C, W)
        gap = cand[:, :, None, :] - placed[:, None, : k + 1, :]  # (2, C, k+1, W)
        np.multiply(gap, gap, out=gap)
        dist = np.add(gap[0], gap[1], out=gap[0])
        np.sqrt(dist, out=dist)
        ok = (dist >= (all_radii[: k + 1] + radii[k])[None, :, None]).all(axis=1)  # (C, W)
        choice = ok.argmax(axis=0)
        placed[:, k + 1] = cand[:, choice, worlds]
        for world in np.flatnonzero(~ok.any(axis=0)):
            placed[:, k + 1, world] = _place_one(
                rngs[int(world)], placed[:, : k + 1, world].T, all_radii[: k + 1], radii[k], canvas
            )
    return placed[:, 1:].transpose(2, 1, 0), placed[:, 0].T


def _spawn_one(
    rng: np.random.Generator,
    radii: NDArray[np.float64],
    target_radius: float,
    target_position: tuple[float, float],
    random_target: bool,
    canvas: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`spawn` for one world on Python floats: the same draws and IEEE operations, bit for bit.

    A reset of a single env (the PettingZoo path) would otherwise pay for dozens of small numpy calls.
    """
    n = len(radii)
    n_entities = n + (1 if random_target else 0)
    width = canvas - (-canvas)
    # The same block as the batched path: (entities, candidates, 2) doubles, then the affine map.
    u = rng.random((n_entities, CANDIDATES, 2)).ravel().tolist()
    draws = [x * width + -canvas for x in u]
    r = radii.tolist()
    all_r = [float(target_radius), *r]
    if random_target:
        xs, ys = [draws[0]], [draws[1]]
        first = 1
    else:
        xs, ys = [float(target_position[0])], [float(target_position[1])]
        first = 0
    for k in range(n):
        base = (first + k) * CANDIDATES * 2
        need = [all_r[j] + r[k] for j in range(k + 1)]
        for c in range(CANDIDATES):
            cx, cy = draws[base + 2 * c], draws[base + 2 * c + 1]
            if all(
                math.sqrt((cx - xs[j]) * (cx - xs[j]) + (cy - ys[j]) * (cy - ys[j])) >= need[j]
                for j in range(k + 1)
            ):
                break
        else:
            prev = np.array([xs, ys]).T
            cx, cy = _place_one(rng, prev, np.asarray(all_r[: k + 1]), r[k], canvas).tolist()
        xs.append(cx)
        ys.append(cy)
    pos = np.array([xs[1:], ys[1:]]).T[None]
    return pos, np.array([[xs[0], ys[0]]])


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
