"""Speed benchmark: odg_env against MPE2 (and VMAS / JaxMARL when installed), one run, same machine.

Every contender plays the 3v3 game (MPE2: ``simple_tag_v3`` with ``num_good=3, num_adversaries=3,
num_obstacles=0, continuous_actions=True, max_cycles=25``) with uniformly random actions:

* an *env-step* is one step of one world; a batched step of ``B`` worlds counts ``B``;
* the random actions are pre-generated outside the timed region (a pool of 64 per contender, cycled),
  the same for every contender; building the per-agent action dict of the PettingZoo APIs *is* timed,
  identically for odg_env and MPE2;
* resets are included: the PettingZoo envs are reset when the episode ends, the batched core resets its
  finished worlds by mask (``sim.reset(mask=sim.done)``) inside the timed loop, ``make_vec`` autoresets;
* each measurement runs a warm-up (excluded), then ``--repeats`` timed repeats of at least
  ``--min-time`` seconds each; the table shows the median (and the JSON every repeat);
* peak memory is measured separately (not timed) with :mod:`tracemalloc`, which traces the Python heap
  and numpy's array buffers: the peak over building the simulator, one ``reset`` and 3 steps (with
  resets) at ``B = 4096``; the step's temporaries are the same every step.

Usage::

    python benchmarks/bench_env.py --out benchmarks/results/2026-12-13.json
    python benchmarks/bench_env.py --quick          # a smoke run: fewer, shorter repeats
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.metadata
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import odg_env
from odg_env import BatchedODG, ODGConfig

BATCH_SIZES = (1, 32, 1024, 4096)
AGENT_SIZES = ((3, 3), (10, 10), (50, 50))
MEMORY_BATCH = 4096
ACTION_POOL = 64
MPE2_KWARGS: dict[str, Any] = {
    "num_good": 3,
    "num_adversaries": 3,
    "num_obstacles": 0,
    "continuous_actions": True,
    "max_cycles": 25,
}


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


# ---------------------------------------------------------------------------------------- timing
def measure(run: Callable[[int], int], repeats: int, min_time: float) -> list[float]:
    """Env-steps per second of ``repeats`` timed repeats of ``run`` after a warm-up.

    ``run(k)`` performs ``k`` loop iterations and returns the number of env-steps they made. The
    warm-up (excluded) also calibrates ``k`` so that each repeat lasts about ``min_time`` seconds.
    """
    k = 1
    while True:  # warm-up and calibration
        t0 = time.perf_counter()
        run(k)
        elapsed = time.perf_counter() - t0
        if elapsed >= min(0.2, min_time / 2) or k >= 1 << 20:
            break
        k *= 2
    k = max(1, round(k * min_time / max(elapsed, 1e-9)))
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        steps = run(k)
        rates.append(steps / (time.perf_counter() - t0))
    return rates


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


def core_loop(config: ODGConfig, num_worlds: int, seed: int) -> Callable[[int], int]:
    """The batched core: ``step`` then ``reset(mask=done)`` of the finished worlds."""
    sim = BatchedODG(config, num_worlds=num_worlds)
    rng = np.random.default_rng(seed)
    pool_size = min(ACTION_POOL, max(2, (64 << 20) // (num_worlds * config.n_agents * 16)))
    pool = rng.uniform(-1.0, 1.0, (pool_size, num_worlds, config.n_agents, 2))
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


def peak_memory_mib(config: ODGConfig, num_worlds: int, seed: int) -> float:
    """Peak traced memory (MiB) of building a simulator, one reset and 3 steps with resets."""
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (num_worlds, config.n_agents, 2))
    tracemalloc.start()
    try:
        sim = BatchedODG(config, num_worlds=num_worlds)
        sim.reset(seed=seed)
        for _ in range(3):
            sim.step(actions)
            done = sim.done
            if done.any():
                sim.reset(mask=done)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return peak / 2**20


# ---------------------------------------------------------------------------------------- contenders
def bench_pettingzoo(repeats: int, min_time: float) -> list[Row]:
    rows = []
    odg = odg_env.parallel_env()
    rates = measure(parallel_env_loop(odg, seed=0), repeats, min_time)
    rows.append(Row("ParallelEnv", "odg_env parallel_env (3v3)", 1, 6, statistics.median(rates), rates))
    try:
        from mpe2 import simple_tag_v3
    except ImportError as err:
        rows.append(Row("ParallelEnv", "MPE2 simple_tag_v3", 1, 6, note=f"skipped: {err}"))
        return rows
    mpe = simple_tag_v3.parallel_env(**MPE2_KWARGS)
    rates = measure(parallel_env_loop(mpe, seed=0), repeats, min_time)
    rows.append(Row("ParallelEnv", "MPE2 simple_tag_v3", 1, 6, statistics.median(rates), rates))
    return rows


def bench_core(repeats: int, min_time: float, sizes: tuple[int, ...]) -> list[Row]:
    rows = []
    for b in sizes:
        rates = measure(core_loop(ODGConfig(), b, seed=0), repeats, min_time)
        rows.append(Row("batched core", "odg_env BatchedODG (3v3)", b, 6, statistics.median(rates), rates))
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
        rates = measure(vector_env_loop(envs, b, seed=0), repeats, min_time)
        envs.close()
        rows.append(
            Row(
                "make_vec",
                f"{env_id} vector_entry_point, random opponent",
                b,
                6,
                statistics.median(rates),
                rates,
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

        rates = measure(run, repeats, min_time)
        rows.append(Row("VMAS", "vmas simple_tag (torch, cpu)", b, 6, statistics.median(rates), rates))
    return rows


def bench_jaxmarl(repeats: int, min_time: float, sizes: tuple[int, ...]) -> list[Row]:
    try:
        import jax
        from jaxmarl import make
    except ImportError as err:
        return [Row("JaxMARL", "MPE_simple_tag_v3", 0, 6, note=f"skipped: JaxMARL is not installed ({err})")]
    # SimpleMPE's default max_steps is 25, the MPE2 max_cycles.
    env = make("MPE_simple_tag_v3", num_good_agents=3, num_adversaries=3, num_obs=0, action_type="Continuous")
    rows = []
    for b in sizes:
        keys = jax.random.split(jax.random.PRNGKey(0), b)
        _, state = jax.vmap(env.reset)(keys)

        def one(key: Any, state: Any) -> Any:
            k_act, k_step = jax.random.split(key)
            acts = {
                a: env.action_space(a).sample(kk)
                for a, kk in zip(env.agents, jax.random.split(k_act, env.num_agents), strict=True)
            }
            _, new_state, _, _, _ = env.step(k_step, state, acts)  # auto-resets finished episodes
            return new_state

        step = jax.jit(jax.vmap(one))
        holder = {"state": state, "keys": keys}

        def run(k: int, step: Any = step, holder: Any = holder, b: int = b) -> int:
            for _ in range(k):
                holder["keys"] = jax.vmap(lambda kk: jax.random.split(kk)[0])(holder["keys"])
                holder["state"] = step(holder["keys"], holder["state"])
            jax.block_until_ready(holder["state"])
            return k * b

        rates = measure(run, repeats, min_time)
        rows.append(
            Row(
                "JaxMARL",
                "MPE_simple_tag_v3 jit(vmap), random actions in-graph",
                b,
                6,
                statistics.median(rates),
                rates,
            )
        )
    return rows


def bench_agents(repeats: int, min_time: float) -> list[Row]:
    rows = []
    for nd, na in AGENT_SIZES:
        config = ODGConfig(n_defenders=nd, n_attackers=na)
        rates = measure(core_loop(config, MEMORY_BATCH, seed=0), repeats, min_time)
        peak = peak_memory_mib(config, MEMORY_BATCH, seed=0)
        rows.append(
            Row(
                "agents",
                f"odg_env BatchedODG ({nd}v{na})",
                MEMORY_BATCH,
                nd + na,
                statistics.median(rates),
                rates,
                peak_mib=peak,
            )
        )
    return rows


# ---------------------------------------------------------------------------------------- output
def machine() -> dict[str, Any]:
    def version(dist: str) -> str | None:
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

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
        "odg_env": version("odg-env"),
        "mpe2": version("mpe2"),
        "pettingzoo": version("pettingzoo"),
        "gymnasium": version("gymnasium"),
    }


def table(rows: list[Row]) -> str:
    lines = [
        "| group | contender | B | agents | env-steps/s | x MPE2 single env | peak MiB |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r.env_steps_per_s is None:
            lines.append(f"| {r.group} | {r.contender} | | | {r.note} | | |")
            continue
        ratio = "" if r.ratio_to_mpe2 is None else f"{r.ratio_to_mpe2:,.1f}"
        peak = "" if r.peak_mib is None else f"{r.peak_mib:,.0f}"
        lines.append(
            f"| {r.group} | {r.contender} | {r.num_envs} | {r.n_agents} | {r.env_steps_per_s:,.0f} "
            f"| {ratio} | {peak} |"
        )
    return "\n".join(lines)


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
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (3 if args.quick else 7)
    min_time = args.min_time if args.min_time is not None else (0.2 if args.quick else 1.0)
    if repeats < 1 or min_time <= 0:
        parser.error(f"--repeats must be >= 1 and --min-time > 0, got {repeats} and {min_time}")
    sizes = (1, 32) if args.quick else BATCH_SIZES

    started = dt.datetime.now(dt.UTC)
    rows: list[Row] = []
    sections: list[Callable[[], list[Row]]] = [
        lambda: bench_pettingzoo(repeats, min_time),
        lambda: bench_core(repeats, min_time, sizes),
        lambda: bench_make_vec(repeats, min_time, sizes),
        lambda: bench_vmas(repeats, min_time, sizes),
        lambda: bench_jaxmarl(repeats, min_time, sizes),
    ]
    if not args.quick:
        sections.append(lambda: bench_agents(repeats, min_time))
    for section in sections:
        new = section()
        for r in new:
            print(f"  {r.group:12s} {r.contender:55s} B={r.num_envs:<5d} "
                  + (f"{r.env_steps_per_s:12,.0f} env-steps/s" if r.env_steps_per_s else r.note),
                  flush=True)  # fmt: skip
        rows += new

    mpe = next((r for r in rows if r.contender == "MPE2 simple_tag_v3" and r.env_steps_per_s), None)
    if mpe is not None and mpe.env_steps_per_s:
        for r in rows:
            if r.env_steps_per_s is not None:
                r.ratio_to_mpe2 = r.env_steps_per_s / mpe.env_steps_per_s

    command = "python " + " ".join(
        [Path(sys.argv[0]).as_posix(), *(argv if argv is not None else sys.argv[1:])]
    )
    info = machine()
    print()
    print(f"{started:%Y-%m-%d %H:%M} UTC, {info['cpu']} x{info['cpu_count']}, numpy {info['numpy']}")
    print(f"command: {command}")
    print(f"medians of {repeats} repeats of >= {min_time:g} s, warm-up excluded, resets included")
    print(table(rows))
    if args.out is not None:
        payload = {
            "date": started.isoformat(timespec="seconds"),
            "command": command,
            "machine": info,
            "settings": {
                "repeats": repeats,
                "min_time_s": min_time,
                "actions": f"uniform random, pre-generated outside the timed region (pool of {ACTION_POOL})",
                "resets": "included (PettingZoo: reset at episode end; core: reset(mask=done); make_vec: autoreset)",
                "peak_memory": f"tracemalloc peak over construction, reset and 3 steps at B={MEMORY_BATCH}",
                "mpe2_kwargs": MPE2_KWARGS,
            },
            "rows": [asdict(r) for r in rows],
        }
        write_json(args.out, payload)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
