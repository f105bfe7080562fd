"""One job runner for the project's embarrassingly parallel work: league matches, training grids.

:func:`run_jobs` calls a top-level function on every argument of a list and yields ``(index, result)``
as the jobs finish, on one of three backends:

- ``"process"`` (the default): a local :class:`concurrent.futures.ProcessPoolExecutor` of ``workers``
  processes, spawn context, every worker limited to one numpy (BLAS/OpenMP) and one torch thread;
- ``"ray"``: Ray tasks, ``ray.init(address=ray_address)`` (``None``: a local instance; ``"auto"`` or
  ``"ray://host:10001"``: an existing cluster), one CPU and the same thread limits per task;
- ``"serial"``: in this process, in order (for debugging and tiny jobs).

A job's result depends only on its function and arguments, so every backend gives the same results bit
for bit; only the order in which they arrive differs, which is why every result comes with its index.
The callers (:func:`odg_env.eval.league.run_league`, :func:`fa_maddpg.common.grid.run_grid`) record each
result as it arrives, so an interrupted run loses only the jobs in flight.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

BACKENDS: tuple[str, ...] = ("process", "ray", "serial")

#: Environment variables that cap the threads of numpy's BLAS and OpenMP in a worker.
THREAD_VARS: tuple[str, ...] = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)


def one_thread() -> None:
    """Limit torch, where it is imported, to one thread (BLAS reads :data:`THREAD_VARS` at its start).

    The BLAS behind numpy sizes its thread pool when numpy is first imported, so the process backend sets
    :data:`THREAD_VARS` in the environment its workers start with (:func:`single_thread_env`).
    """
    import sys

    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


@contextlib.contextmanager
def single_thread_env() -> Iterator[None]:
    """Set :data:`THREAD_VARS` to 1 in ``os.environ`` for the block (for child processes started there)."""
    old = {v: os.environ.get(v) for v in THREAD_VARS}
    os.environ.update(dict.fromkeys(THREAD_VARS, "1"))
    try:
        yield
    finally:
        for v, val in old.items():
            if val is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = val


def _call(fn: Callable[..., Any], arg: Any) -> Any:
    one_thread()
    return fn(arg)


def check_backend(backend: str, workers: int) -> None:
    """Validate a backend name and a worker count.

    Raises:
        ValueError: for an unknown backend or ``workers < 1``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")


def run_jobs(
    fn: Callable[[Any], Any],
    args: Sequence[Any],
    *,
    backend: str = "process",
    workers: int = 2,
    ray_address: str | None = None,
) -> Iterator[tuple[int, Any]]:
    """Run ``fn(arg)`` for every ``arg`` of ``args``; yield ``(index, result)`` as each job finishes.

    Args:
        fn: A top-level (picklable) function of one argument.
        args: The jobs' arguments (picklable).
        backend: ``"process"``, ``"ray"`` or ``"serial"`` (see the module docs).
        workers: Processes of the process backend (at most this many Ray tasks are in flight).
        ray_address: ``ray.init(address=...)`` of the Ray backend; ``None`` starts a local instance.

    Raises:
        ValueError: for an unknown backend or a bad ``workers``.
        ImportError: (with the install line) for the Ray backend without Ray.
        Exception: a job's exception, re-raised when its result is collected (the jobs in flight are
            cancelled).
    """
    check_backend(backend, workers)
    if not args:
        return
    if backend == "serial":
        for i, a in enumerate(args):
            yield i, fn(a)
    elif backend == "process":
        yield from _run_process(fn, args, workers)
    else:
        yield from _run_ray(fn, args, workers, ray_address)


def _run_process(fn: Callable[[Any], Any], args: Sequence[Any], workers: int) -> Iterator[tuple[int, Any]]:
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(args)), mp_context=ctx)
    # The workers, started on demand by submit(), inherit the one-thread environment.
    with single_thread_env(), pool:
        pending: dict[Future[Any], int] = {}
        todo = iter(enumerate(args))
        # Keep a bounded number of jobs queued, so that an interrupt leaves few submitted jobs behind.
        for i, a in todo:
            pending[pool.submit(_call, fn, a)] = i
            if len(pending) >= 2 * workers:
                break
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = pending.pop(fut)
                    yield i, fut.result()
                    nxt = next(todo, None)
                    if nxt is not None:
                        pending[pool.submit(_call, fn, nxt[1])] = nxt[0]
        finally:
            for fut in pending:
                fut.cancel()


def _run_ray(
    fn: Callable[[Any], Any], args: Sequence[Any], workers: int, address: str | None
) -> Iterator[tuple[int, Any]]:
    try:
        import ray
    except ImportError as err:
        raise ImportError(f'the ray backend needs Ray (pip install "ray[default]"): {err}') from None
    if not ray.is_initialized():
        env = {"env_vars": dict.fromkeys(THREAD_VARS, "1")}
        ray.init(address=address, runtime_env=env, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_call)
    pending: dict[Any, int] = {}
    todo = iter(enumerate(args))
    for i, a in todo:
        pending[remote.remote(fn, a)] = i
        if len(pending) >= 2 * workers:
            break
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                yield i, ray.get(ref)
                nxt = next(todo, None)
                if nxt is not None:
                    pending[remote.remote(fn, nxt[1])] = nxt[0]
    finally:
        for ref in pending:
            ray.cancel(ref)
