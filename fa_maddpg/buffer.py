"""Replay storage: a preallocated ring buffer (numpy, or torch on a device) and the three storage rules.

One row of :class:`ReplayBuffer` is one joint transition of all ``N`` agents of one world::

    obs (N, obs_dim)  act (N, 2)  rew (N,)  next_obs (N, obs_dim)  done (N,)  alive (N,)  next_alive (N,)

``done[i]`` stops agent ``i``'s critic target from bootstrapping; ``alive[i]`` (agent alive at the start
of the transition) and ``next_alive[i]`` (alive after it) are the masks of the ``"masked"`` variant.

What gets stored is decided when a step is inserted, by :func:`storage_rule`:

``"maddpg"`` (trains in ``crash_mode="continue"``): every transition; ``done`` = terminated (an attacker
hit the target); a timeout is a truncation and bootstraps.

``"fa_maddpg"`` (Algorithm 1, ``"freeze"``): a world is *open* from its reset until the first step in
which some agent crashes. Transitions of an open world are stored; after the first crash nothing more of
that episode is stored (the episode still runs and its rewards still count toward the logged episode
reward). So every stored ``obs`` has every agent alive, and no minibatch ever contains a crashed agent's
sentinel in ``obs``. The transition *in which* the crash happens (its ``next_obs`` holds the sentinel of the
crashed agents) is, by default, kept with ``done = True`` for **every** agent: the crashed agents get no
more reward (true), and since the stored part of the episode ends there, the survivors do not bootstrap
either (a bias: their value after the crash is taken as 0, which is what the stored data can support
without ever feeding sentinel data to a critic). Keeping it is what lets the learner see the collision
rewards at all (``-5`` for an intercepted attacker, ``-1`` for the defender): they are only paid in the
crash transition. ``strict_crash_transition=True`` drops it (the strict reading of "only the data before
the crash").

``"masked"`` (beyond the paper, ``"freeze"``): every transition; a crashed agent's observation is replaced
by :data:`DEAD_OBS` (every entry the sentinel value) and its action by 0 (``obs`` where ``alive`` is false,
``next_obs`` where ``next_alive`` is false); ``done`` = terminated or already frozen. Survivors bootstrap
normally after a crash; the losses of frozen agents are masked out in :mod:`fa_maddpg.maddpg`.

:class:`ReplayBuffer` holds the rows in host numpy arrays; :class:`DeviceReplayBuffer` holds the same rows
as tensors on a torch device and is written from the step's tensors and sampled into tensors without the
host (its write position lives on the device; ``len()`` reads it, a host sync). :func:`storage_rule` and
:func:`insert_step` take numpy arrays or torch tensors alike (through ``array-api-compat``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from array_api_compat import array_namespace
from array_api_compat import device as array_device
from numpy.typing import NDArray

from odg_env._extras import raise_missing_extra
from odg_env.sim.backend import Array

try:  # the train extra
    import torch
    from torch import Tensor
except ModuleNotFoundError as err:
    raise_missing_extra(err, "train", "fa_maddpg")

#: Fill value of a frozen agent's whole observation in the ``"masked"`` variant (the env's sentinel).
DEAD_OBS = -1.0


class StepRows(NamedTuple):
    """What :func:`storage_rule` decides for one vector step of ``B`` worlds."""

    keep: Array  # (B,) worlds whose transition is stored
    done: Array  # (B, N) per-agent done flags of the stored rows
    open_next: Array  # (B,) FA: world still open after this step


def storage_rule(
    algorithm: str,
    open_: Array,
    acted: Array,
    crashed: Array,
    terminated: Array,
    strict: bool = False,
) -> StepRows:
    """Which transitions of one vector step are stored, with which done flags (see the module docstring).

    Args:
        algorithm: ``"fa_maddpg"``, ``"maddpg"`` or ``"masked"``.
        open_: ``(B,)`` FA only: no agent of that world has crashed yet this episode (before this step).
        acted: ``(B, N)`` agents alive at the start of the step.
        crashed: ``(B, N)`` agents that crashed in this step.
        terminated: ``(B, N)`` agents terminated by this step (crash or win).
        strict: FA only: drop the crash transition instead of keeping it with every agent done.

    Returns:
        :class:`StepRows`; ``open_next`` must be reset to ``True`` for worlds that start a new episode.
    """
    b = acted.shape[0]
    xp = array_namespace(acted)  # numpy, or torch on the arrays' device
    if algorithm == "fa_maddpg":
        crash = xp.any(crashed, axis=1)
        keep = open_ & ~(crash & strict)
        done = terminated | crash[:, None]
        return StepRows(keep=keep, done=done, open_next=open_ & ~crash)
    every = xp.ones((b,), dtype=xp.bool, device=array_device(acted))
    if algorithm == "maddpg":
        return StepRows(keep=every, done=xp.asarray(terminated, copy=True), open_next=open_)
    if algorithm == "masked":
        return StepRows(keep=every, done=terminated | ~acted, open_next=open_)
    raise ValueError(f"algorithm must be 'fa_maddpg', 'maddpg' or 'masked', got {algorithm!r}")


class Batch(NamedTuple):
    """A sampled minibatch (numpy); shapes with ``L`` rows."""

    obs: NDArray[np.float32]  # (L, N, obs_dim)
    act: NDArray[np.float32]  # (L, N, 2)
    rew: NDArray[np.float32]  # (L, N)
    next_obs: NDArray[np.float32]  # (L, N, obs_dim)
    done: NDArray[np.float32]  # (L, N) 1.0 = do not bootstrap
    alive: NDArray[np.float32]  # (L, N)
    next_alive: NDArray[np.float32]  # (L, N)


def insert_step(
    buffer: ReplayBuffer | DeviceReplayBuffer,
    algorithm: str,
    open_: Array,
    obs: Array,
    actions: Array,
    rewards: Array,
    next_obs: Array,
    acted: Array,
    crashed: Array,
    terminated: Array,
    strict: bool = False,
) -> StepRows:
    """Store one vector step of ``B`` worlds by the algorithm's rule; returns the rule's decision.

    ``result.open_next`` are the worlds still open (FA), ``result.keep`` the worlds whose row was stored.

    Args:
        buffer: Destination.
        algorithm: ``"fa_maddpg"``, ``"maddpg"`` or ``"masked"``.
        open_: ``(B,)`` worlds without a crash so far this episode.
        obs, actions, rewards, next_obs: the step's ``(B, N, ...)`` data (``next_obs`` before any reset).
        acted, crashed, terminated: ``(B, N)`` from :class:`odg_env.StepResult`.
        strict: FA only, drop the crash transition.

    Numpy arrays for a :class:`ReplayBuffer`; tensors on its device for a :class:`DeviceReplayBuffer`.
    """
    rows = storage_rule(algorithm, open_, acted, crashed, terminated, strict)
    keep = rows.keep
    alive_next = acted & ~crashed
    if isinstance(buffer, DeviceReplayBuffer):  # every row goes to the device buffer, masked by keep
        o, o2, a = obs, next_obs, actions
        if algorithm == "masked":
            o = torch.where(acted[..., None], o, DEAD_OBS)
            o2 = torch.where(alive_next[..., None], o2, DEAD_OBS)
            a = a * acted[..., None]
        mask = keep if algorithm == "fa_maddpg" else None  # the others store every row
        buffer.add(o, a, rewards, o2, rows.done, acted, alive_next, keep=mask)
        return rows
    if keep.all():
        o, o2, a, r, d, al, nx = obs, next_obs, actions, rewards, rows.done, acted, alive_next
    else:
        o, o2, a, r = obs[keep], next_obs[keep], actions[keep], rewards[keep]
        d, al, nx = rows.done[keep], acted[keep], alive_next[keep]
    if algorithm == "masked":
        o = np.where(al[..., None], o, np.float32(DEAD_OBS))
        o2 = np.where(nx[..., None], o2, np.float32(DEAD_OBS))
        a = a * al[..., None]
    buffer.add(o, a, r, o2, d, al, nx)
    return rows


class ReplayBuffer:
    """Preallocated ring buffer of joint transitions.

    Args:
        capacity: Rows; the oldest are overwritten once full.
        n_agents: ``N``.
        obs_dim: Observation length.
    """

    FIELDS = ("obs", "act", "rew", "next_obs", "done", "alive", "next_alive")

    def __init__(self, capacity: int, n_agents: int, obs_dim: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity, self.n_agents, self.obs_dim = int(capacity), int(n_agents), int(obs_dim)
        c, n = self.capacity, self.n_agents
        self.obs = np.zeros((c, n, obs_dim), dtype=np.float32)
        self.act = np.zeros((c, n, 2), dtype=np.float32)
        self.rew = np.zeros((c, n), dtype=np.float32)
        self.next_obs = np.zeros((c, n, obs_dim), dtype=np.float32)
        self.done = np.zeros((c, n), dtype=np.float32)
        self.alive = np.zeros((c, n), dtype=np.float32)
        self.next_alive = np.zeros((c, n), dtype=np.float32)
        self.pos = 0  # next row to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: NDArray[np.float32],
        act: NDArray[np.float32],
        rew: NDArray[np.float64],
        next_obs: NDArray[np.float32],
        done: NDArray[np.bool_],
        alive: NDArray[np.bool_],
        next_alive: NDArray[np.bool_],
    ) -> None:
        """Append ``k`` rows (leading axis ``k``; ``k = 0`` is allowed)."""
        k = obs.shape[0]
        if k == 0:
            return
        if k > self.capacity:
            raise ValueError(f"cannot add {k} rows to a buffer of capacity {self.capacity}")
        idx = (self.pos + np.arange(k)) % self.capacity
        self.obs[idx] = obs
        self.act[idx] = act
        self.rew[idx] = rew
        self.next_obs[idx] = next_obs
        self.done[idx] = done
        self.alive[idx] = alive
        self.next_alive[idx] = next_alive
        self.pos = int((self.pos + k) % self.capacity)
        self.size = min(self.size + k, self.capacity)

    def sample_index(self, rng: np.random.Generator, batch_size: int) -> NDArray[np.int64]:
        """``batch_size`` row indices drawn uniformly with replacement (the original MADDPG sampler)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        return rng.integers(0, self.size, size=batch_size)

    def get(self, idx: NDArray[np.int64]) -> Batch:
        return Batch(
            obs=self.obs[idx],
            act=self.act[idx],
            rew=self.rew[idx],
            next_obs=self.next_obs[idx],
            done=self.done[idx],
            alive=self.alive[idx],
            next_alive=self.next_alive[idx],
        )

    def sample(self, rng: np.random.Generator, batch_size: int) -> Batch:
        return self.get(self.sample_index(rng, batch_size))

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, NDArray[np.float32] | int]:
        """The filled rows and the write position (for resumable checkpoints)."""
        out: dict[str, NDArray[np.float32] | int] = {f: getattr(self, f)[: self.size] for f in self.FIELDS}
        out["pos"] = self.pos
        out["size"] = self.size
        return out

    def load_state_dict(self, state: dict[str, NDArray[np.float32] | int]) -> None:
        size = int(state["size"])  # type: ignore[arg-type]
        if size > self.capacity:
            raise ValueError(f"saved buffer holds {size} rows, capacity is {self.capacity}")
        for f in self.FIELDS:
            arr = np.asarray(state[f])
            if arr.shape[1:] != getattr(self, f).shape[1:]:
                raise ValueError(
                    f"saved buffer field {f} has shape {arr.shape}, expected rows of {getattr(self, f).shape[1:]}"
                )
            getattr(self, f)[:size] = arr
        self.size = size
        self.pos = int(state["pos"])  # type: ignore[arg-type]


class DeviceReplayBuffer:
    """:class:`ReplayBuffer` as float32 tensors on a torch device, written and sampled without the host.

    The same rows in the same order as :class:`ReplayBuffer` given the same steps, and the same sampler
    (row indices drawn from the learner's numpy generator, then copied to the device: ``batch_size``
    ints per update), so the two buffers give the same minibatches. :meth:`add` takes a step's tensors
    and an optional ``keep`` mask; the write position and the fill are device scalars, so a masked add
    needs no host sync (the rows not kept go to one spare row past the end). ``len()`` reads the fill
    (a host sync). :meth:`state_dict` and :meth:`load_state_dict` use :class:`ReplayBuffer`'s format
    (host numpy), so a checkpoint's buffer loads into either.

    Args:
        capacity: Rows; the oldest are overwritten once full.
        n_agents: ``N``.
        obs_dim: Observation length.
        device: A torch device.
    """

    FIELDS = ReplayBuffer.FIELDS

    def __init__(self, capacity: int, n_agents: int, obs_dim: int, device: torch.device | str) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity, self.n_agents, self.obs_dim = int(capacity), int(n_agents), int(obs_dim)
        self.device = torch.device(device)
        c, n = self.capacity + 1, self.n_agents  # + the spare row

        def zeros(*shape: int) -> Tensor:
            return torch.zeros((c, *shape), dtype=torch.float32, device=self.device)

        self.obs, self.act, self.rew = zeros(n, obs_dim), zeros(n, 2), zeros(n)
        self.next_obs, self.done, self.alive, self.next_alive = (
            zeros(n, obs_dim),
            zeros(n),
            zeros(n),
            zeros(n),
        )
        self._pos = torch.zeros((), dtype=torch.int64, device=self.device)  # next row to write
        self._size = torch.zeros((), dtype=torch.int64, device=self.device)

    def __len__(self) -> int:
        return int(self._size)

    @property
    def pos(self) -> int:
        return int(self._pos)

    @property
    def size(self) -> int:
        return int(self._size)

    def add(
        self,
        obs: Tensor,
        act: Tensor,
        rew: Tensor,
        next_obs: Tensor,
        done: Tensor,
        alive: Tensor,
        next_alive: Tensor,
        keep: Tensor | None = None,
    ) -> None:
        """Append the ``k`` rows (those where ``keep``, all by default) of ``(k, ...)`` tensors, in order."""
        k = obs.shape[0]
        if k == 0:
            return
        if k > self.capacity:
            raise ValueError(f"cannot add {k} rows to a buffer of capacity {self.capacity}")
        cap = self.capacity
        if keep is None:
            dest = (self._pos + torch.arange(k, device=self.device)) % cap
            count: Tensor | int = k
        else:
            order = torch.cumsum(keep, 0)  # 1-based rank of each kept row
            dest = torch.where(keep, (self._pos + order - 1) % cap, cap)
            count = order[-1]
        for name, value in zip(self.FIELDS, (obs, act, rew, next_obs, done, alive, next_alive), strict=True):
            getattr(self, name)[dest] = value.to(torch.float32)
        self._pos = (self._pos + count) % cap
        self._size = torch.clamp(self._size + count, max=cap)

    def sample_index(self, rng: np.random.Generator, batch_size: int) -> NDArray[np.int64]:
        """:meth:`ReplayBuffer.sample_index`: ``batch_size`` host indices from ``rng`` (one host sync)."""
        size = len(self)
        if size == 0:
            raise ValueError("cannot sample from an empty buffer")
        return rng.integers(0, size, size=batch_size)

    def get(self, idx: NDArray[np.int64] | Tensor) -> tuple[Tensor, ...]:
        """The rows ``idx`` as tensors on the device, in :attr:`FIELDS` order."""
        i = torch.as_tensor(idx, dtype=torch.int64).to(self.device)
        return tuple(getattr(self, f)[i] for f in self.FIELDS)

    def sample(self, rng: np.random.Generator, batch_size: int) -> tuple[Tensor, ...]:
        return self.get(self.sample_index(rng, batch_size))

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, NDArray[np.float32] | int]:
        """:meth:`ReplayBuffer.state_dict` (host numpy copies of the filled rows)."""
        size = len(self)
        out: dict[str, NDArray[np.float32] | int] = {
            f: getattr(self, f)[:size].cpu().numpy() for f in self.FIELDS
        }
        out["pos"] = self.pos
        out["size"] = size
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` of this class or of :class:`ReplayBuffer`."""
        size = int(state["size"])
        if size > self.capacity:
            raise ValueError(f"saved buffer holds {size} rows, capacity is {self.capacity}")
        for f in self.FIELDS:
            arr = np.asarray(state[f])
            have = tuple(getattr(self, f).shape[1:])
            if arr.shape[1:] != have:
                raise ValueError(f"saved buffer field {f} has shape {arr.shape}, expected rows of {have}")
            getattr(self, f)[:size] = torch.as_tensor(arr[:size], dtype=torch.float32).to(self.device)
        self._size = torch.tensor(size, dtype=torch.int64, device=self.device)
        self._pos = torch.tensor(int(state["pos"]), dtype=torch.int64, device=self.device)
