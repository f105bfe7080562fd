"""One batch of worlds on every core: :class:`BatchedODG` shards, one per core.

:class:`ShardedODG` splits ``B`` worlds into ``workers`` contiguous shards, each a :class:`BatchedODG`
(numpy backend): the first in the calling process, the others in worker processes started with the
``spawn`` method. The actions go in, and the observations, rewards, flags, events and the state come
out, through one block of :mod:`multiprocessing.shared_memory` that every process maps; a pipe per
worker carries only the short commands and their replies. Every command runs in all shards at once,
the calling process's among them. The shards run the same kernels as a single :class:`BatchedODG`, and
every world keeps its own random stream, so the results are bitwise those of one ``BatchedODG`` of
``B`` worlds with the same seeds.

Example:
    >>> import numpy as np
    >>> from odg_env import ODGConfig
    >>> from odg_env.sim.sharded import ShardedODG
    >>> with ShardedODG(ODGConfig(), num_worlds=8, workers=2) as sim:  # doctest: +SKIP
    ...     obs = sim.reset(seed=0)
    ...     out = sim.step(np.zeros((8, 6, 2)))
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import signal
import traceback
import weakref
from collections.abc import Sequence
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odg_env.config import ODGConfig
from odg_env.sim.backend import make_backend
from odg_env.sim.batched import BatchedODG, WorldsRoster, _require_running, _seeds, check_frozen_still
from odg_env.sim.observations import global_state, observe
from odg_env.sim.state import OUTCOMES, RUNNING, Events, Params, State, StepResult

#: Exceptions of a shard that are raised with their own type (anything else: RuntimeError).
_PASSED_ON: dict[str, type[Exception]] = {"ValueError": ValueError, "TypeError": TypeError}
#: Seconds :meth:`ShardedODG.close` waits for a worker to exit before terminating it.
_JOIN_TIMEOUT = 5.0


def _layout(config: ODGConfig, b: int) -> tuple[list[tuple[str, tuple[int, ...], str, int]], int]:
    """The arrays of the shared block: ``(name, shape, dtype, byte offset)`` each, and the block's size."""
    n = config.n_agents
    spec: list[tuple[str, tuple[int, ...], str]] = [
        ("actions", (b, n, 2), "float64"),
        ("active", (b,), "bool"),
        ("obs", (b, n, config.obs_dim), "float32"),
        ("rewards", (b, n), "float64"),
        ("terminated", (b, n), "bool"),
        ("truncated", (b, n), "bool"),
        ("acted", (b, n), "bool"),
        ("contacts", (b, n, n), "bool"),
        ("crashed", (b, n), "bool"),
        ("hit_target", (b, n), "bool"),
        ("intercepted", (b, n), "bool"),
        ("defender_hit", (b, n), "bool"),
        ("pos", (b, n, 2), "float64"),
        ("vel", (b, n, 2), "float64"),
        ("alive", (b, n), "bool"),
        ("target", (b, 2), "float64"),
        ("steps", (b,), "int64"),
        ("outcome", (b,), "int8"),
    ]
    out, offset = [], 0
    for name, shape, dtype in spec:
        out.append((name, shape, dtype, offset))
        size = int(np.prod(shape)) * np.dtype(dtype).itemsize
        offset += -(-size // 64) * 64  # 64-byte aligned
    return out, max(offset, 64)


#: The arrays the kernels produce world-last in memory (a step's state, rewards, flags and events): the
#: shared block holds them so too, ``(..., B)``, and the views put the world axis first again, so that a
#: worker's copy in and the parent's copy out run along contiguous rows of worlds instead of transposing.
_WORLD_LAST = frozenset(
    {"rewards", "terminated", "truncated", "acted", "pos", "vel", "alive"}
    | {"contacts", "crashed", "hit_target", "intercepted", "defender_hit"}
)


def _views(buf: Any, layout: list[tuple[str, tuple[int, ...], str, int]]) -> dict[str, NDArray[Any]]:
    views = {}
    for name, shape, dtype, offset in layout:
        if name in _WORLD_LAST:
            views[name] = np.ndarray(shape[::-1], dtype=dtype, buffer=buf, offset=offset).T
        else:
            views[name] = np.ndarray(shape, dtype=dtype, buffer=buf, offset=offset)
    return views


_STATE_KEYS = ("pos", "vel", "alive", "target", "steps", "outcome")
_STEPPED_KEYS = ("pos", "vel", "alive", "steps", "outcome")  # a step leaves the target as it is
_RESULT_KEYS = ("obs", "rewards", "terminated", "truncated", "acted")
_EVENT_KEYS = ("contacts", "crashed", "hit_target", "intercepted", "defender_hit")


class _Shard:
    """One shard's :class:`BatchedODG` (worlds ``lo:hi``) and the commands on it, with its rows of the
    shared block: in a worker process, or in the parent for the first shard."""

    def __init__(
        self, config: ODGConfig, lo: int, hi: int, views: dict[str, NDArray[Any]], lazy_contacts: bool
    ) -> None:
        self.views = {k: v[lo:hi] for k, v in views.items()}
        self.sim = BatchedODG(config, hi - lo)
        self.sim._obs_out = self.views["obs"]  # the step writes its observations into the block
        #: Publish the contacts only when asked (``"contacts"``), from the events of the last step.
        self.lazy_contacts = lazy_contacts
        self.events: Events | None = None

    def publish_state(self, keys: Sequence[str] = _STATE_KEYS, rows: Any = Ellipsis) -> None:
        s = self.sim.current_state
        for key in keys:
            self.views[key][rows] = getattr(s, key)[rows]

    def handle(self, cmd: str, arg: Any) -> Any:
        """Carry out one command, writing its results into the block; the reply (or raise)."""
        sim, views = self.sim, self.views
        if cmd == "step":
            out = sim.step(views["actions"], active=views["active"] if arg else None)
            for key in _RESULT_KEYS:
                if getattr(out, key) is not views[key]:  # (the observations are there already)
                    views[key][...] = getattr(out, key)
            self.events = out.events
            for key in _EVENT_KEYS[self.lazy_contacts :]:  # (contacts come first)
                views[key][...] = getattr(out.events, key)
            self.publish_state(_STEPPED_KEYS)
        elif cmd == "contacts":
            if self.events is not None:
                views["contacts"][...] = self.events.contacts
        elif cmd == "reset":
            mask, seeds = arg
            # Only the reset worlds change: the block holds the others' state and observations.
            rows = np.flatnonzero(mask)
            fresh = sim._restart(rows, seed=seeds)
            if fresh is not None:
                views["obs"][rows] = observe(sim.params, fresh)
                self.publish_state(rows=rows)
        elif cmd == "get_state":
            return sim.get_state()
        elif cmd == "set_state":
            sim.set_state(arg)
            self.publish_state()
            views["obs"][...] = sim.observe()  # (a masked reset next keeps the other rows)
        elif cmd == "observe":
            views["obs"][...] = sim.observe()
        else:
            raise RuntimeError(f"unknown command {cmd!r}")
        return None


def _error(err: Exception) -> tuple[str, str, str]:
    return type(err).__name__, str(err), traceback.format_exc()


def _worker(
    conn: Connection, config: ODGConfig, lo: int, hi: int, shm_name: str, total: int, lazy_contacts: bool
) -> None:
    """A worker's loop: the :class:`_Shard` of worlds ``lo:hi``, driven by commands from ``conn``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes us
    shm = SharedMemory(name=shm_name)
    shard: _Shard | None = None
    try:
        layout, _ = _layout(config, total)
        shard = _Shard(config, lo, hi, _views(shm.buf, layout), lazy_contacts)
        while True:
            cmd, arg = conn.recv()
            if cmd == "close":
                conn.send(("ok", None))
                return
            try:
                reply = shard.handle(cmd, arg)
            except Exception as err:  # reported to the parent, which raises it
                conn.send(("error", _error(err)))
            else:
                conn.send(("ok", reply))
    except (EOFError, KeyboardInterrupt, BrokenPipeError):  # the parent went away
        return
    finally:
        if shard is not None:
            shard.views.clear()
        with contextlib.suppress(BufferError):  # a view still alive: the mapping goes with the process
            shm.close()


def _shutdown(procs: list[Any], conns: list[Connection], shm: SharedMemory) -> None:
    """Stop the workers (politely, then by force) and free the shared block; safe to call twice."""
    for conn in conns:
        with contextlib.suppress(OSError, ValueError):
            conn.send(("close", None))
    for proc in procs:
        proc.join(_JOIN_TIMEOUT)
        if proc.is_alive():
            proc.terminate()
            proc.join(_JOIN_TIMEOUT)
    for conn in conns:
        conn.close()
    with contextlib.suppress(BufferError):  # results of copy=False still alive: the mapping stays with them
        shm.close()
    with contextlib.suppress(FileNotFoundError):
        shm.unlink()


class ShardedODG(WorldsRoster):
    """``num_worlds`` games advanced together in ``workers`` shards of worlds, one per core.

    The same API as :class:`BatchedODG` (numpy backend) for :meth:`reset`, :meth:`step`,
    :meth:`observe`, :meth:`state`, :meth:`get_state`, :meth:`set_state` and the state properties, with
    the same results bit for bit: world ``k`` is seeded with ``seed + k`` whatever shard it is in. Shard
    ``i`` holds the contiguous worlds ``bounds[i]:bounds[i + 1]``. This process steps shard 0 itself
    while worker processes step the others (``workers - 1`` processes: the calling process's core is
    one of the cores used, and it is not left waiting).

    The worker processes are started with the ``spawn`` method when the simulator is made (a second or
    two each) and stopped by :meth:`close`, at the end of a ``with`` block, when the simulator is
    garbage-collected or when the interpreter exits. An error in a shard (a bad state to restore, say)
    is raised as the same ``ValueError`` or ``TypeError``, naming the shard and its worlds; a worker that
    dies raises a ``RuntimeError`` and closes the simulator. An interrupted command
    (``KeyboardInterrupt``) closes it too.

    Args:
        config: The game.
        num_worlds: ``B``, at least ``workers``.
        workers: Shards (default 2), each on a core of its own; ``os.cpu_count()`` is the most that helps.
        copy: Return copies of the shared result arrays (default). With ``copy=False`` the arrays a
            :meth:`step` or :meth:`reset` returns are read-only views of the shared block, overwritten by
            the next call: cheaper, for loops that consume each step's results before the next (the
            step's ``events.contacts``, and the ``collisions`` counted from them, are then published by
            the shards only when first read, in one more round trip, so read them before
            :meth:`close`). Either way the arrays have world-major shapes, and the step's state,
            rewards, flags and events are laid out world-last in memory, like :class:`BatchedODG`'s.

    Raises:
        ValueError: a bad ``num_worlds`` or ``workers``, or a batch too large for the memory.
        TypeError: a config that is not an ``ODGConfig``, a count that is not an int.
    """

    def __init__(self, config: ODGConfig, num_worlds: int, *, workers: int = 2, copy: bool = True) -> None:
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        for name, value in (("num_worlds", num_worlds), ("workers", workers)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise TypeError(f"{name} must be an int, got {value!r}")
        if workers < 1:
            raise ValueError(f"workers must be a positive int, got {workers!r}")
        if num_worlds < workers:
            raise ValueError(f"num_worlds must be at least workers={workers}, got {num_worlds!r}")
        self.config = config
        self.num_worlds = b = int(num_worlds)
        self.workers = int(workers)
        self.copy = bool(copy)
        self.params = Params.build(config, make_backend("numpy"))
        self.bounds = [int(x) for x in np.linspace(0, b, self.workers + 1).round()]
        self._needs_reset = np.ones(b, dtype=bool)
        self._closed = True
        layout, size = _layout(config, b)
        self._shm = SharedMemory(create=True, size=size)
        self._views = _views(self._shm.buf, layout)
        self._views["target"][...] = np.asarray(config.target_position)
        self._views["alive"][...] = True
        ctx = mp.get_context("spawn")
        self._conns: list[Connection] = []  # of shards 1, 2, ...
        self._procs: list[Any] = []
        self._local: _Shard | None = None
        self._finalizer = weakref.finalize(self, _shutdown, self._procs, self._conns, self._shm)
        for i in range(1, self.workers):
            parent, child = ctx.Pipe()
            lo, hi = self.bounds[i], self.bounds[i + 1]
            proc = ctx.Process(
                target=_worker,
                args=(child, config, lo, hi, self._shm.name, b, not self.copy),
                name=f"odg-shard-{i}",
                daemon=True,
            )
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        self._local = _Shard(config, self.bounds[0], self.bounds[1], self._views, not self.copy)
        self._closed = False
        self._round([("observe", None)] * self.workers)  # every worker is up and its shard is built

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        """Stop the workers and free the shared memory (idempotent)."""
        self._closed = True
        if hasattr(self, "_views"):
            self._views = {}
        self._local = None  # (its views of the block go with it)
        self._finalizer()

    def __enter__(self) -> ShardedODG:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _round(self, commands: Sequence[tuple[str, Any]]) -> list[Any]:
        """Carry out one command in each shard (shard 0 here, while the workers do theirs) and collect
        every reply; raise the first error."""
        if self._closed or self._local is None:
            raise RuntimeError("this ShardedODG is closed")
        replies: list[Any] = []
        errors: list[tuple[int, str, str, str]] = []
        try:
            for i, (conn, command) in enumerate(zip(self._conns, commands[1:], strict=True), start=1):
                try:
                    conn.send(command)
                except OSError as err:
                    raise self._died(i) from err
            try:
                replies.append(self._local.handle(*commands[0]))
            except Exception as err:  # raised below, after the workers have answered
                errors.append((0, *_error(err)))
                replies.append(None)
            for i, conn in enumerate(self._conns, start=1):
                try:
                    status, payload = conn.recv()
                except (EOFError, OSError) as err:
                    raise self._died(i) from err
                if status == "error":
                    kind, message, trace = payload
                    errors.append((i, kind, message, trace))
                    replies.append(None)
                else:
                    replies.append(payload)
        except BaseException:
            self.close()
            raise
        if errors:
            i, kind, message, trace = errors[0]
            lo, hi = self.bounds[i], self.bounds[i + 1]
            where = f" (in shard {i}, worlds {lo}..{hi - 1})"
            if kind in _PASSED_ON:
                raise _PASSED_ON[kind](message + where)
            raise RuntimeError(f"{kind}: {message}{where}\n{trace}")
        return replies

    def _died(self, i: int) -> RuntimeError:
        proc = self._procs[i - 1]
        proc.join(0.5)
        return RuntimeError(
            f"the worker process of shard {i} of ShardedODG exited unexpectedly (exit code "
            f"{proc.exitcode}); simulator closed"
        )

    # ------------------------------------------------------------------ properties
    def _out(self, key: str) -> NDArray[Any]:
        v = self._views[key]
        if self.copy:
            return v.copy(order="K")  # (in the block's layout: no transposition)
        view = v.view()
        view.flags.writeable = False  # the block is the workers' to write
        return view

    @property
    def current_state(self) -> State:
        """The state of every world (copies of the shared arrays)."""
        v = self._views
        return State(**{key: v[key].copy(order="K") for key in _STATE_KEYS})

    @property
    def pos(self) -> NDArray[np.float64]:
        return self._views["pos"].copy(order="K")

    @property
    def vel(self) -> NDArray[np.float64]:
        return self._views["vel"].copy(order="K")

    @property
    def alive(self) -> NDArray[np.bool_]:
        return self._views["alive"].copy(order="K")

    @property
    def target(self) -> NDArray[np.float64]:
        return self._views["target"].copy()

    @property
    def steps(self) -> NDArray[np.int64]:
        return self._views["steps"].copy()

    @property
    def outcome(self) -> NDArray[np.int8]:
        return self._views["outcome"].copy()

    @property
    def done(self) -> NDArray[np.bool_]:
        """``(B,)`` worlds whose episode has ended (or that were never reset)."""
        return self._needs_reset.copy()

    def outcome_names(self) -> list[str]:
        return [OUTCOMES[c] for c in self._views["outcome"].tolist()]

    # ------------------------------------------------------------------ reset / step
    def _mask(self, mask: ArrayLike | None, what: str) -> NDArray[np.bool_]:
        if mask is None:
            return np.ones(self.num_worlds, dtype=bool)
        m = np.asarray(mask)
        if m.shape != (self.num_worlds,) or m.dtype != bool:
            raise ValueError(
                f"{what} must be a bool array of shape ({self.num_worlds},), got {m.dtype} {m.shape}"
            )
        return m

    def reset(self, seed: int | Sequence[int | None] | None = None, mask: ArrayLike | None = None) -> Any:
        """Start new episodes in the worlds selected by ``mask`` (all by default); as :meth:`BatchedODG.reset`.

        Returns:
            ``(B, N, obs_dim)`` float32 observations of all worlds.
        """
        m = self._mask(mask, "mask")
        selected = np.flatnonzero(m)
        seeds = None if seed is None else _seeds(seed, len(selected))
        commands = []
        for i in range(self.workers):
            lo, hi = self.bounds[i], self.bounds[i + 1]
            part = (selected >= lo) & (selected < hi)
            shard_seeds = None if seeds is None else [s for s, p in zip(seeds, part, strict=True) if p]
            commands.append(("reset", (m[lo:hi].copy(), shard_seeds)))
        self._round(commands)
        self._needs_reset[m] = False
        return self._out("obs")

    def step(self, actions: ArrayLike, active: ArrayLike | None = None) -> StepResult:
        """Advance every world (or those ``active``) by one step; as :meth:`BatchedODG.step`.

        Raises:
            RuntimeError: a world to advance has ended and was not reset, or the simulator is closed.
            ValueError: actions of the wrong shape or not finite (naming the agent and world), or an
                ``active`` that is not ``(B,)`` bool.
            TypeError: actions that are not real numbers.
        """
        if self._closed:
            raise RuntimeError("this ShardedODG is closed")
        m = None if active is None else self._mask(active, "active")
        _require_running(self._needs_reset if m is None else self._needs_reset & m)
        a = np.asarray(actions)
        shape = (self.num_worlds, self.n_agents, 2)
        if a.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got {a.shape}")
        if a.dtype.kind not in "fiu":
            raise TypeError(f"actions must be numeric (real numbers), got dtype {a.dtype}")
        buf = self._views["actions"]
        buf[...] = a
        if m is not None:
            self._views["active"][...] = m
            buf[~m] = 0.0  # inactive worlds' actions need not be finite
        with np.errstate(over="ignore", invalid="ignore"):  # a finite sum: every action is finite
            total = float(np.add.reduce(buf, axis=None))
        if not math.isfinite(total) and not np.isfinite(buf).all():
            world, agent = (int(v) for v in np.argwhere(~np.isfinite(buf).all(axis=2))[0])
            name = self.config.agent_names[agent]
            raise ValueError(f"action of {name} in world {world} is not finite: {a[world, agent].tolist()}")
        self._round([("step", m is not None)] * self.workers)
        v = self._views
        outcome = self._out("outcome")
        self._needs_reset |= v["outcome"] != RUNNING
        return StepResult(
            obs=self._out("obs"),
            rewards=self._out("rewards"),
            terminated=self._out("terminated"),
            truncated=self._out("truncated"),
            acted=self._out("acted"),
            events=Events(
                contacts=self._contacts if not self.copy else self._out("contacts"),
                **{key: self._out(key) for key in _EVENT_KEYS[1:]},
            ),
            outcome=outcome,
        )

    def _contacts(self) -> NDArray[np.bool_]:
        """The last step's contacts, which the shards publish only when asked (``copy=False``)."""
        self._round([("contacts", None)] * self.workers)
        return self._out("contacts")

    # ------------------------------------------------------------------ views
    def observe(self) -> NDArray[np.float32]:
        """``(B, N, obs_dim)`` float32 observations of the current state."""
        return observe(self.params, self.current_state)  # type: ignore[no-any-return]

    def state(self) -> NDArray[np.float32]:
        """``(B, state_dim)`` float32 global states."""
        return global_state(self.params, self.current_state)  # type: ignore[no-any-return]

    # ------------------------------------------------------------------ save / restore
    def get_state(self) -> dict[str, Any]:
        """A host copy of the whole simulator state; the same dict as :meth:`BatchedODG.get_state`."""
        parts = self._round([("get_state", None)] * self.workers)
        out: dict[str, Any] = {key: np.concatenate([p[key] for p in parts]) for key in _STATE_KEYS}
        out["done"] = self._needs_reset.copy()
        out["rngs"] = [rs for p in parts for rs in p["rngs"]]
        return out

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` (of this class or of a :class:`BatchedODG`) returned.

        Raises:
            ValueError: as :meth:`BatchedODG.set_state` (a worker's message names its worlds).
        """
        if not isinstance(state, dict):
            raise TypeError(f"simulator state must be a dict, got {type(state).__name__}")
        keys = (*_STATE_KEYS, "done")
        missing = sorted(set(keys) - set(state)) + ([] if "rngs" in state else ["rngs"])
        if missing:
            raise ValueError(f"simulator state lacks {missing}")
        b = self.num_worlds
        arrays = {key: np.asarray(state[key]) for key in keys}
        for key, a in arrays.items():
            if a.ndim == 0 or a.shape[0] != b:
                raise ValueError(f"simulator state {key!r} has shape {a.shape}, expected {b} worlds first")
        vel, alive = arrays["vel"], arrays["alive"]
        # Here, to name the world by its index in the batch, where the shards' own checks (shapes, dtypes,
        # finite values) will pass; any other bad input is left to them and their messages.
        n = self.n_agents
        if (
            vel.shape == (b, n, 2)
            and vel.dtype.kind in "fiu"
            and alive.shape == (b, n)
            and alive.dtype == bool
            and np.isfinite(vel).all()
        ):
            check_frozen_still(self.config, vel, alive)
        rngs = state["rngs"]
        if not isinstance(rngs, list | tuple) or len(rngs) != b:
            count = len(rngs) if isinstance(rngs, list | tuple) else type(rngs).__name__
            raise ValueError(f"simulator state has {count} generator states for {b} worlds")
        previous = self.get_state()
        try:
            self._round(self._set_state_commands(arrays, rngs))
        except (ValueError, TypeError):  # all or nothing: the shards that took it go back
            self._round(self._set_state_commands(previous, previous["rngs"]))
            raise
        self._needs_reset = arrays["done"].astype(bool)

    def _set_state_commands(self, arrays: dict[str, Any], rngs: Sequence[Any]) -> list[tuple[str, Any]]:
        commands: list[tuple[str, Any]] = []
        for i in range(self.workers):
            lo, hi = self.bounds[i], self.bounds[i + 1]
            part: dict[str, Any] = {key: np.asarray(arrays[key])[lo:hi] for key in (*_STATE_KEYS, "done")}
            part["rngs"] = list(rngs[lo:hi])
            commands.append(("set_state", part))
        return commands


__all__ = ["ShardedODG"]
