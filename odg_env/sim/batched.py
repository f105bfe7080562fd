"""The batched simulator: ``B`` independent offensive-defensive games advanced by one call.

:class:`BatchedODG` is a thin stateful shell over the pure kernels of :mod:`odg_env.sim.kernels`: it
holds the current :class:`~odg_env.sim.state.State`, one random stream per world
(:class:`~odg_env.sim.spawn.WorldStreams`), resets worlds by mask and saves and restores everything.
Every API of the package (PettingZoo, Gymnasium, the vector env) and every trainer drives this class.

The arrays live on a backend: numpy (the default) or torch on a CPU or CUDA device
(``backend="torch", device="cuda"``), from one kernel source. Observations, rewards and flags come back
as arrays of that backend on that device.

Example:
    >>> import numpy as np
    >>> from odg_env import BatchedODG, ODGConfig
    >>> sim = BatchedODG(ODGConfig(n_defenders=3, n_attackers=3), num_worlds=4)
    >>> obs = sim.reset(seed=0)
    >>> obs.shape
    (4, 6, 14)
    >>> out = sim.step(np.zeros((4, 6, 2)))
    >>> out.rewards.shape, out.terminated.shape
    ((4, 6), (4, 6))
"""

from __future__ import annotations

import dataclasses
import math
import os
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odg_env.config import ODGConfig
from odg_env.sim import kernels
from odg_env.sim.backend import NUMPY, Array, Backend, make_backend, tune_allocator, world_last
from odg_env.sim.observations import global_state, observe
from odg_env.sim.spawn import STREAM_BYTES, RandomSource, WorldStreams, spawn
from odg_env.sim.state import OUTCOMES, Events, Params, State, StepResult

#: Partner entries per agent (the pairwise arrays' partner axis ``K`` times the worlds) a step computes
#: at once on numpy: larger batches are stepped in chunks of worlds, so that a step's arrays stay in a
#: core's cache instead of streaming through main memory. Measured on an Intel Xeon with a 2 MiB L2 at
#: 3v3 to 50v50: 10-20% faster than one call at 3v3 and 5v5 with 4,096 worlds, 1.6x at 50v50 with 1,024;
#: about 1,700 worlds of 3v3 and 100 of 50v50 a chunk did best there (on the AMD EPYC below, 50v50 does
#: best at about 50: see :data:`PAIR_BYTES`). Every world is computed on its own, so the results are the
#: same bit for bit (see :attr:`BatchedODG.chunk_worlds`).
CHUNK_BUDGET = 5000
#: The same for torch on the CPU, whose larger cost per operation favours larger chunks (3v3 at
#: ``B = 65536``: chunks of 13,108 worlds are 1.6x faster than one call in float32).
TORCH_CPU_CHUNK_BUDGET = 40000
#: The most bytes of a chunk's pairwise vectors (``(2, K, N, W)`` float64) on numpy: in large games the
#: partner tables alone would allow chunks whose pairwise arrays stream through main memory. Measured on
#: a 512 KiB-L2 AMD EPYC at 50v50 with 1,024 worlds: 52 worlds a chunk (4.2 MB) 7% faster than 94
#: (7.5 MB) in six alternating runs, 47 (3.8 MB) 8%; 20v20 (at most 250 worlds, 3.2 MB) and smaller games
#: are not limited by it.
PAIR_BYTES = 4 * 2**20
#: The most bytes of the pairwise vectors of a chunk size that torch on the CPU tries beside its default
#: (:class:`ChunkTuner`; numpy tries sizes within :data:`PAIR_BYTES`). torch's default chunks are larger
#: (:data:`TORCH_CPU_CHUNK_BUDGET`), and on a Zen 5 AMD EPYC larger ones still were faster at 3v3 with
#: ``B = 65536`` in float32 (21,846 and 32,768 worlds against 13,108: 1.06x to 1.28x; one call of all
#: 65,536, 18 MiB of pairwise vectors as :func:`_pair_bytes` counts them, against 32,768: 1.01x to 1.20x
#: in five same-process runs, while float64 on two threads was faster in chunks); large games, whose
#: default chunk already exceeds this, try none.
TORCH_TUNE_PAIR_BYTES = 32 * 2**20
#: The smallest automatic chunk: below it the per-call overhead outweighs what the cache saves.
MIN_CHUNK = 32
#: numpy steps a batch (or chunk) of ``W`` worlds of ``N`` agents as ``W + 1``, with a copy of its last
#: world whose results it drops, when ``N * W`` is a multiple of this. Then every per-agent float64 array
#: of the kernels, ``(N, W)``, ``(2, N, W)`` or ``(K, N, W)``, is a whole multiple of 4 KiB, the heap puts
#: each array at the same offset modulo 4 KiB as the one before it, and the CPU stalls on false
#: dependencies between the loads and the stores of every elementwise operation ("4K aliasing"). Measured
#: (the loop of ``benchmarks/bench_env.py``): 3v3 at 1,024 worlds 20% slower than at 1,000 or 1,025,
#: 10v10 at 256 and 384 and 20v20 at 128 about 10% slower than their neighbours. The padding costs a copy
#: of the step's inputs.
ALIASED_ENTRIES = 512


#: Rounds of the trial of chunk sizes (:class:`ChunkTuner`): the first warms up, the others are timed.
TUNE_ROUNDS = 4
#: How much faster than the default size another must be (in median wall time) to replace it.
TUNE_MARGIN = 0.05


class ChunkTuner:
    """Chooses the chunk size of a :class:`BatchedODG` with an automatic ``chunk_worlds`` on the machine
    it runs on, from the wall time of its first steps.

    Which size is fastest depends on the CPU (its caches, its cost per array call) more than a constant
    can say: for 3v3 at ``B = 4096`` three chunks of 1,366 worlds beat one call by 10-20% on an Intel Xeon
    with a 2 MiB L2 (:data:`CHUNK_BUDGET`), while on an AMD EPYC (Zen 5, 1 MiB L2) one call was faster
    (``benchmarks/results/2026-12-24-chunks.md``). The candidates are :func:`auto_chunk_worlds`'s size,
    the sizes of half and a quarter as many chunks (rounded up) and one call of the whole batch, those
    whose pairwise vectors stay within :data:`PAIR_BYTES` (:data:`TORCH_TUNE_PAIR_BYTES` on torch). The
    steps cycle through them for :data:`TUNE_ROUNDS` rounds, the first round's times are dropped, and a
    candidate replaces the default only if its median time of the others is at least
    :data:`TUNE_MARGIN` less. Each world is computed on its own, so the results are bitwise the same
    whichever size is chosen, and during the trial.
    """

    def __init__(self, candidates: Sequence[int]) -> None:
        self.candidates = list(candidates)  # the default first
        self._times: list[list[float]] = [[] for _ in self.candidates]
        self._turn = 0

    @classmethod
    def for_batch(cls, num_worlds: int, chunk: int, most: int) -> ChunkTuner | None:
        """The trial for ``num_worlds`` worlds stepped ``chunk`` at a time by default with candidates of
        at most ``most`` worlds, or ``None`` when there is no other candidate."""
        sizes: list[int] = []
        for fewer in (1, 2, 4, num_worlds):  # (the last: one call)
            chunks = -(-num_worlds // (fewer * chunk))
            size = -(-num_worlds // chunks)  # (equal chunks, as auto_chunk_worlds makes them)
            if size not in sizes and (size <= most or not sizes):
                sizes.append(size)
        return cls(sizes) if len(sizes) > 1 else None

    def next(self) -> int:
        """The chunk size of the next step."""
        return self.candidates[self._turn % len(self.candidates)]

    def record(self, seconds: float) -> int | None:
        """Record the wall time of the step of :meth:`next`'s size; the chosen size once the trial ends."""
        k = self._turn % len(self.candidates)
        if self._turn >= len(self.candidates):  # (the first round warms up)
            self._times[k].append(seconds)
        self._turn += 1
        if self._turn < max(TUNE_ROUNDS, 2) * len(self.candidates):
            return None
        medians = [statistics.median(t) for t in self._times]
        best = medians.index(min(medians))
        return self.candidates[best if medians[best] <= (1 - TUNE_MARGIN) * medians[0] else 0]


def auto_chunk_worlds(params: Params, num_worlds: int) -> int:
    """The worlds per chunk a :class:`BatchedODG` steps at once by default (``num_worlds``: no chunks).

    At most ``CHUNK_BUDGET // K`` worlds on numpy (``TORCH_CPU_CHUNK_BUDGET // K`` on torch's CPU), where
    ``K`` is the longest partner table of the game, and on numpy at most as many as keep the pairwise
    vectors within :data:`PAIR_BYTES`; at least ``MIN_CHUNK``; in chunks of equal size. On numpy a 3v3
    game is stepped at most 1,666 worlds at a time (4,096 worlds as 3 chunks of 1,366), a 10v10 game 500,
    a 20v20 game 250 and a 50v50 game 52. On a GPU a step computes every world at once. Where this makes
    chunks, a :class:`BatchedODG` also times up to three larger sizes (the last: one call) at its first
    steps and keeps the fastest (:class:`ChunkTuner`).
    """
    backend = params.backend
    if backend.on_gpu:
        return int(num_worlds)
    partners = _partners(params)
    if backend.is_numpy:
        most = max(MIN_CHUNK, min(CHUNK_BUDGET // partners, PAIR_BYTES // _pair_bytes(params)))
    else:
        most = max(MIN_CHUNK, TORCH_CPU_CHUNK_BUDGET // partners)
    chunks = -(-int(num_worlds) // most)
    return -(-int(num_worlds) // chunks)


def _partners(params: Params) -> int:
    """The longest partner table of the game (``K``)."""
    return max(params.push_valid.shape[0], params.touch_valid.shape[0], 1)


def _pair_bytes(params: Params) -> int:
    """Bytes of one world's pairwise vectors, ``(2, K, N)`` float64."""
    return 2 * _partners(params) * params.config.n_agents * 8


def _join_worlds(
    xp: Any, state: State, parts: list[tuple[State, StepResult]], obs: Array
) -> tuple[State, StepResult]:
    """One state and one result of all worlds from the ``(state, result)`` of consecutive chunks of them
    (whose observations are already joined in ``obs``).

    The arrays the kernels return world-major as views of world-last memory are joined world-last, so the
    joined state is laid out as :func:`odg_env.sim.kernels.step` returns it (and reads it next step).
    """

    def cat(arrays: list[Array]) -> Array:
        return _cat_worlds(xp, arrays)

    states = [s for s, _ in parts]
    results = [r for _, r in parts]
    events = [r.events for r in results]
    new = State(
        pos=cat([s.pos for s in states]),
        vel=cat([s.vel for s in states]),
        alive=cat([s.alive for s in states]),
        target=state.target,
        steps=cat([s.steps for s in states]),
        outcome=cat([s.outcome for s in states]),
    )
    result = StepResult(
        obs=obs,
        rewards=cat([r.rewards for r in results]),
        terminated=cat([r.terminated for r in results]),
        truncated=cat([r.truncated for r in results]),
        acted=state.alive,
        events=Events(
            contacts=lambda: xp.concat([e.contacts for e in events], axis=0),
            collisions=lambda: xp.concat([e.collisions for e in events], axis=0),
            crashed=cat([e.crashed for e in events]),
            hit_target=cat([e.hit_target for e in events]),
            intercepted=cat([e.intercepted for e in events]),
            defender_hit=cat([e.defender_hit for e in events]),
        ),
        outcome=new.outcome,
    )
    return new, result


def estimate_memory(config: ODGConfig, num_worlds: int, dtype_bytes: int = 8) -> int:
    """Bytes a :class:`BatchedODG` of ``num_worlds`` worlds needs at its peak (state plus one step).

    Per world: the state (a few ``(N, 2)`` arrays, held twice during a step), a step's peak (pairwise
    offsets and the terms built from them, about ten ``(N, N)``-sized arrays at once, and the
    observations) and the world's random stream. An upper bound: partner tables make the pairwise
    terms smaller than ``N x N`` in most games.
    """
    n = config.n_agents
    f = dtype_bytes
    state = n * (4 * f + 1) + 2 * f + 8 + 1  # pos, vel, alive, target, steps, outcome
    step = 3 * n * n * 2 * f + 8 * n * n * f + 4 * n * n + 3 * n * config.obs_dim * 4
    return int(num_worlds) * (2 * state + step + STREAM_BYTES)


def available_memory(backend: Backend) -> int | None:
    """Bytes free for the simulator on ``backend``'s device, ``None`` where the system does not say."""
    if not backend.is_numpy and backend.device.type == "cuda":
        import torch

        free, _ = torch.cuda.mem_get_info(backend.device)
        return int(free)
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _cat_worlds(xp: Any, arrays: list[Array]) -> Array:
    """World-major arrays joined along their world axis, laid out world-last in memory (as the kernels
    return and read them)."""
    return world_last(xp, xp.concat([world_last(xp, a) for a in arrays], axis=-1))


def _pad_world(xp: Any, a: Any) -> Any:
    """A state's arrays, or an ``(B, ...)`` array, with a copy of the last world appended (world-last
    in memory, as the kernels read them)."""
    if isinstance(a, State):
        return State(**{f.name: _pad_world(xp, getattr(a, f.name)) for f in dataclasses.fields(State)})
    return _cat_worlds(xp, [a, a[-1:]])


def _first_worlds(x: Any, w: int) -> Any:
    """The first ``w`` worlds of a :class:`State` or a :class:`StepResult` (views)."""
    if isinstance(x, State):
        return State(**{f.name: getattr(x, f.name)[:w] for f in dataclasses.fields(State)})
    ev = x.events
    return StepResult(
        obs=x.obs[:w],
        rewards=x.rewards[:w],
        terminated=x.terminated[:w],
        truncated=x.truncated[:w],
        acted=x.acted[:w],
        events=Events(
            contacts=lambda: ev.contacts[:w],
            collisions=lambda: ev.collisions[:w],
            crashed=ev.crashed[:w],
            hit_target=ev.hit_target[:w],
            intercepted=ev.intercepted[:w],
            defender_hit=ev.defender_hit[:w],
        ),
        outcome=x.outcome[:w],
    )


def _gib(n: int) -> str:
    return f"{n / 2**30:.2f} GiB" if n >= 2**28 else f"{n / 2**20:.1f} MiB"


class WorldsRoster:
    """The roster of a batch of worlds, shared by :class:`BatchedODG` and
    :class:`~odg_env.sim.sharded.ShardedODG`: agent count, teams and radii from the config's params."""

    config: ODGConfig
    params: Params
    num_worlds: int

    @property
    def n_agents(self) -> int:
        return self.config.n_agents

    @property
    def team(self) -> NDArray[np.int8]:
        """``(B, N)`` 0 for defenders, 1 for attackers (host numpy)."""
        return np.broadcast_to(self.params.team, (self.num_worlds, self.n_agents))

    @property
    def radius(self) -> NDArray[np.float64]:
        """``(N,)`` agent radii (host numpy)."""
        return self.params.radius


class BatchedODG(WorldsRoster):
    """``num_worlds`` independent games with the same config, advanced together.

    State (read it, do not write it; every array has a leading world axis and lives on the backend):
        ``pos``, ``vel``: ``(B, N, 2)``; ``alive``: ``(B, N)``; ``target``: ``(B, 2)``;
        ``steps``: ``(B,)`` steps taken this episode; ``outcome``: ``(B,)`` codes, non-zero once a world
        has ended; all of it as one :class:`~odg_env.sim.state.State` in :attr:`current_state`.
        ``team``: ``(B, N)`` host numpy (0 defender, 1 attacker), a broadcast view.

    Every world has its own random stream, seeded by :meth:`reset` with ``seed + k`` (or ``seed[k]``
    when a sequence is given), so world ``k`` behaves exactly like a single-world simulator seeded with
    ``seed + k``, on either backend.

    Args:
        config: The game.
        num_worlds: ``B``.
        backend: ``"numpy"`` (default) or ``"torch"``.
        device: For torch, ``"cpu"`` (default) or a CUDA device such as ``"cuda"``.
        dtype: ``"float32"`` (torch's default, on every device) or ``"float64"`` (numpy's only dtype;
            on torch's CPU the numpy backend's game bit for bit).
        chunk_worlds: Worlds a step computes at most at once (:attr:`chunk_worlds`); ``None`` (the
            default): :func:`auto_chunk_worlds` (on the CPU a large batch is stepped in chunks that fit a
            core's cache; on a GPU all worlds at once), and where that makes chunks, with ``tune_chunks``,
            the fastest of it and up to three larger sizes on this machine, timed over the first steps
            (:class:`ChunkTuner`). The results are the same for every value.
        tune_chunks: Whether an automatic ``chunk_worlds`` is tuned so (default ``True``); ``False``
            keeps :func:`auto_chunk_worlds`'s size, for measures that must not depend on wall time.

    Raises:
        ValueError: a bad ``num_worlds``, ``chunk_worlds``, backend, device or dtype, or a batch whose memory estimate
            exceeds the memory available (the message gives both).
    """

    def __init__(
        self,
        config: ODGConfig,
        num_worlds: int = 1,
        *,
        backend: str = "numpy",
        device: Any = None,
        dtype: str | None = None,
        chunk_worlds: int | None = None,
        tune_chunks: bool = True,
    ) -> None:
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, int | np.integer):
            raise TypeError(f"num_worlds must be an int, got {num_worlds!r}")
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be a positive int, got {num_worlds!r}")
        self.backend = make_backend(backend, device, dtype)
        if self.backend.is_numpy or self.backend.device.type == "cpu":
            tune_allocator()  # reuse the step's temporaries' pages (glibc; see tune_allocator)
        need = estimate_memory(config, int(num_worlds), self.backend.float_bytes)
        free = available_memory(self.backend)
        if free is not None and need > free:
            raise ValueError(
                f"num_worlds={int(num_worlds)} of a {config.n_defenders}v{config.n_attackers} game needs "
                f"about {_gib(need)} ({need // int(num_worlds)} bytes a world), more than the "
                f"{_gib(free)} available"
            )
        self.config = config
        self.num_worlds = int(num_worlds)
        self.params = Params.build(config, self.backend)
        if not isinstance(tune_chunks, bool):
            raise TypeError(f"tune_chunks must be a bool, got {tune_chunks!r}")
        #: The trial of chunk sizes while it runs (an automatic ``chunk_worlds`` that makes chunks).
        self._tuner: ChunkTuner | None = None
        if chunk_worlds is None:
            chunk = auto_chunk_worlds(self.params, self.num_worlds)
            if tune_chunks and not self.backend.on_gpu:
                cap = PAIR_BYTES if self.backend.is_numpy else TORCH_TUNE_PAIR_BYTES
                most = max(chunk, cap // _pair_bytes(self.params))
                self._tuner = ChunkTuner.for_batch(self.num_worlds, chunk, most)
        elif (
            isinstance(chunk_worlds, bool)
            or not isinstance(chunk_worlds, int | np.integer)
            or chunk_worlds < 1
        ):
            raise ValueError(f"chunk_worlds must be a positive int or None, got {chunk_worlds!r}")
        else:
            chunk = min(int(chunk_worlds), self.num_worlds)
        self._chunk_worlds = chunk
        self.streams = WorldStreams(self.num_worlds)
        b, n = self.num_worlds, config.n_agents
        self._state = self._fresh(np.zeros((b, n, 2)), np.tile(np.asarray(config.target_position), (b, 1)))
        self._needs_reset = np.ones(b, dtype=bool)  # host: which worlds must be reset before a step
        #: The state a step left and a private copy of that step's observations of it (``None`` before
        #: the first step, after a reset and for one world): a reset of some worlds computes only theirs
        #: and takes the rest from it (the identity of the immutable state says whether it is current).
        self._last_obs: tuple[State, Array] | None = None
        #: Where a step writes its observations (a :class:`~odg_env.sim.sharded.ShardedODG` shard's rows
        #: of the shared block), or ``None``: a new array each step. Its owner never writes into it, so
        #: the simulator then keeps no copy of them.
        self._obs_out: Array | None = None

    # ------------------------------------------------------------------ properties
    @property
    def chunk_worlds(self) -> int:
        """Worlds one kernel call computes: a step of more worlds runs the kernels on consecutive chunks of
        this many and joins the results (each world is computed on its own, so nothing changes but the
        speed). An automatic size may change once, when :class:`ChunkTuner`'s trial ends (while it runs,
        this is the default size); setting it ends the trial."""
        return self._chunk_worlds

    @chunk_worlds.setter
    def chunk_worlds(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"chunk_worlds must be a positive int, got {value!r}")
        self._chunk_worlds, self._tuner = min(int(value), self.num_worlds), None

    @property
    def tuning(self) -> bool:
        """Whether the trial of chunk sizes (:class:`ChunkTuner`) still runs at the next step."""
        return self._tuner is not None

    @property
    def current_state(self) -> State:
        """The state of every world, as one immutable :class:`~odg_env.sim.state.State`."""
        return self._state

    @property
    def pos(self) -> Array:
        return self._state.pos

    @property
    def vel(self) -> Array:
        return self._state.vel

    @property
    def alive(self) -> Array:
        return self._state.alive

    @property
    def target(self) -> Array:
        return self._state.target

    @property
    def steps(self) -> Array:
        return self._state.steps

    @property
    def outcome(self) -> Array:
        return self._state.outcome

    @property
    def done(self) -> NDArray[np.bool_]:
        """``(B,)`` host bools: worlds whose episode has ended (or that were never reset)."""
        return self._needs_reset.copy()

    def outcome_names(self) -> list[str]:
        return [OUTCOMES[c] for c in self.backend.to_numpy(self.outcome).tolist()]

    # ------------------------------------------------------------------ state save / restore
    def get_state(self) -> dict[str, Any]:
        """A host copy of the whole simulator state, for checkpoints.

        Returns:
            ``{"pos", "vel", "alive", "target", "steps", "outcome", "done"}`` as numpy arrays, and
            ``"rngs"``: each world's stream as a ``numpy.random.PCG64().state`` dict (ints and strings).
            Nothing in it needs unpickling: store the arrays as tensors or ``.npz`` and the generator
            states as JSON.
        """
        be, s = self.backend, self._state
        return {
            "pos": be.to_numpy(s.pos).astype(np.float64),
            "vel": be.to_numpy(s.vel).astype(np.float64),
            "alive": be.to_numpy(s.alive).copy(),
            "target": be.to_numpy(s.target).astype(np.float64),
            "steps": be.to_numpy(s.steps).copy(),
            "outcome": be.to_numpy(s.outcome).copy(),
            "done": self._needs_reset.copy(),
            "rngs": [self.streams.state(k) for k in range(self.num_worlds)],
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned (arrays may be anything ``np.asarray`` accepts).

        Raises:
            ValueError: a missing key, an array of the wrong shape or type, non-finite values, alive
                flags or outcome codes that cannot be, a frozen agent with a velocity, or a generator
                state that is not PCG64's.
        """
        if not isinstance(state, dict):
            raise TypeError(f"simulator state must be a dict, got {type(state).__name__}")
        b, n = self.num_worlds, self.n_agents
        spec: dict[str, tuple[tuple[int, ...], str]] = {
            "pos": ((b, n, 2), "f"),
            "vel": ((b, n, 2), "f"),
            "alive": ((b, n), "b"),
            "target": ((b, 2), "f"),
            "steps": ((b,), "i"),
            "outcome": ((b,), "i"),
            "done": ((b,), "b"),
        }
        missing = sorted(set(spec) - set(state)) + ([] if "rngs" in state else ["rngs"])
        if missing:
            raise ValueError(f"simulator state lacks {missing}")
        arrays: dict[str, NDArray[Any]] = {}
        for key, (shape, kind) in spec.items():
            a = np.asarray(state[key])
            if a.shape != shape:
                raise ValueError(f"simulator state {key!r} has shape {a.shape}, expected {shape}")
            ok = {"f": "fiu", "i": "iu", "b": "b"}[kind]
            if a.dtype.kind not in ok:
                raise ValueError(f"simulator state {key!r} has dtype {a.dtype}, expected kind {ok!r}")
            if kind == "f" and not np.isfinite(a).all():
                raise ValueError(f"simulator state {key!r} is not finite")
            arrays[key] = a
        check_frozen_still(self.config, arrays["vel"], arrays["alive"])
        if (arrays["steps"] < 0).any():
            raise ValueError("simulator state 'steps' has negative step counts")
        if not np.isin(arrays["outcome"], np.arange(len(OUTCOMES))).all():
            raise ValueError(f"simulator state 'outcome' holds codes outside 0..{len(OUTCOMES) - 1}")
        rngs = state["rngs"]
        if not isinstance(rngs, list | tuple) or len(rngs) != b:
            count = len(rngs) if isinstance(rngs, list | tuple) else type(rngs).__name__
            raise ValueError(f"simulator state has {count} generator states for {b} worlds")
        streams = WorldStreams(b)
        for k, rs in enumerate(rngs):
            streams.set_state(k, rs)
        be, xp = self.backend, self.backend.xp
        self._state = State(
            pos=be.asarray(arrays["pos"]),
            vel=be.asarray(arrays["vel"]),
            alive=be.asarray(arrays["alive"], dtype=xp.bool),
            target=be.asarray(arrays["target"]),
            steps=be.asarray(arrays["steps"], dtype=xp.int64),
            outcome=be.asarray(arrays["outcome"], dtype=xp.int8),
        )
        self._needs_reset = arrays["done"].astype(bool)
        self.streams = streams

    # ------------------------------------------------------------------ reset
    def _selected(self, mask: ArrayLike | None, what: str) -> NDArray[np.intp]:
        if mask is None:
            return np.arange(self.num_worlds)
        m = (
            self.backend.to_numpy(mask)
            if not isinstance(mask, np.ndarray) and hasattr(mask, "device")
            else mask
        )
        m = np.asarray(m)
        if m.shape != (self.num_worlds,) or m.dtype != bool:
            raise ValueError(
                f"{what} must be a bool array of shape ({self.num_worlds},), got {m.dtype} {m.shape}"
            )
        return np.flatnonzero(m)

    def reset(
        self,
        seed: int | Sequence[int | None] | None = None,
        mask: ArrayLike | None = None,
        generators: Sequence[np.random.Generator] | None = None,
    ) -> Array:
        """Start new episodes in the worlds selected by ``mask`` (all by default).

        Args:
            seed: ``None`` keeps each selected world's stream (fresh entropy on the first reset); an
                int seeds selected world ``k`` (in batch order) with ``seed + k``; a sequence gives one
                seed (or ``None``) per selected world.
            mask: ``(B,)`` bool selecting the worlds to reset.
            generators: Draw this reset's spawns from these generators, one per selected world,
                instead of the worlds' own streams (the Gymnasium envs pass their ``np_random``).

        Returns:
            ``(B, N, obs_dim)`` observations of all worlds (a new array: after a step, the worlds not
            reset get theirs copied from the step's observations, which the simulator keeps).
        """
        idx = self._selected(mask, "mask")
        before = self._state
        fresh = self._restart(idx, seed, generators)
        if fresh is None:
            return self.observe()
        last, self._last_obs = self._last_obs, None
        if len(idx) == self.num_worlds or last is None or last[0] is not before:
            return self.observe()
        # The other worlds' observations are those of the last step (their state is unchanged): only
        # the reset worlds' are computed, from their fresh start, into the copy the step kept.
        obs = last[1]
        obs[self.backend.asarray(idx, dtype=self.backend.xp.int64)] = observe(self.params, fresh)
        return obs

    def _restart(
        self,
        idx: NDArray[np.intp],
        seed: int | Sequence[int | None] | None = None,
        generators: Sequence[np.random.Generator] | None = None,
    ) -> State | None:
        """:meth:`reset` of the worlds ``idx`` without the observations: the state of the new episodes
        (of those worlds alone, in ``idx`` order), or ``None`` if ``idx`` is empty."""
        worlds = idx.tolist()
        if seed is not None:
            self.streams.seed(worlds, _seeds(seed, len(worlds)))
        sources: Sequence[RandomSource]
        if generators is not None:
            if len(generators) != len(worlds):
                raise ValueError(f"got {len(generators)} generators for {len(worlds)} worlds to reset")
            sources = generators
        else:
            sources = self.streams.generators(worlds)
        if not worlds:
            return None
        c = self.config
        pos, target = spawn(
            sources, self.params.radius, c.target_radius, c.target_position, c.random_target, c.canvas
        )
        fresh = self._fresh(pos, target)
        self._state = self._put(idx, fresh)
        self._needs_reset[idx] = False
        return fresh

    def _fresh(self, pos: NDArray[np.float64], target: NDArray[np.float64]) -> State:
        """The state of ``len(pos)`` worlds at the start of an episode, agents at ``pos`` and the target at ``target``."""
        be, xp = self.backend, self.backend.xp
        w, n = pos.shape[:2]
        return State(
            pos=be.asarray(pos),
            vel=xp.zeros((w, n, 2), dtype=be.float_dtype, device=be.device),
            alive=xp.ones((w, n), dtype=xp.bool, device=be.device),
            target=be.asarray(target),
            steps=xp.zeros((w,), dtype=xp.int64, device=be.device),
            outcome=xp.zeros((w,), dtype=xp.int8, device=be.device),
        )

    def _put(self, idx: NDArray[np.intp], fresh: State) -> State:
        """The state with worlds ``idx`` replaced by the worlds of ``fresh``."""
        if len(idx) == self.num_worlds:
            return fresh
        xp, s = self.backend.xp, self._state
        rows = self.backend.asarray(idx, dtype=xp.int64)

        def put(a: Array, values: Array) -> Array:
            out = xp.asarray(a, copy=True)
            out[rows] = values
            return out

        return State(
            **{f.name: put(getattr(s, f.name), getattr(fresh, f.name)) for f in dataclasses.fields(State)}
        )

    # ------------------------------------------------------------------ step
    def check_actions(self, actions: Any, active: NDArray[np.bool_] | None = None) -> Array:
        """Validate ``(B, N, 2)`` actions: right shape, real numbers, finite (in the worlds ``active``).

        Returns:
            The actions as a ``(B, N, 2)`` array of the backend's float dtype, finite (not yet clipped to
            ``[-1, 1]``; a value beyond a float32 simulator's range becomes its largest,
            :meth:`~odg_env.sim.backend.Backend.from_actions`), laid out world-last in memory, as the
            kernels read them.

        Raises:
            ValueError: a wrong shape, or a NaN or infinite action (naming the agent and world).
            TypeError: actions that are not real numbers (strings, bools, complex, objects).
        """
        be, xp = self.backend, self.backend.xp
        shape = (self.num_worlds, self.n_agents, 2)
        a: Any
        on_device = not be.is_numpy and hasattr(actions, "device") and not isinstance(actions, np.ndarray)
        if on_device:
            a = actions
            kind = (
                "f"
                if a.dtype.is_floating_point
                else ("b" if a.dtype == xp.bool else ("c" if a.dtype.is_complex else "i"))
            )
        else:
            a = np.asarray(actions)
            kind = a.dtype.kind
        if tuple(a.shape) != shape:
            raise ValueError(f"actions must have shape {shape}, got {tuple(a.shape)}")
        if kind not in "fiu":
            raise TypeError(f"actions must be numeric (real numbers), got dtype {a.dtype}")
        # The actions as given are checked, where they are (a host array with numpy, a tensor on its
        # device), before they take the simulator's dtype, which a finite float64 action can exceed.
        ns, host = (xp, be.to_numpy) if on_device else (NUMPY, np.asarray)
        # A finite sum means that every action is finite (a NaN or an infinity makes the sum one); the
        # actions are checked one by one only otherwise, or when some worlds are inactive.
        with np.errstate(over="ignore", invalid="ignore"):  # (huge or opposite infinite actions)
            total = float(ns.sum(a)) if active is None else math.nan
        finite = None if math.isfinite(total) else ns.isfinite(a)
        if finite is not None and active is not None:
            idle = ~np.asarray(active, dtype=bool)
            idle = idle if not on_device else xp.asarray(idle, device=a.device)
            finite = finite | idle[:, None, None]
        if finite is not None and not bool(ns.all(finite)):
            bad = np.argwhere(~host(ns.all(finite, axis=2)))
            world, agent = (int(v) for v in bad[0])
            value = a[world, agent].tolist()  # (any dtype and device: bfloat16 has no numpy twin)
            name = self.config.agent_names[agent]
            raise ValueError(f"action of {name} in world {world} is not finite: {value}")
        a = be.from_actions(a)  # (float64 actions beyond float32's range: its largest, clipped)
        # The kernels read the actions world-last, (2, N, B): lay them out so in memory, once.
        return kernels.world_last(xp, be.contiguous(kernels.world_last(xp, a)))

    def step(self, actions: ArrayLike, active: ArrayLike | None = None) -> StepResult:
        """Advance every world (or the worlds selected by ``active``) by one step.

        Args:
            actions: ``(B, N, 2)`` forces in ``[-1, 1]`` (values outside are clipped; frozen agents'
                actions and inactive worlds' actions are ignored, the latter need not be finite).
            active: ``(B,)`` bool selecting the worlds to advance; ``None`` (the default) advances all.
                An inactive world is not touched at all (its state, ``steps``, ``outcome`` and stream
                stay as they are, a finished world stays finished); its row of the result is its
                current observation, the current ``outcome``, reward 0 and all-false ``terminated``,
                ``truncated``, ``acted`` and ``events``. Only the active worlds must be running.

        Raises:
            RuntimeError: if a world to advance has ended and was not reset.
            ValueError: bad actions (see :meth:`check_actions`) or an ``active`` that is not ``(B,)`` bool.
        """
        if active is None:
            _require_running(self._needs_reset)
            return self._advance(*self._kernel_step(self._state, self.check_actions(actions)))
        idx = self._selected(active, "active")
        m = np.zeros(self.num_worlds, dtype=bool)
        m[idx] = True
        _require_running(self._needs_reset & m)
        return self._advance(*self._step_masked(self.check_actions(actions, active=m), m))

    def _step_checked(self, a: Array) -> StepResult:
        """:meth:`step` of every world with actions already checked: what :meth:`check_actions` returns,
        or a ``(B, N, 2)`` array of the backend's float dtype that passed the same checks (the one-world
        envs check each agent's action and name it in their errors; checking twice would only cost).

        Raises:
            RuntimeError: if a world has ended and was not reset.
        """
        _require_running(self._needs_reset)
        return self._advance(*self._kernel_step(self._state, a))

    def _kernel_step(self, state: State, actions: Array) -> tuple[State, StepResult]:
        """:func:`odg_env.sim.kernels.step` of every world, ``chunk_worlds`` worlds per kernel call (or
        the size :class:`ChunkTuner` tries, while it runs)."""
        tuner = self._tuner
        if tuner is None:
            return self._chunked_step(state, actions, self._chunk_worlds)
        start = time.perf_counter()
        try:
            out = self._chunked_step(state, actions, tuner.next())
        except BaseException:  # (a size that fails, e.g. out of memory, ends the trial: the default stays)
            self._tuner = None
            raise
        chosen = tuner.record(time.perf_counter() - start)
        if chosen is not None:
            self._chunk_worlds, self._tuner = chosen, None
        return out

    def _chunked_step(self, state: State, actions: Array, c: int) -> tuple[State, StepResult]:
        """:func:`odg_env.sim.kernels.step` of every world, ``c`` worlds per kernel call."""
        b = self.num_worlds
        if c >= b:
            new, result = self._kernel_call(state, actions)
            if self._obs_out is None:
                return new, result
            self._obs_out[...] = result.obs
            return new, result._replace(obs=self._obs_out)
        xp = self.backend.xp
        parts, obs = [], self._obs_out
        for lo in range(0, b, c):
            w = slice(lo, min(lo + c, b))
            part = State(state.pos[w], state.vel[w], state.alive[w], state.target[w], state.steps[w],
                         state.outcome[w])  # fmt: skip
            new, result = self._kernel_call(part, actions[w])
            # The observations, the largest output, go to their place at once (a chunk's own array is
            # freed before the next chunk is stepped: the step's peak memory holds them once).
            if obs is None:
                obs = xp.empty((b, *result.obs.shape[1:]), dtype=result.obs.dtype, device=self.backend.device)
            obs[w] = result.obs
            parts.append((new, result._replace(obs=None)))
        return _join_worlds(xp, state, parts, obs)

    def _kernel_call(self, state: State, actions: Array) -> tuple[State, StepResult]:
        """One :func:`odg_env.sim.kernels.step` of the worlds of ``state``, padded on numpy with a copy of
        the last world when agents times worlds is a multiple of :data:`ALIASED_ENTRIES`."""
        w = state.steps.shape[0]
        if not self.backend.is_numpy or (self.n_agents * w) % ALIASED_ENTRIES:
            return kernels.step(self.params, state, actions)
        xp = self.backend.xp
        new, result = kernels.step(self.params, _pad_world(xp, state), _pad_world(xp, actions))
        return _first_worlds(new, w), _first_worlds(result, w)

    def _advance(self, state: State, result: StepResult) -> StepResult:
        """Make ``state`` the current one and mark the worlds ``result`` ended as needing a reset."""
        self._state = state
        # (A copy: the caller may write into the arrays it gets. One world has no partial reset.)
        keep = self.num_worlds > 1 and self._obs_out is None
        obs = self.backend.xp.asarray(result.obs, copy=True) if keep else None
        self._last_obs = None if obs is None else (state, obs)
        # Ended: an outcome code other than RUNNING (0); into the simulator's own array.
        np.logical_or(self._needs_reset, self.backend.to_numpy(result.outcome), out=self._needs_reset)
        return result

    def _step_masked(self, a: Array, m: NDArray[np.bool_]) -> tuple[State, StepResult]:
        """:meth:`step` of the worlds ``m``: every world is computed, the inactive ones are kept as they were."""
        be, xp, old = self.backend, self.backend.xp, self._state
        on = be.asarray(m, dtype=xp.bool)
        on2, on3 = on[:, None], on[:, None, None]
        new, r = self._kernel_step(old, xp.where(on3, a, 0.0))
        state = State(
            pos=xp.where(on3, new.pos, old.pos),
            vel=xp.where(on3, new.vel, old.vel),
            alive=xp.where(on2, new.alive, old.alive),
            target=old.target,
            steps=xp.where(on, new.steps, old.steps),
            outcome=xp.where(on, new.outcome, old.outcome),
        )
        ev = r.events
        result = StepResult(
            obs=observe(self.params, state),
            rewards=xp.where(on2, r.rewards, 0.0),
            terminated=r.terminated & on2,
            truncated=r.truncated & on2,
            acted=r.acted & on2,
            events=Events(
                contacts=lambda: ev.contacts & on3,
                collisions=lambda: xp.where(on2, ev.collisions, 0),
                crashed=ev.crashed & on2,
                hit_target=ev.hit_target & on2,
                intercepted=ev.intercepted & on2,
                defender_hit=ev.defender_hit & on2,
            ),
            outcome=state.outcome,
        )
        return state, result

    # ------------------------------------------------------------------ views
    def observe(self) -> Array:
        """``(B, N, obs_dim)`` float32 observations of the current state."""
        return observe(self.params, self._state)

    def state(self) -> Array:
        """``(B, state_dim)`` float32 global states (see :func:`odg_env.sim.observations.global_state`)."""
        return global_state(self.params, self._state)


def check_frozen_still(config: ODGConfig, vel: NDArray[Any], alive: NDArray[Any]) -> None:
    """Refuse a state whose frozen agents move: ``(B, N, 2)`` velocities, ``(B, N)`` alive flags.

    Raises:
        ValueError: naming the first frozen agent with a nonzero velocity, its world and its velocity.
    """
    moving = np.any(vel != 0, axis=-1) & ~alive
    if moving.any():
        world, agent = (int(i) for i in np.argwhere(moving)[0])
        raise ValueError(
            f"simulator state gives frozen agents (alive False) a velocity, theirs is 0: agent "
            f"{config.agent_names[agent]} of world {world} has {vel[world, agent].tolist()}"
        )


def _require_running(ended: NDArray[np.bool_]) -> None:
    """Refuse to step the worlds of ``ended`` (``(B,)`` bool, those to step that have ended)."""
    if np.count_nonzero(ended):  # (the cheapest test of a small bool array; ended.any() costs a wrapper)
        worlds = np.flatnonzero(ended)[:8].tolist()
        raise RuntimeError(f"worlds {worlds} have ended (or were never reset); call reset first")


def _seeds(seed: int | Sequence[int | None], count: int) -> list[int | None]:
    """Per-world seeds: ``seed + k`` for an int, or one entry (int or ``None``) per world."""
    if isinstance(seed, bool):
        raise TypeError(f"seed must be an int, a sequence of ints or None, got {seed!r}")
    if isinstance(seed, int | np.integer):
        if int(seed) < 0:
            raise ValueError(f"seed must be non-negative, got {seed!r}")
        return [int(seed) + k for k in range(count)]
    if not isinstance(seed, Sequence | np.ndarray):
        raise TypeError(f"seed must be an int, a sequence of ints or None, got {seed!r}")
    seeds = list(seed)
    if len(seeds) != count:
        raise ValueError(f"got {len(seeds)} seeds for {count} worlds")
    out: list[int | None] = []
    for s in seeds:
        if s is not None and (isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0):
            raise ValueError(f"seeds must be non-negative ints or None, got {s!r}")
        out.append(None if s is None else int(s))
    return out
