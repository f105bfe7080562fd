"""Overlap-free initial placement, drawn on the host, and one random stream per world.

Every world has its own PCG64 stream (:class:`WorldStreams`), so world ``k`` of a batch seeded with
``s`` spawns exactly like a single env seeded with ``s + k`` whatever else is in the batch and whatever
the backend: the spawns are drawn here with numpy and then moved to the simulator's device.

Entities are placed in a fixed order, the target first (when it is random), then the agents in the
global agent order; each takes the first of a block of :data:`CANDIDATES` candidate centres, uniform
in the canvas, that overlaps nothing placed before it (centre distance ``sqrt(dx * dx + dy * dy) >=``
the sum of the radii). A world draws the first blocks of all its entities at once, as
``rng.random((entities, CANDIDATES, 2))`` mapped to ``-canvas + 2 * canvas * u``; the rare entity
whose whole block overlaps then draws further blocks, ``rng.uniform(-canvas, canvas, (CANDIDATES, 2))``
each, from its world's stream, at its turn. ``tests/reference.py`` places one world so, in plain Python.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

#: Candidate centres drawn per entity in one block.
CANDIDATES = 8
#: Blocks an entity may draw before the placement is declared impossible.
MAX_BLOCKS = 10_000


class RandomSource(Protocol):
    """What :func:`spawn` draws from (a :class:`numpy.random.Generator` is one)."""

    def random(self, *args: Any, **kwargs: Any) -> Any: ...

    def uniform(self, *args: Any, **kwargs: Any) -> Any: ...


class WorldStreams:
    """One random stream per world: a :class:`numpy.random.Generator` (PCG64), made on the world's first reset.

    World ``k`` seeded with ``seed`` draws exactly as ``numpy.random.default_rng(seed)``. A stream costs
    about 1 KiB (:data:`STREAM_BYTES`); worlds never reset cost nothing.
    """

    def __init__(self, num_worlds: int) -> None:
        self.num_worlds = num_worlds
        self._generators: list[np.random.Generator | None] = [None] * num_worlds

    def seed(self, worlds: Sequence[int], seeds: Sequence[int | None]) -> None:
        """Seed each of ``worlds`` like ``default_rng(seed)`` (``None``: fresh OS entropy)."""
        for k, s in zip(worlds, seeds, strict=True):
            self._generators[k] = np.random.default_rng(s)

    def generators(self, worlds: Sequence[int]) -> list[np.random.Generator]:
        """The generators of ``worlds``, in order; a world never seeded is seeded from fresh entropy."""
        gens = self._generators
        out = [gens[k] for k in worlds]
        if None in out:  # (one scan in C; a world's first reset)
            for i, k in enumerate(worlds):
                if gens[k] is None:
                    gens[k] = np.random.default_rng()
                out[i] = gens[k]
        return out  # type: ignore[return-value]

    def world(self, k: int) -> np.random.Generator:
        """World ``k``'s generator (seeded from fresh entropy if it never was)."""
        g = self._generators[k]
        if g is None:
            g = self._generators[k] = np.random.default_rng()
        return g

    def state(self, k: int) -> dict[str, Any]:
        """World ``k``'s stream as ``numpy.random.PCG64().state`` (a JSON-friendly dict)."""
        return dict(self.world(k).bit_generator.state)

    def set_state(self, k: int, state: dict[str, Any]) -> None:
        """Load a ``PCG64().state`` dict into world ``k``.

        Raises:
            ValueError: if ``state`` is not the state of a PCG64 bit generator.
        """
        if not isinstance(state, dict) or state.get("bit_generator") != "PCG64":
            name = state.get("bit_generator") if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"generator state of world {k} must be a PCG64 state, got {name!r}")
        bit_generator = np.random.PCG64()
        try:
            bit_generator.state = state  # type: ignore[assignment]
        except (TypeError, ValueError, KeyError) as err:
            raise ValueError(f"generator state of world {k} is not a valid PCG64 state: {err}") from err
        self._generators[k] = np.random.Generator(bit_generator)


#: Bytes of one world's stream (a PCG64 generator and its Python objects), for memory estimates.
STREAM_BYTES = 1024


def spawn(
    rngs: Sequence[RandomSource],
    radii: NDArray[np.float64],
    target_radius: float,
    target_position: tuple[float, float],
    random_target: bool,
    canvas: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Place the target and ``N`` agents for ``W = len(rngs)`` worlds, each from its own stream.

    Args:
        rngs: One random source per world to spawn.
        radii: ``(N,)`` agent radii.
        target_radius, target_position, random_target, canvas: see :class:`odg_env.ODGConfig`.

    Returns:
        ``(W, N, 2)`` agent positions and ``(W, 2)`` target positions.
    """
    w, n = len(rngs), len(radii)
    if not w:
        return np.empty((0, n, 2)), np.empty((0, 2))
    n_entities = n + (1 if random_target else 0)
    # One draw per world of (entities, candidates, 2) centres, exactly rng.uniform(-canvas, canvas)
    # (which is low + (high - low) * next_double), the affine map applied to all worlds at once.
    draws = np.empty((w, n_entities, CANDIDATES, 2))
    for row, rng in zip(draws, rngs, strict=True):
        rng.random(out=row)
    # World-last (2, entities, candidates, W): x and y planes, every operation below then runs over a
    # contiguous row of worlds (numpy is many times slower over a short trailing axis). A last, NaN
    # candidate stands for "none of the block fits".
    cand = np.empty((2, n_entities, CANDIDATES + 1, w))
    np.multiply(np.transpose(draws, (3, 1, 2, 0)), canvas - (-canvas), out=cand[:, :, :CANDIDATES])
    cand[:, :, :CANDIDATES] += -canvas
    cand[:, :, CANDIDATES] = np.nan
    # Each agent's clearance from the entities placed before it (the target first): (N, N + 1, 1).
    all_radii = np.concatenate([[target_radius], radii])
    clearance = (all_radii[None, :] + radii[:, None])[:, :, None]
    placed = np.empty((2, n + 1, w))  # the target is entity 0
    first = 0
    if random_target:
        placed[:, 0] = cand[:, 0, 0]
        first = 1
    else:
        placed[:, 0] = np.asarray(target_position, dtype=np.float64)[:, None]
    for k in range(n):
        c = cand[:, first + k]  # (2, C + 1, W)
        prev = placed[:, : k + 1]  # (2, k + 1, W)
        # The first candidate of every world, then the others only in the worlds where it overlaps
        # (most first candidates fit): the same distances, computed for fewer candidates.
        placed[:, k + 1] = c[:, 0]
        (again,) = np.logical_not(_clear(c[:, 0], prev, clearance[k, : k + 1])).nonzero()
        if not again.shape[0]:
            continue
        v = again.shape[0]
        rest = c[:, 1:, again]  # (2, C, V): candidates 1 to C - 1, then the NaN one
        # Candidate-major rows of (C - 1) V points against each entity repeated as many times: one
        # long row per entity (numpy is slow over a short inner axis, and V is small).
        others = np.tile(prev.take(again, axis=2), CANDIDATES - 1)  # (2, k + 1, (C - 1) V)
        ok = np.ones((CANDIDATES, v), dtype=bool)  # (the NaN one always "fits")
        ok[:-1] = _clear(rest[:, :-1].reshape(2, -1), others, clearance[k, : k + 1]).reshape(-1, v)
        pick = ok.argmax(axis=0)  # the first that fits, C - 1 (the NaN one) if none does
        placed[:, k + 1, again] = rest[:, pick, np.arange(v)]
        if np.maximum.reduce(pick) < CANDIDATES - 1:  # (pick.max() costs a Python wrapper)
            continue
        for world in again[pick == CANDIDATES - 1].tolist():  # (rare: every candidate overlaps)
            placed[:, k + 1, world] = _place_one(
                rngs[world], placed[:, : k + 1, world].T, all_radii[: k + 1], radii[k], canvas
            )
    out = np.transpose(placed, (2, 1, 0)).copy()  # (W, N + 1, 2)
    return out[:, 1:], out[:, 0]


def _clear(points: NDArray[np.float64], prev: NDArray[np.float64], clearance: NDArray[np.float64]) -> Any:
    """Whether each of ``points`` (``(2, ...)``) clears every entity of ``prev`` (``(2, E, ...)``, its
    ``E`` entities broadcast against the points) by ``clearance`` (``(E, ...)``): ``(...)`` bool."""
    gap = points[:, None] - prev
    gap *= gap
    return np.logical_and.reduce(np.sqrt(gap[0] + gap[1]) >= clearance, axis=0)


def _place_one(
    rng: RandomSource,
    prev: NDArray[np.float64],
    prev_radii: NDArray[np.float64],
    radius: float,
    canvas: float,
) -> NDArray[np.float64]:
    for _ in range(MAX_BLOCKS):
        cand = np.asarray(rng.uniform(-canvas, canvas, size=(CANDIDATES, 2)))
        gap = cand[:, None, :] - prev[None, :, :]
        ok = (np.sqrt((gap**2).sum(-1)) >= prev_radii[None] + radius).all(axis=1)
        if ok.any():
            return cand[ok.argmax()]
    raise RuntimeError(
        f"could not place an agent of radius {radius} without overlap after "
        f"{MAX_BLOCKS * CANDIDATES} tries; the canvas is too crowded"
    )
