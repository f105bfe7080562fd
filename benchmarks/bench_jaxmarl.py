"""JaxMARL comparator: env-steps/s of ``MPE_simple_tag_v3`` under ``jit(vmap(step))`` on this machine.

Runs in its own environment (JaxMARL pins jax and friends; it does not share the project's venv)::

    python -m venv /tmp/venv-jax && /tmp/venv-jax/bin/pip install jaxmarl==0.2.0 "jax[cpu]"
    /tmp/venv-jax/bin/python benchmarks/bench_jaxmarl.py --sizes 4096

``bench_env.py --jaxmarl-python /tmp/venv-jax/bin/python`` runs this script and puts its rows in its
own table. The method is the one of ``bench_env.py``:

* the game: ``make("MPE_simple_tag_v3", num_good_agents=3, num_adversaries=3, num_obs=0,
  action_type="Continuous")`` (6 agents, 0 obstacles, ``max_steps`` 25, the MPE2 ``max_cycles``);
* an env-step is one step of one world; a batched step of ``B`` worlds counts ``B``;
* uniform random actions in each agent's ``Box``, pre-generated outside the timed region (a pool of
  ``min(64, 64 MiB)`` batches, cycled) and passed to the jitted step;
* resets are included: JaxMARL's ``step`` auto-resets finished worlds (it computes a fresh reset state
  every step and selects it where the episode ended); each world's key is split inside the jitted step;
* ``--cpus 1`` pins the process (and XLA's threads) to one core, for a comparison with a
  single-threaded simulator on equal terms; by default XLA uses every core;
* compilation is excluded (timed separately and reported as ``compile_s``); a warm-up calibrates the
  loop; then ``--repeats`` repeats of at least ``--min-time`` seconds; the median is reported and every
  repeat is kept. Each repeat ends with ``block_until_ready``.

This file imports nothing from odg_env, so it runs without it.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

ACTION_POOL = 64


def measure(run: Callable[[int], int], repeats: int, min_time: float) -> list[float]:
    """Env-steps per second of ``repeats`` timed repeats of ``run`` after a warm-up (as bench_env.py)."""
    k = 1
    while True:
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


def bench(num_worlds: int, repeats: int, min_time: float) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp
    from jaxmarl import make

    env = make("MPE_simple_tag_v3", num_good_agents=3, num_adversaries=3, num_obs=0, action_type="Continuous")
    agents = list(env.agents)
    low = jnp.stack(
        [jnp.broadcast_to(jnp.asarray(env.action_space(a).low), env.action_space(a).shape) for a in agents]
    )
    high = jnp.stack(
        [jnp.broadcast_to(jnp.asarray(env.action_space(a).high), env.action_space(a).shape) for a in agents]
    )
    act_dim = low.shape[-1]
    pool_size = max(2, min(ACTION_POOL, (64 << 20) // (num_worlds * len(agents) * act_dim * 4)))
    pool = jax.random.uniform(
        jax.random.PRNGKey(1), (pool_size, num_worlds, len(agents), act_dim), minval=low, maxval=high
    )
    keys = jax.random.split(jax.random.PRNGKey(0), num_worlds)
    _, state = jax.jit(jax.vmap(env.reset))(keys)

    def one(key: Any, state: Any, acts: Any) -> tuple[Any, Any]:
        key, k_step = jax.random.split(key)
        actions = {a: acts[i] for i, a in enumerate(agents)}
        _, new_state, _, _, _ = env.step(k_step, state, actions)  # auto-resets finished worlds
        return key, new_state

    step = jax.jit(jax.vmap(one))
    t0 = time.perf_counter()
    compiled = step.lower(keys, state, pool[0]).compile()
    compile_s = time.perf_counter() - t0
    holder = {"keys": keys, "state": state, "t": 0}

    def run(k: int) -> int:
        keys, state, t = holder["keys"], holder["state"], holder["t"]
        for _ in range(k):
            keys, state = compiled(keys, state, pool[t % pool_size])
            t += 1
        jax.block_until_ready(state)
        holder.update(keys=keys, state=state, t=t)
        return k * num_worlds

    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    rates = measure(run, repeats, min_time)
    cpu_per_wall = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    return {
        "group": "JaxMARL",
        "contender": "JaxMARL MPE_simple_tag_v3 jit(vmap(step)), auto-reset",
        "num_envs": num_worlds,
        "n_agents": len(agents),
        "env_steps_per_s": statistics.median(rates),
        "repeats": rates,
        "compile_s": compile_s,
        "cpu_per_wall": cpu_per_wall,
        "note": f"max_steps {env.max_steps}; obs {env.observation_space(agents[0]).shape} (MPE2: (20,))",
    }


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for dist in ("jaxmarl", "jax", "jaxlib", "numpy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4096], help="world batch sizes B")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--min-time", type=float, default=1.0)
    parser.add_argument("--json", action="store_true", help="print one JSON object (rows, versions) only")
    parser.add_argument(
        "--cpus",
        type=int,
        default=None,
        help="run on this many cores only (CPU affinity, set before jax loads)",
    )
    args = parser.parse_args(argv)
    if args.cpus is not None:
        cores = sorted(os.sched_getaffinity(0))
        if not 1 <= args.cpus <= len(cores):
            parser.error(f"--cpus must be between 1 and {len(cores)}, got {args.cpus}")
        os.sched_setaffinity(0, cores[: args.cpus])
    rows = []
    for b in args.sizes:
        row = bench(b, args.repeats, args.min_time)
        if args.cpus is not None:
            row["contender"] += f", {args.cpus} core{'s' * (args.cpus != 1)}"
            row["cpus"] = args.cpus
        rows.append(row)
        if not args.json:
            print(
                f"B={b:<6d} {row['env_steps_per_s']:12,.0f} env-steps/s  compile {row['compile_s']:.1f} s  "
                f"cpu/wall {row['cpu_per_wall']:.2f}",
                flush=True,
            )
    info = {
        "versions": versions(),
        "xla_flags": os.environ.get("XLA_FLAGS"),
        "cpus": len(os.sched_getaffinity(0)),
        "python": sys.version.split()[0],
    }
    if args.json:
        print(json.dumps({"rows": rows, **info}))
    else:
        print(json.dumps(info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
