"""Speed benchmark: odg_env against MPE2 (and VMAS / JaxMARL when available), one run, same machine.

Every contender plays the 3v3 game (MPE2: ``simple_tag_v3`` or ``simple_tag_v4``, whichever the
installed mpe2 provides, with ``num_good=3, num_adversaries=3, num_obstacles=0,
continuous_actions=True, max_cycles=25``) with uniformly random actions:

* an *env-step* is one step of one world; a batched step of ``B`` worlds counts ``B``;
* the random actions are pre-generated outside the timed region (a pool of 64 per contender, cycled,
  fewer where 64 would exceed 64 MiB), the same for every contender; for the torch backend the pool
  is already on the backend; building the per-agent action dict of the PettingZoo APIs *is* timed,
  identically for odg_env and MPE2;
* resets are included: the PettingZoo envs are reset when the episode ends, the batched core resets its
  finished worlds by mask (``sim.reset(mask=sim.done)``) inside the timed loop, ``make_vec`` autoresets;
* each measurement runs a warm-up (excluded), then ``--repeats`` timed repeats of at least
  ``--min-time`` seconds each; the table shows the median (and the JSON every repeat) and the
  process's CPU time over wall time during the repeats (``cpu/wall``: 1.00 is one busy core);
* torch rows set ``torch.set_num_threads`` (recorded in the row); the "both cores" rows compare
  ``ShardedODG`` (one batch in 1 and ``os.cpu_count()`` shards: the first in the timing process, the
  others in worker processes) and torch's intra-op
  threads with independent numpy processes started together (the ceiling);
* peak memory is measured in a fresh process per row (not timed): the :mod:`tracemalloc` peak (the
  Python heap and numpy's array buffers; it does not see torch's allocator) and the growth of the
  process's peak RSS, over building the simulator, one ``reset`` and its first steps (with resets):
  those of its chunk-size trial, which tries every size it may keep, and at least 3;
* JaxMARL runs in its own environment: ``--jaxmarl-python PATH`` runs ``bench_jaxmarl.py`` with that
  interpreter and adds its rows (or JaxMARL is measured in-process when ``jax`` imports here).

Usage::

    python benchmarks/bench_env.py --out benchmarks/results/2026-12-14.json \\
        --jaxmarl-python /tmp/venv-jax/bin/python
    python benchmarks/bench_env.py --quick          # a smoke run: fewer, shorter repeats
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.metadata
import json
import multiprocessing as mp
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import odg_env
from odg_env import BatchedODG, ODGConfig
from odg_env.sim import ShardedODG, make_backend

BATCH_SIZES = (1, 32, 1024, 4096, 65536)
MAKE_VEC_SIZES = (1, 32, 1024, 4096)
TORCH_SIZES = (4096, 65536)
TORCH_DTYPES = ("float64", "float32")
CORES_SIZES = (8192, 65536)
SCALING_AGENTS = ((3, 3), (10, 10), (20, 20), (50, 50))
SCALING_BATCH = 1024
MEMORY_AGENTS = ((3, 3), (10, 10))
MEMORY_BATCH = 65536
JAXMARL_SIZES = (4096,)
#: Alternating pairs of fresh processes (numpy core, JaxMARL) at B = JAXMARL_PAIRS_B, 3 repeats each.
JAXMARL_PAIRS = 5
JAXMARL_PAIRS_B = 4096
ACTION_POOL = 64
POOL_BYTES = 64 << 20
MPE2_VERSIONS = ("simple_tag_v3", "simple_tag_v4")
MPE2_KWARGS: dict[str, Any] = {
    "num_good": 3,
    "num_adversaries": 3,
    "num_obstacles": 0,
    "continuous_actions": True,
    "max_cycles": 25,
}
HERE = Path(__file__).resolve().parent
SECTIONS = ("pettingzoo", "core", "torch", "cores", "make_vec", "vmas", "jaxmarl", "agents", "memory")


@dataclass
class Row:
    """One measured (or skipped) contender."""

    group: str
    contender: str
    num_envs: int
    n_agents: int
    env_steps_per_s: float | None = None
    repeats: list[float] = field(default_factory=list)
    ratio_to_mpe2: float | None = None
    peak_mib: float | None = None
    note: str = ""
    backend: str = ""
    dtype: str = ""
    threads: int | None = None
    processes: int = 1
    cpu_per_wall: float | None = None
    ns_per_pair_step: float | None = None
    rss_mib: float | None = None


# ---------------------------------------------------------------------------------------- timing
def calibrate(run: Callable[[int], int], min_time: float) -> int:
    """Warm up ``run`` (excluded) and return the loop count ``k`` that lasts about ``min_time`` s."""
    k = 1
    while True:
        t0 = time.perf_counter()
        run(k)
        elapsed = time.perf_counter() - t0
        if elapsed >= min(0.2, min_time / 2) or k >= 1 << 20:
            break
        k *= 2
    return max(1, round(k * min_time / max(elapsed, 1e-9)))


def timed(run: Callable[[int], int], k: int, repeats: int) -> tuple[list[float], float]:
    """Env-steps/s of ``repeats`` repeats of ``run(k)`` and the process's CPU time / wall time over them."""
    rates = []
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for _ in range(repeats):
        t0 = time.perf_counter()
        steps = run(k)
        rates.append(steps / (time.perf_counter() - t0))
    return rates, (time.process_time() - cpu0) / (time.perf_counter() - wall0)


def measure(run: Callable[[int], int], repeats: int, min_time: float) -> tuple[list[float], float]:
    """Env-steps per second of ``repeats`` timed repeats of ``run`` after a warm-up, and cpu/wall.

    ``run(k)`` performs ``k`` loop iterations and returns the number of env-steps they made. The
    warm-up (excluded) also calibrates ``k`` so that each repeat lasts about ``min_time`` seconds.
    """
    return timed(run, calibrate(run, min_time), repeats)


def _box_pool(rng: np.random.Generator, spaces: dict[str, Any], count: int) -> list[dict[str, np.ndarray]]:
    """``count`` dicts of uniform random actions, one per agent, within each agent's Box."""
    return [
        {agent: rng.uniform(box.low, box.high, box.shape).astype(box.dtype) for agent, box in spaces.items()}
        for _ in range(count)
    ]


def parallel_env_loop(env: Any, seed: int) -> Callable[[int], int]:
    """A PettingZoo ``ParallelEnv`` loop with pre-generated random actions and resets at episode end."""
    rng = np.random.default_rng(seed)
    pool = _box_pool(rng, {a: env.action_space(a) for a in env.possible_agents}, ACTION_POOL)
    env.reset(seed=seed)
    t = 0

    def run(k: int) -> int:
        nonlocal t
        for _ in range(k):
            actions = pool[t % ACTION_POOL]
            env.step({a: actions[a] for a in env.agents})
            t += 1
            if not env.agents:
                env.reset()
        return k

    return run


def default_dtype(backend: str) -> str:
    """The float dtype a ``BatchedODG`` of ``backend`` computes in without ``dtype=`` (for the rows)."""
    dtype = make_backend(backend).float_dtype
    return np.dtype(dtype).name if backend == "numpy" else str(dtype).removeprefix("torch.")


def core_loop(
    config: ODGConfig,
    num_worlds: int,
    seed: int,
    backend: str = "numpy",
    dtype: str | None = None,
    device: str | None = None,
) -> Callable[[int], int]:
    """The batched core: ``step`` then ``reset(mask=done)`` of the finished worlds (each step reads the
    outcome back to the host, so a GPU step is complete when the loop goes on)."""
    sim = BatchedODG(config, num_worlds=num_worlds, backend=backend, dtype=dtype, device=device)
    return masked_reset_loop(sim, config, num_worlds, seed, sim.backend.asarray)


def masked_reset_loop(
    sim: Any, config: ODGConfig, num_worlds: int, seed: int, convert: Callable[[Any], Any] = np.asarray
) -> Callable[[int], int]:
    """:func:`core_loop`'s loop on any simulator of the batched API (``BatchedODG``, ``ShardedODG``):
    ``step`` then ``reset(mask=done)``; the action pool goes through ``convert`` before timing."""
    rng = np.random.default_rng(seed)
    pool_size = min(ACTION_POOL, max(2, POOL_BYTES // (num_worlds * config.n_agents * 16)))
    host = rng.uniform(-1.0, 1.0, (pool_size, num_worlds, config.n_agents, 2))
    pool = [convert(a) for a in host]  # on the simulator's backend, in its dtype
    sim.reset(seed=seed)
    t = 0

    def run(k: int) -> int:
        nonlocal t
        for _ in range(k):
            sim.step(pool[t % pool_size])
            t += 1
            done = sim.done
            if done.any():
                sim.reset(mask=done)
        return k * num_worlds

    while getattr(sim, "tuning", False):  # the trial of chunk sizes (BatchedODG), before any timing
        run(1)
    return run


def vector_env_loop(envs: Any, num_envs: int, seed: int) -> Callable[[int], int]:
    """A Gymnasium ``VectorEnv`` loop (it autoresets on its own)."""
    rng = np.random.default_rng(seed)
    box = envs.action_space
    pool = rng.uniform(box.low, box.high, (ACTION_POOL, *box.shape)).astype(box.dtype)
    envs.reset(seed=seed)
    t = 0

    def run(k: int) -> int:
        nonlocal t
        for _ in range(k):
            envs.step(pool[t % ACTION_POOL])
            t += 1
        return k * num_envs

    return run


def _rss_now_kib() -> int:
    with open("/proc/self/statm", encoding="ascii") as f:
        return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)


def _memory_worker(
    nd: int, na: int, num_worlds: int, backend: str, dtype: str | None, trace: bool
) -> tuple[float, float]:
    """In a fresh process: tracemalloc peak (or NaN) and peak-RSS growth (MiB) of a simulator's first steps."""
    if backend == "torch":
        import torch

        torch.set_num_threads(1)
    config = ODGConfig(n_defenders=nd, n_attackers=na)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (num_worlds, config.n_agents, 2))
    BatchedODG(config, num_worlds=1, backend=backend, dtype=dtype).reset(seed=0)  # import-time costs
    base_kib = _rss_now_kib()
    if trace:
        tracemalloc.start()
    sim = BatchedODG(config, num_worlds=num_worlds, backend=backend, dtype=dtype)
    sim.reset(seed=0)
    acts = sim.backend.asarray(actions)
    steps = 0
    while steps < 3 or sim.tuning:  # (the chunk-size trial's steps, each size it tries, then 3 more)
        steps += 1
        sim.step(acts)
        done = sim.done
        if done.any():
            sim.reset(mask=done)
    peak = tracemalloc.get_traced_memory()[1] if trace else float("nan")
    if trace:
        tracemalloc.stop()
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20, (peak_kib - base_kib) / 1024


def fresh(row: Callable[..., Any], *args: Any) -> Any:
    """``row(*args)`` run in a fresh process (``spawn``), as pyperf runs every benchmark; its exception,
    or a ``BrokenProcessPool`` if the process dies, is raised here.

    A row measured after others in one process inherits their heap: in a run of every section,
    ``ShardedODG`` (whose calling process steps shard 0) made 1.38M env-steps/s after the B = 65536 rows,
    against 1.68M in a ``--only cores`` run minutes later. Each row of the batched sections starts clean,
    like the independent processes of its ceiling row and JaxMARL's own process.
    """
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as pool:
        return pool.submit(row, *args).result()


def peak_memory_mib(
    config: ODGConfig, num_worlds: int, backend: str = "numpy", dtype: str | None = None
) -> tuple[float | None, float]:
    """(tracemalloc peak, peak-RSS growth) in MiB of building a simulator, one reset, the steps of its
    chunk-size trial (:class:`~odg_env.sim.batched.ChunkTuner`: every size it tries) and at least 3 steps.

    Each in its own fresh process, so that the RSS high-water mark is this simulator's alone and does
    not include tracemalloc's own bookkeeping. tracemalloc does not see torch's allocator: ``None``
    for torch.
    """
    args = (config.n_defenders, config.n_attackers, num_worlds, backend, dtype)
    traced = fresh(_memory_worker, *args, True)[0] if backend == "numpy" else None
    rss = fresh(_memory_worker, *args, False)[1]
    return traced, rss


def _torch_threads(n: int | None) -> int | None:
    """Set torch's intra-op threads to ``n`` (when given) and return the previous count."""
    import torch

    previous = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(n)
    return previous


# ---------------------------------------------------------------------------------------- contenders
def mpe2_tag() -> tuple[Any, str] | str:
    """The installed mpe2's simple_tag module and its name, or why there is none."""
    import importlib

    errors = []
    for name in MPE2_VERSIONS:
        try:
            return importlib.import_module(f"mpe2.{name}"), name
        except ImportError as err:
            errors.append(str(err))
    return "; ".join(errors)


def measure_alternating(
    runs: list[Callable[[int], int]], repeats: int, min_time: float, mirrored: bool = False
) -> list[tuple[list[float], float]]:
    """:func:`measure` of several loops whose repeats alternate (A, B, A, B, ...), so that a drift of
    the machine's speed during the run affects each alike and their ratio stays fair; ``mirrored``: every
    other round in reverse order (A, B, C, C, B, A, ...), so that a steady drift favours none either."""
    counts = [calibrate(run, min_time) for run in runs]
    rates: list[list[float]] = [[] for _ in runs]
    cpu: list[float] = [0.0 for _ in runs]
    for repeat in range(repeats):
        order = range(len(runs) - 1, -1, -1) if mirrored and repeat % 2 else range(len(runs))
        for i in order:
            r, c = timed(runs[i], counts[i], 1)
            rates[i] += r
            cpu[i] += c / repeats
    return list(zip(rates, cpu, strict=True))


def bench_pettingzoo(repeats: int, min_time: float) -> list[Row]:
    """odg_env's ``parallel_env`` and MPE2's ``simple_tag``, their repeats alternating."""
    odg_run = parallel_env_loop(odg_env.parallel_env(), seed=0)
    found = mpe2_tag()
    if isinstance(found, str):
        rates, cpu = measure(odg_run, repeats, min_time)
        return [
            Row("ParallelEnv", "odg_env parallel_env (3v3)", 1, 6, statistics.median(rates), rates,
                backend="numpy", cpu_per_wall=cpu),
            Row("ParallelEnv", "MPE2 simple_tag", 1, 6, note=f"skipped: {found}"),
        ]  # fmt: skip
    module, name = found
    mpe_run = parallel_env_loop(module.parallel_env(**MPE2_KWARGS), seed=0)
    (odg_rates, odg_cpu), (mpe_rates, mpe_cpu) = measure_alternating([odg_run, mpe_run], repeats, min_time)
    return [
        Row("ParallelEnv", "odg_env parallel_env (3v3)", 1, 6, statistics.median(odg_rates), odg_rates,
            backend="numpy", cpu_per_wall=odg_cpu, note="repeats alternating with MPE2's"),
        Row("ParallelEnv", f"MPE2 {name} (mpe2 {_version('mpe2')})", 1, 6, statistics.median(mpe_rates),
            mpe_rates, cpu_per_wall=mpe_cpu, note="repeats alternating with odg_env's"),
    ]  # fmt: skip


def core_row(
    group: str,
    config: ODGConfig,
    b: int,
    repeats: int,
    min_time: float,
    backend: str = "numpy",
    dtype: str | None = None,
    threads: int | None = None,
    device: str | None = None,
) -> Row:
    """One ``BatchedODG`` row; torch rows run with ``threads`` intra-op threads (on ``device``)."""
    previous = _torch_threads(threads) if backend == "torch" else None
    try:
        rates, cpu = measure(core_loop(config, b, 0, backend, dtype, device), repeats, min_time)
    finally:
        if previous is not None:
            _torch_threads(previous)
    return batched_row(group, config, b, rates, cpu, backend, dtype, threads, device)


def batched_row(
    group: str,
    config: ODGConfig,
    b: int,
    rates: list[float],
    cpu: float,
    backend: str = "numpy",
    dtype: str | None = None,
    threads: int | None = None,
    device: str | None = None,
    note: str = "",
) -> Row:
    """The row of a ``BatchedODG`` measured at ``rates`` (env-steps/s of each repeat), named by its game
    and backend, with its cost per pair of agents and step."""
    n = config.n_agents
    where = device or "cpu"
    label = (
        "numpy"
        if backend == "numpy"
        else f"torch {where} {dtype}"
        + (f", {threads} thread{'s' * (threads != 1)}" if where == "cpu" else "")
    )
    rate = statistics.median(rates)
    return Row(
        group,
        f"odg_env BatchedODG {config.n_defenders}v{config.n_attackers}, {label}",
        b,
        n,
        rate,
        rates,
        backend=backend,
        dtype=dtype or default_dtype(backend),
        threads=threads if backend == "torch" else 1,
        cpu_per_wall=cpu,
        ns_per_pair_step=1e9 / (rate * n * (n - 1)),
        note=note,
    )


def bench_core(repeats: int, min_time: float, sizes: tuple[int, ...]) -> list[Row]:
    return [fresh(core_row, "batched core", ODGConfig(), b, repeats, min_time) for b in sizes]


def bench_torch(repeats: int, min_time: float, sizes: tuple[int, ...], device: str = "cpu") -> list[Row]:
    """The torch backend on one thread on the CPU, or on ``device`` (e.g. ``cuda``)."""
    try:
        import torch
    except ImportError as err:
        return [Row("torch backend", f"odg_env BatchedODG, torch {device}", 0, 6, note=f"skipped: {err}")]
    if device != "cpu" and not (device.startswith("cuda") and torch.cuda.is_available()):
        return [Row("torch backend", f"odg_env BatchedODG, torch {device}", 0, 6, note="skipped: no CUDA")]
    rows = []
    for dtype in TORCH_DTYPES:
        for b in sizes:
            rows.append(
                fresh(core_row, "torch backend", ODGConfig(), b, repeats, min_time, "torch", dtype, 1, device)
            )
    return rows


def _process_worker(num_worlds: int, repeats: int, min_time: float, barrier: Any, queue: Any) -> None:
    """One of the independent numpy processes: calibrate, wait for the others, time."""
    run = core_loop(ODGConfig(), num_worlds, seed=os.getpid())
    k = calibrate(run, min_time)
    barrier.wait()
    queue.put(timed(run, k, repeats))


def independent_processes(num_worlds: int, processes: int, repeats: int, min_time: float) -> Row:
    """``processes`` independent numpy simulators of ``num_worlds`` worlds each, timed together."""
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(processes), ctx.Queue()
    procs = [
        ctx.Process(target=_process_worker, args=(num_worlds, repeats, min_time, barrier, queue))
        for _ in range(processes)
    ]
    for p in procs:
        p.start()
    results = [queue.get() for _ in procs]
    for p in procs:
        p.join()
    # Repeat i of every process overlaps in time: the aggregate of repeat i is the sum over processes.
    total = [sum(r[0][i] for r in results) for i in range(repeats)]
    return Row(
        "both cores",
        f"{processes} independent numpy processes of {num_worlds} worlds (3v3), summed",
        processes * num_worlds,
        6,
        statistics.median(total),
        total,
        backend="numpy",
        dtype="float64",
        threads=1,
        processes=processes,
        cpu_per_wall=sum(r[1] for r in results),
        note="per process: " + ", ".join(f"{statistics.median(r[0]):,.0f}" for r in results),
    )


def sharded_row(num_worlds: int, workers: int, repeats: int, min_time: float) -> Row:
    """``ShardedODG`` of ``num_worlds`` worlds in ``workers`` shards (3v3), results not copied."""
    config = ODGConfig()
    with ShardedODG(config, num_worlds, workers=workers, copy=False) as sim:
        rates, cpu = measure(masked_reset_loop(sim, config, num_worlds, 0), repeats, min_time)
    n = config.n_agents
    rate = statistics.median(rates)
    return Row(
        "both cores",
        f"odg_env ShardedODG 3v3, numpy, {workers} shard{'s' * (workers != 1)}",
        num_worlds,
        n,
        rate,
        rates,
        backend="numpy",
        dtype="float64",
        threads=1,
        processes=workers,
        cpu_per_wall=cpu,
        ns_per_pair_step=1e9 / (rate * n * (n - 1)),
        note="cpu/wall is the calling process's alone (it steps shard 0; the workers step the others)",
    )


def bench_cores(repeats: int, min_time: float, sizes: tuple[int, ...], half: int) -> list[Row]:
    cores = os.cpu_count() or 1
    rows = [fresh(core_row, "both cores", ODGConfig(), sizes[0], repeats, min_time)]
    for workers in sorted({1, cores}):
        rows.append(fresh(sharded_row, sizes[0], workers, repeats, min_time))
    if cores > 1:  # the batch of the JaxMARL comparison on every core, as XLA runs it
        rows.append(fresh(sharded_row, half, cores, repeats, min_time))
    try:
        import torch  # noqa: F401
    except ImportError as err:
        rows.append(Row("both cores", "odg_env BatchedODG, torch cpu", 0, 6, note=f"skipped: {err}"))
    else:
        for dtype in TORCH_DTYPES:
            for b in sizes:
                rows.append(
                    fresh(core_row, "both cores", ODGConfig(), b, repeats, min_time, "torch", dtype, cores)
                )
    rows.append(independent_processes(half, cores, repeats, min_time))
    return rows


def bench_make_vec(repeats: int, min_time: float, sizes: tuple[int, ...]) -> list[Row]:
    import gymnasium

    env_id = "odg_env/ODG-Defense-v0"
    if env_id not in gymnasium.registry:
        return [Row("make_vec", env_id, 0, 6, note=f"skipped: {env_id} is not registered")]
    rows = []
    for b in sizes:
        envs = gymnasium.make_vec(
            env_id, num_envs=b, vectorization_mode="vector_entry_point", opponent="random"
        )
        rates, cpu = measure(vector_env_loop(envs, b, seed=0), repeats, min_time)
        envs.close()
        rows.append(
            Row(
                "make_vec",
                f"{env_id} vector_entry_point, random opponent",
                b,
                6,
                statistics.median(rates),
                rates,
                backend="numpy",
                cpu_per_wall=cpu,
            )
        )
    return rows


def bench_vmas(repeats: int, min_time: float, sizes: tuple[int, ...]) -> list[Row]:
    try:
        import torch
        import vmas
    except ImportError as err:
        return [Row("VMAS", "vmas simple_tag", 0, 6, note=f"skipped: VMAS is not installed ({err})")]
    rows = []
    for b in sizes:
        env = vmas.make_env(
            "simple_tag", num_envs=b, device="cpu", continuous_actions=True, max_steps=25,
            num_good_agents=3, num_adversaries=3, num_landmarks=0, seed=0,
        )  # fmt: skip
        gen = torch.Generator().manual_seed(0)
        pool = [
            [torch.rand((b, env.get_agent_action_size(a)), generator=gen) * 2 - 1 for a in env.agents]
            for _ in range(8)
        ]
        env.reset()
        t = 0

        def run(k: int, env: Any = env, pool: Any = pool, b: int = b) -> int:
            nonlocal t
            for _ in range(k):
                _, _, dones, _ = env.step(pool[t % len(pool)])
                t += 1
                finished = dones.nonzero().flatten().tolist()
                for i in finished:
                    env.reset_at(i)
            return k * b

        rates, cpu = measure(run, repeats, min_time)
        rows.append(
            Row("VMAS", "vmas simple_tag (torch, cpu)", b, 6, statistics.median(rates), rates,
                threads=torch.get_num_threads(), cpu_per_wall=cpu)
        )  # fmt: skip
    return rows


def bench_jaxmarl(
    repeats: int, min_time: float, sizes: tuple[int, ...], python: str | None
) -> tuple[list[Row], dict[str, Any]]:
    """JaxMARL rows: from ``bench_jaxmarl.py`` run by ``python`` (XLA on every core, then pinned to one
    core), or in-process when jax imports here (every core only)."""
    args = ["--sizes", *map(str, sizes), "--repeats", str(repeats), "--min-time", str(min_time), "--json"]
    if python is not None:
        payload: dict[str, Any] = {"rows": []}
        failed: list[Row] = []
        for cpus in ([], ["--cpus", "1"]):
            proc = subprocess.run(
                [python, str(HERE / "bench_jaxmarl.py"), *args, *cpus],
                capture_output=True,
                text=True,
                check=False,
            )
            if proc.returncode != 0:  # (the other run's rows are kept)
                tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
                name = "MPE_simple_tag_v3" + (", 1 core" if cpus else "")
                failed.append(Row("JaxMARL", name, 0, 6, note=f"failed: {tail[0]}"))
                continue
            part = json.loads(proc.stdout.strip().splitlines()[-1])
            payload["rows"] += part["rows"]
            payload["versions"] = part["versions"]
        if not payload["rows"]:
            return failed, {}
    else:
        try:
            import jax  # noqa: F401
            import jaxmarl  # noqa: F401
        except ImportError as err:
            note = f"skipped: JaxMARL is not installed ({err}); see --jaxmarl-python"
            return [Row("JaxMARL", "MPE_simple_tag_v3", 0, 6, note=note)], {}
        sys.path.insert(0, str(HERE))
        import bench_jaxmarl

        payload = {"rows": [bench_jaxmarl.bench(b, repeats, min_time) for b in sizes]}
        payload["versions"] = bench_jaxmarl.versions()
    known = set(Row.__dataclass_fields__)
    rows = []
    for r in payload["rows"]:
        extra = {k: v for k, v in r.items() if k not in known}
        row = Row(**{k: v for k, v in r.items() if k in known})
        row.backend = "jax cpu"
        row.note = "; ".join([row.note, *(f"{k} {v:.1f} s" for k, v in extra.items() if k == "compile_s")])
        row.processes = 1
        if "cpus" in extra:
            row.note += f"; pinned to {extra['cpus']} core"
        rows.append(row)
    if python is not None:
        rows += failed
    info: dict[str, Any] = {"jaxmarl": payload.get("versions", {}), "jaxmarl_python": python}
    if python is not None and rows and not failed and JAXMARL_PAIRS_B in sizes:
        info["jaxmarl_pairs"] = jaxmarl_pairs(
            python, JAXMARL_PAIRS_B, JAXMARL_PAIRS, min(repeats, 3), min_time
        )
    return rows, info


def jaxmarl_pairs(python: str, b: int, pairs: int, repeats: int, min_time: float) -> list[dict[str, Any]]:
    """numpy's ``BatchedODG`` and JaxMARL (XLA on every core) at ``b`` worlds in ``pairs`` pairs of fresh
    processes, in alternating order (numpy first, then JaxMARL first, ...), each pair's ratio of medians.

    The two contenders run in different environments, so their rows in the table are minutes apart; on
    a machine whose speed drifts by 1.5x within minutes the ratio of those rows is partly the drift's.
    The median of these ratios, each of two runs seconds apart, is the goal's value. A pair that fails
    is recorded as ``{"num_worlds": b, "error": ...}`` and ends the pairs (the run's other rows stay).
    """
    args = ["--sizes", str(b), "--repeats", str(repeats), "--min-time", str(min_time), "--json"]

    def numpy_rate() -> float:
        row = fresh(core_row, "JaxMARL pairs", ODGConfig(), b, repeats, min_time)
        if not row.env_steps_per_s:
            raise RuntimeError(f"numpy's row gave no rate: {row.note}")
        return float(row.env_steps_per_s)

    def jax_rate() -> float:
        proc = subprocess.run(
            [python, str(HERE / "bench_jaxmarl.py"), *args], capture_output=True, text=True, check=False
        )
        lines = proc.stdout.strip().splitlines()
        if proc.returncode != 0 or not lines:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            raise RuntimeError(f"bench_jaxmarl.py exited with {proc.returncode}: {tail[0]}")
        return float(json.loads(lines[-1])["rows"][0]["env_steps_per_s"])

    out: list[dict[str, Any]] = []
    for i in range(pairs):
        try:
            if i % 2:
                jax, ours = jax_rate(), numpy_rate()
            else:
                ours, jax = numpy_rate(), jax_rate()
        except Exception as err:  # (a failed pair ends the pairs, not the run)
            out.append({"num_worlds": b, "error": f"{type(err).__name__}: {err}"})
            print(f"  JaxMARL pair  failed: {out[-1]['error']}", flush=True)
            break
        out.append({"num_worlds": b, "numpy": ours, "jaxmarl": jax, "ratio": ours / jax})
        print(f"  JaxMARL pair  numpy {ours:12,.0f} / JaxMARL {jax:12,.0f} env-steps/s = {ours / jax:.3g}",
              flush=True)  # fmt: skip
    return out


def scaling_rows(repeats: int, min_time: float) -> list[Row]:
    """``BatchedODG`` of every game of ``SCALING_AGENTS`` at ``SCALING_BATCH``, their repeats alternating
    (the scaling goal is a ratio of two of these rows)."""
    configs = [ODGConfig(n_defenders=nd, n_attackers=na) for nd, na in SCALING_AGENTS]
    runs = [core_loop(config, SCALING_BATCH, 0) for config in configs]
    note = "repeats alternating with the other games' (one fresh process)"
    return [
        batched_row("agents", config, SCALING_BATCH, rates, cpu, note=note)
        for config, (rates, cpu) in zip(configs, measure_alternating(runs, repeats, min_time), strict=True)
    ]


def bench_scaling(repeats: int, min_time: float) -> list[Row]:
    return fresh(scaling_rows, repeats, min_time)


def bench_memory(num_worlds: int) -> list[Row]:
    cases: list[tuple[str, str | None]] = [("numpy", None)]
    try:
        import torch  # noqa: F401
    except ImportError:
        pass
    else:
        cases += [("torch", d) for d in TORCH_DTYPES]
    rows = []
    for nd, na in MEMORY_AGENTS:
        config = ODGConfig(n_defenders=nd, n_attackers=na)
        for backend, dtype in cases:
            traced, rss = peak_memory_mib(config, num_worlds, backend, dtype)
            label = "numpy" if backend == "numpy" else f"torch cpu {dtype}"
            rows.append(
                Row(
                    "memory",
                    f"odg_env BatchedODG {nd}v{na}, {label}",
                    num_worlds,
                    nd + na,
                    peak_mib=traced,
                    rss_mib=rss,
                    backend=backend,
                    dtype=dtype or default_dtype(backend),
                    note="peak over construction, reset and the chunk trial's steps (at least 3); fresh process",
                )
            )
    return rows


# ---------------------------------------------------------------------------------------- output
def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def kernels_commit() -> str | None:
    """The commit of the odg_env being measured (with ``+dirty`` for uncommitted changes to it)."""
    root = Path(odg_env.__file__).resolve().parent.parent
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--", "odg_env"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return f"{head}+dirty" if dirty else head


def _numpy_cpu_dispatch() -> str:
    """:func:`odg_env.sim.backend.numpy_cpu_dispatch`, or ``"unknown"`` with an odg_env older than it
    (``ab_commits.py`` runs this file's loops against the odg_env of an older checkout)."""
    try:
        from odg_env.sim.backend import numpy_cpu_dispatch
    except ImportError:
        return "unknown"
    return numpy_cpu_dispatch()


def machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numpy_cpu_dispatch": _numpy_cpu_dispatch(),
        "torch": _version("torch"),
        "odg_env": _version("odg-env"),
        "odg_env_path": str(Path(odg_env.__file__).resolve().parent),
        "odg_env_commit": kernels_commit(),
        "mpe2": _version("mpe2"),
        "pettingzoo": _version("pettingzoo"),
        "gymnasium": _version("gymnasium"),
    }


def _fmt(v: float | None, spec: str) -> str:
    return "" if v is None else format(v, spec)


def table(rows: list[Row]) -> str:
    lines = [
        "| group | contender | B | agents | env-steps/s | x MPE2 single env | cpu/wall | ns/pair-step "
        "| peak MiB (tracemalloc) | peak RSS growth MiB |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r.env_steps_per_s is None and r.rss_mib is None and r.peak_mib is None:
            lines.append(f"| {r.group} | {r.contender} | | | {r.note} | | | | | |")
            continue
        lines.append(
            f"| {r.group} | {r.contender} | {r.num_envs} | {r.n_agents} | {_fmt(r.env_steps_per_s, ',.0f')} "
            f"| {_fmt(r.ratio_to_mpe2, ',.1f')} | {_fmt(r.cpu_per_wall, '.2f')} "
            f"| {_fmt(r.ns_per_pair_step, ',.1f')} | {_fmt(r.peak_mib, ',.0f')} | {_fmt(r.rss_mib, ',.0f')} |"
        )
    return "\n".join(lines)


def goals(rows: list[Row], pairs: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The issue's speed goals, each with the measured value and whether it is met (``pairs``: those of
    :func:`jaxmarl_pairs`, whose median ratio is a goal line of its own)."""

    def rate(group: str, b: int, starts: str) -> float | None:
        for r in rows:
            if r.group == group and r.num_envs == b and r.contender.startswith(starts) and r.env_steps_per_s:
                return r.env_steps_per_s
        return None

    def pair(group: str, agents: int) -> float | None:
        for r in rows:
            if r.group == group and r.n_agents == agents and r.ns_per_pair_step:
                return r.ns_per_pair_step
        return None

    out: list[dict[str, Any]] = []

    def goal(
        name: str, value: float | None, target: float, higher: bool = True, count: int | None = None
    ) -> None:
        met = None if value is None else (value >= target if higher else value <= target)
        out.append({"goal": name, "value": value, "target": target, "met": met})
        if count is not None:  # the number of measurements behind a median
            out[-1]["count"] = count

    numpy_4096 = rate("batched core", 4096, "odg_env BatchedODG 3v3, numpy")
    mpe = next(
        (r.env_steps_per_s for r in rows if r.group == "ParallelEnv" and r.contender.startswith("MPE2")), None
    )
    jax_4096 = next(
        (r.env_steps_per_s for r in rows if r.group == "JaxMARL" and r.num_envs == 4096
         and "core" not in r.contender and r.env_steps_per_s), None,
    )  # fmt: skip
    jax_4096_1 = next(
        (r.env_steps_per_s for r in rows if r.group == "JaxMARL" and r.num_envs == 4096
         and r.contender.endswith(", 1 core") and r.env_steps_per_s), None,
    )  # fmt: skip
    goal("numpy B=4096 / MPE2 single env >= 500", numpy_4096 / mpe if numpy_4096 and mpe else None, 500)
    goal("numpy B=4096 / JaxMARL B=4096 >= 2", numpy_4096 / jax_4096 if numpy_4096 and jax_4096 else None, 2)
    ratios = [q["ratio"] for q in pairs or () if q["num_worlds"] == 4096 and "ratio" in q]
    goal("numpy B=4096 / JaxMARL B=4096, median of the alternating pairs of processes >= 2",
         statistics.median(ratios) if ratios else None, 2, count=len(ratios))  # fmt: skip
    goal("numpy B=4096 / JaxMARL B=4096 pinned to one core (both on one core) >= 2",
         numpy_4096 / jax_4096_1 if numpy_4096 and jax_4096_1 else None, 2)  # fmt: skip
    sharded_4096 = next(
        (r.env_steps_per_s for r in rows if r.group == "both cores" and r.num_envs == 4096
         and "ShardedODG" in r.contender and (r.processes or 0) > 1 and r.env_steps_per_s), None,
    )  # fmt: skip
    goal("ShardedODG on every core / JaxMARL (XLA on every core) at B=4096 >= 2",
         sharded_4096 / jax_4096 if sharded_4096 and jax_4096 else None, 2)  # fmt: skip
    numpy_big = rate("batched core", 65536, "odg_env BatchedODG 3v3, numpy")
    for dtype in TORCH_DTYPES:
        t = rate("torch backend", 65536, f"odg_env BatchedODG 3v3, torch cpu {dtype}")
        goal(f"torch {dtype} 1 thread / numpy at B=65536 > 1", t / numpy_big if t and numpy_big else None, 1)
    # The torch backend as it comes: torch's intra-op threads on every core (numpy's step has one thread).
    for dtype in TORCH_DTYPES:
        t = rate("both cores", 65536, f"odg_env BatchedODG 3v3, torch cpu {dtype}")
        goal(f"torch {dtype} on every core's threads / numpy at B=65536 > 1",
             t / numpy_big if t and numpy_big else None, 1)  # fmt: skip
    both = [
        r.env_steps_per_s
        for r in rows
        if r.group == "both cores" and r.num_envs == 8192 and r.env_steps_per_s
    ]
    goal("best one-batch way to use every core at B=8192 >= 1.5M env-steps/s",
         max((r.env_steps_per_s or 0) for r in rows if r.group == "both cores" and r.num_envs == 8192
             and (r.processes == 1 or "ShardedODG" in r.contender) and r.env_steps_per_s)
         if both else None, 1.5e6)  # fmt: skip
    p20, p50 = pair("agents", 40), pair("agents", 100)
    goal("ns/pair-step 50v50 / 20v20 <= 1 (B=1024)", p50 / p20 if p20 and p50 else None, 1, higher=False)
    return out


def write_json(path: Path, payload: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(payload, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run: 3 repeats of 0.2 s, fewer sizes")
    parser.add_argument("--repeats", type=int, default=None, help="timed repeats per row (default 7)")
    parser.add_argument("--min-time", type=float, default=None, help="seconds per repeat (default 1.0)")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=SECTIONS,
        default=None,
        help="run only these sections (default: all; --quick leaves out agents and memory)",
    )
    parser.add_argument(
        "--jaxmarl-python", default=None, help="a Python with jaxmarl and jax installed: run bench_jaxmarl.py"
    )
    parser.add_argument(
        "--torch-device",
        default="cpu",
        help="the device of the torch section's rows (default cpu; e.g. cuda)",
    )
    parser.add_argument(
        "--torch-sizes", type=int, nargs="+", default=None, help="the torch section's batch sizes B"
    )
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (3 if args.quick else 7)
    min_time = args.min_time if args.min_time is not None else (0.2 if args.quick else 1.0)
    if repeats < 1 or min_time <= 0:
        parser.error(f"--repeats must be >= 1 and --min-time > 0, got {repeats} and {min_time}")
    quick = args.quick
    sizes = (1, 32) if quick else BATCH_SIZES
    vec_sizes = (1, 32) if quick else MAKE_VEC_SIZES
    torch_sizes = tuple(args.torch_sizes) if args.torch_sizes else (32,) if quick else TORCH_SIZES
    cores_sizes = (64,) if quick else CORES_SIZES
    jax_sizes = (32,) if quick else JAXMARL_SIZES

    started = dt.datetime.now(dt.UTC)
    load_start = os.getloadavg()
    rows: list[Row] = []
    extra: dict[str, Any] = {}

    def jaxmarl() -> list[Row]:
        new, info = bench_jaxmarl(repeats, min_time, jax_sizes, args.jaxmarl_python)
        extra.update(info)
        return new

    sections: dict[str, Callable[[], list[Row]]] = {
        "pettingzoo": lambda: bench_pettingzoo(repeats, min_time),
        "core": lambda: bench_core(repeats, min_time, sizes),
        "torch": lambda: bench_torch(repeats, min_time, torch_sizes, args.torch_device),
        "cores": lambda: bench_cores(repeats, min_time, cores_sizes, cores_sizes[0] // 2),
        "make_vec": lambda: bench_make_vec(repeats, min_time, vec_sizes),
        "vmas": lambda: bench_vmas(repeats, min_time, vec_sizes),
        "jaxmarl": jaxmarl,
        "agents": lambda: bench_scaling(repeats, min_time),
        "memory": lambda: bench_memory(MEMORY_BATCH),
    }
    chosen = args.only or [s for s in SECTIONS if not (quick and s in ("agents", "memory"))]
    for name in SECTIONS:
        if name not in chosen:
            continue
        section = sections[name]
        new = section()
        for r in new:
            what = (
                f"{r.env_steps_per_s:12,.0f} env-steps/s" if r.env_steps_per_s
                else f"rss +{r.rss_mib:,.0f} MiB" if r.rss_mib is not None else r.note
            )  # fmt: skip
            print(f"  {r.group:13s} {r.contender:62s} B={r.num_envs:<6d} {what}", flush=True)
        rows += new

    mpe = next((r for r in rows if r.group == "ParallelEnv" and r.contender.startswith("MPE2")), None)
    if mpe is not None and mpe.env_steps_per_s:
        for r in rows:
            if r.env_steps_per_s is not None:
                r.ratio_to_mpe2 = r.env_steps_per_s / mpe.env_steps_per_s

    command = "python " + " ".join(
        [Path(sys.argv[0]).as_posix(), *(argv if argv is not None else sys.argv[1:])]
    )
    info = machine()
    load = {"start": load_start, "end": os.getloadavg()}
    met = goals(rows, extra.get("jaxmarl_pairs"))
    print()
    print(f"{started:%Y-%m-%d %H:%M} UTC, {info['cpu']} x{info['cpu_count']}, numpy {info['numpy']}, "
          f"torch {info['torch']}, odg_env at {info['odg_env_commit']} ({info['odg_env_path']})")  # fmt: skip
    print(f"load average (1, 5, 15 min) at start {load['start']}, at end {load['end']}")
    print(f"command: {command}")
    print(f"medians of {repeats} repeats of >= {min_time:g} s, warm-up excluded, resets included")
    print(table(rows))
    print()
    for g in met:
        value = "n/a" if g["value"] is None else f"{g['value']:,.3g}"
        print(
            f"  goal: {g['goal']}: {value} -> {'n/a' if g['met'] is None else 'met' if g['met'] else 'NOT met'}"
        )
    if args.out is not None:
        payload = {
            "date": started.isoformat(timespec="seconds"),
            "command": command,
            "machine": info,
            "load_average": load,
            "settings": {
                "repeats": repeats,
                "min_time_s": min_time,
                "actions": f"uniform random, pre-generated outside the timed region (pool of {ACTION_POOL})",
                "resets": "included (PettingZoo: reset at episode end; core: reset(mask=done); make_vec: autoreset)",
                "peak_memory": "fresh process: tracemalloc peak and peak-RSS growth over construction, reset "
                "and the chunk-size trial's steps, at least 3 (3 before 2026-12-24 night)",
                "processes": "every row of the core, torch and cores sections in a fresh process, the agents "
                "section's rows in one, their repeats alternating (since 2026-12-22 afternoon); the "
                "PettingZoo and MPE2 rows alternate in this one",
                "mpe2_kwargs": MPE2_KWARGS,
                **extra,
            },
            "goals": met,
            "rows": [asdict(r) for r in rows],
        }
        write_json(args.out, payload)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
