"""Array backends of the simulator: one kernel source, numpy or torch underneath.

The kernels of :mod:`odg_env.sim.kernels` and :mod:`odg_env.sim.observations` are written against the
`Python array API standard <https://data-apis.org/array-api/>`_ and receive their namespace ``xp`` from
a :class:`Backend`. numpy (>= 2) implements the standard in its own namespace and is used as it is;
torch is reached through ``array_api_compat.torch``, the small pure-Python adapter of the
``array-api-compat`` project, so the same source runs on a CPU or a CUDA device.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import operator
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, Literal

import numpy as np

BackendName = Literal["numpy", "torch"]
BACKENDS: tuple[str, ...] = ("numpy", "torch")
DTYPES: tuple[str, ...] = ("float32", "float64")

#: Any array of a backend (numpy ``ndarray`` or ``torch.Tensor``).
Array = Any


@dataclass(frozen=True)
class Backend:
    """An array namespace, a device and the float dtype of the simulator's state.

    Attributes:
        name: ``"numpy"`` or ``"torch"``.
        xp: The array-API namespace the kernels call.
        device: Where the arrays live (``"cpu"`` for numpy; a ``torch.device`` for torch).
        float_dtype: The dtype of positions, velocities and rewards.
        on_gpu: Arrays on an accelerator (derived from ``device``): kernels there avoid data-dependent
            shapes, which cost a round trip to the host.
        world_last: :func:`world_last` of this backend's arrays, one argument (numpy's ``.T`` itself).
    """

    name: str
    xp: Any
    device: Any
    float_dtype: Any
    on_gpu: bool = field(init=False)
    world_last: Callable[[Array], Array] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "on_gpu", self.name != "numpy" and self.device.type != "cpu")
        flip = operator.attrgetter("T") if self.name == "numpy" else functools.partial(world_last, self.xp)
        object.__setattr__(self, "world_last", flip)

    @property
    def is_numpy(self) -> bool:
        return self.name == "numpy"

    @property
    def float_bytes(self) -> int:
        """Bytes of one value of :attr:`float_dtype` (8 for float64, 4 for float32)."""
        return int(np.dtype(self.float_dtype).itemsize if self.is_numpy else self.float_dtype.itemsize)

    def asarray(self, values: Any, dtype: Any = None) -> Array:
        """``values`` as an array of this backend on its device (``float_dtype`` unless ``dtype``)."""
        return self.xp.asarray(values, dtype=self.float_dtype if dtype is None else dtype, device=self.device)

    def from_actions(self, actions: Any) -> Array:
        """Finite ``actions`` (a host array or a tensor, already checked) as an array of this backend's
        float dtype on its device.

        A value beyond the dtype's range (a float64 action of ``1e300`` for a float32 simulator) becomes
        the dtype's largest finite value rather than an infinity, so the simulator clips it like any other
        large action and its finiteness check still holds.
        """
        a = self.asarray(actions)
        if self.float_bytes >= 8:  # (float64, numpy's only dtype, holds every action)
            return a
        if isinstance(actions, np.ndarray):
            floats = actions.dtype.kind == "f"
        else:  # (a tensor; anything else is no wider float)
            floats = getattr(actions, "is_floating_point", bool)()
        if floats and actions.dtype.itemsize > self.float_bytes:  # narrowed: `a` is a new tensor
            big = float(np.finfo(np.float32).max)
            a.clamp_(-big, big)  # (the cast's infinities)
        return a

    def contiguous(self, a: Array) -> Array:
        """``a`` laid out in C order (a copy only if it is not already)."""
        if self.is_numpy:
            return np.ascontiguousarray(a)
        return a.contiguous()

    def worlds_inner(self, a: Array) -> Array:
        """``a`` (world axis last) with its worlds adjacent in memory: ``a`` itself when they are (or
        there is one world), else a C-ordered copy.

        The kernels read the state so. torch lays an elementwise result out like its first operand, so a
        world-major state (fresh from a reset or :meth:`BatchedODG.set_state`) would keep every later
        step world-major, with the x and y of one agent innermost (numpy picks C order when its operands
        disagree, and gets there by itself).
        """
        if a.shape[-1] == 1:
            return a
        inner = a.strides[-1] == a.itemsize if self.is_numpy else a.stride(-1) == 1
        return a if inner else self.contiguous(a)

    def take_pairs(self, a: Array, indices: Array) -> Array:
        """``take(a, indices, axis=1)`` of a C-ordered ``(B, M, 2)`` float32 array: the pairs ``indices``
        of every row (the observations' gather, :mod:`odg_env.sim.observations`).

        On torch the pairs are gathered as complex64 numbers (a view, no copy): ``torch.gather`` of
        one 8-byte item per pair is several times faster than ``index_select`` of ``(x, y)`` slices
        along an inner axis (1.5 ms against 0.38 ms for 13,108 worlds of 3v3 on one CPU thread).
        """
        if self.is_numpy:
            return a.take(indices, axis=1)
        if self.device.type not in ("cpu", "cuda"):  # (other devices may lack complex gathers)
            return self.xp.take(a, indices, axis=1)
        import torch

        pairs = torch.view_as_complex(a)  # (B, M) complex64
        taken = torch.gather(pairs, 1, indices[None].expand(a.shape[0], -1))
        return torch.view_as_real(taken)

    def sum_at(self, indices: Array, values: Array, size: int) -> Array:
        """``(size,)`` sums of the 1-D ``values`` by bin: entry ``i`` adds the values whose entry of
        ``indices`` is ``i``, from 0 and in the order they come (bins without one are 0).

        numpy's ``bincount`` and torch's ``index_add_`` on the CPU add one value after the other, in
        order, so the sums are reproducible and the same on both; a CUDA ``index_add_`` adds with atomics
        in any order (the kernels on a GPU do not call this).
        """
        if self.is_numpy:
            if values.dtype == np.float64:
                return np.bincount(indices, weights=values, minlength=size)
            out = np.zeros(size, dtype=values.dtype)
            np.add.at(out, indices, values)
            return out
        out = self.xp.zeros((size,), dtype=values.dtype, device=self.device)
        return out.index_add_(0, indices, values)

    def to_numpy(self, a: Array) -> np.ndarray:
        """A host numpy copy-or-view of ``a`` (a device-to-host copy for a CUDA tensor)."""
        if self.is_numpy:
            return np.asarray(a)
        return a.detach().cpu().numpy()  # type: ignore[no-any-return]


#: The reversed axes of an array of each rank (:func:`world_last`).
_REVERSED = tuple(tuple(range(ndim - 1, -1, -1)) for ndim in range(8))


def world_last(xp: Any, a: Array) -> Array:
    """``(B, N, 2)`` to ``(2, N, B)``, ``(B, N)`` to ``(N, B)``, ``(B, 2)`` to ``(2, B)``, and back (views).

    The layout change between the state (world-major) and the kernels (world-last, see
    :mod:`odg_env.sim.kernels`): all axes reversed.
    """
    if type(a) is np.ndarray:
        return a.T  # (numpy's .T reverses every axis; the standard's .T is for 2-D arrays only)
    return a.T if a.ndim == 2 else xp.permute_dims(a, _REVERSED[a.ndim])


def _numpy_namespace() -> SimpleNamespace:
    """numpy's array-API namespace with its cheapest spellings of some of the calls the kernels make.

    numpy (>= 2) implements the standard in its main namespace, but several of those functions are
    Python wrappers around a method or a ufunc that cost a few microseconds a call; on the small arrays
    of a single world (``B = 1``) that overhead is much of a step. Each override computes exactly what
    the standard function does; every other name is numpy's own (copied once, so a lookup is cheap).
    """
    # vars(), not dir() + getattr(): the latter would import numpy's lazily loaded submodules.
    ns = SimpleNamespace(**{k: v for k, v in vars(np).items() if not k.startswith("_")})
    # where and concatenate without the __array_function__ dispatch of other array types (the kernels
    # pass numpy arrays only; NEP 18 names the undispatched function ``_implementation``).
    ns.where = getattr(np.where, "_implementation", np.where)
    ns.any = lambda x, axis=None: np.logical_or.reduce(x, axis=axis)
    ns.all = lambda x, axis=None: np.logical_and.reduce(x, axis=axis)
    ns.min = lambda x, axis=None: np.minimum.reduce(x, axis=axis)
    # The methods themselves where their signature is the standard function's (no Python frame a call),
    # for ndarray arguments given positionally, as the kernels give them.
    ns.reshape = np.ndarray.reshape  # reshape(x, shape)
    ns.permute_dims = np.ndarray.transpose  # permute_dims(x, axes)
    ns.take = np.ndarray.take  # take(x, indices, axis=None)
    ns.nonzero = np.ndarray.nonzero
    ns.astype = np.ndarray.astype  # astype(x, dtype, copy=True)
    ns.concat = getattr(np.concatenate, "_implementation", np.concatenate)  # concat(arrays, axis=0)
    ns.sum = lambda x, axis=None, dtype=None: np.add.reduce(x, axis=axis, dtype=dtype)
    ns.clip = lambda x, min, max: np.minimum(np.maximum(x, min), max)
    ns.logical_and = _bool_and(np.ndarray, operator.attrgetter("size"), np.uint8, np.bool_, np.logical_and)
    return ns


#: Elements of the larger operand from which :func:`_bool_and` goes through the bytes (below, the
#: bool loop is as fast and the views would only cost their calls).
BYTES_AND_MIN = 4096


def _bool_and(array: Any, size: Callable[[Array], int], uint8: Any, boolean: Any, standard: Any) -> Any:
    """The standard's ``logical_and``, computed as ``&`` of the ``uint8`` bytes of two large bool arrays.

    Where one operand is broadcast along the innermost (world) axis, as the game's constant masks of
    :class:`~odg_env.sim.state.Params` (``(..., 1)``) are against the pairs of ``B`` worlds, numpy's and
    torch's bool loops are tens of times slower than their ``uint8`` loops over the same bytes (about
    0.59 ms against 0.02 ms for ``(3, 6, 13108) & (3, 3, 6, 1)``, on one CPU thread, with both). The
    bytes of a bool array that numpy or torch computed are 0 or 1, so their ``&`` is exactly the logical
    and (a bool array whose bytes were written as other integers, through a view, is outside this).
    Two bool arrays of the backend's own ``array`` type with fewer than :data:`BYTES_AND_MIN` elements
    each get ``&``; other operands (scalars, other dtypes) get ``standard``'s answer.
    """

    def logical_and(x1: Array, x2: Array, /) -> Array:
        if type(x1) is not array or type(x2) is not array or x1.dtype != boolean or x2.dtype != boolean:
            return standard(x1, x2)
        if size(x1) < BYTES_AND_MIN and size(x2) < BYTES_AND_MIN:
            return x1 & x2
        return (x1.view(uint8) & x2.view(uint8)).view(boolean)

    return logical_and


NUMPY = _numpy_namespace()


@functools.cache
def _torch_namespace() -> SimpleNamespace:
    """``array_api_compat.torch`` with faster spellings of ``any``, ``all``, ``logical_and``, ``where``,
    ``maximum``, ``minimum``, ``logaddexp``, ``take`` and, on the CPU, ``nonzero`` and the comparisons
    (``less`` ... ``not_equal``), and with numpy's ``sqrt`` and ``logaddexp`` over the memory of CPU
    tensors (made once, on first use).

    torch's CPU ``any`` and ``all`` of a bool tensor over an axis are tens of times slower than the max
    and min of the same bytes seen as ``uint8`` (0.19 ms against 0.006 ms for ``(6, 13108)`` over its
    first axis, one thread), and they were a tenth of a batched step. ``where`` and the functions of two
    arrays skip the adapter's type promotion when there is none to make, ``take`` its wrapping of
    negative indices (below). The overrides compute exactly the standard functions (``take``: for
    non-negative indices; it refuses negative ones), ``sqrt`` and ``logaddexp`` on the CPU with numpy's
    rounding (a correctly rounded root, where torch's is not: below); every other name is
    ``array_api_compat.torch``'s own.
    """
    import torch
    from array_api_compat import torch as xp_torch

    ns = SimpleNamespace(**{k: v for k, v in vars(xp_torch).items() if not k.startswith("_")})

    def reducer(standard: Any, extreme: Any) -> Any:
        def reduce(x: Any, /, *, axis: int | tuple[int, ...] | None = None, keepdims: bool = False) -> Any:
            # (No max of nothing, and axis=() reduces no axis where torch's dim=() reduces every one.)
            if x.dtype != torch.bool or x.numel() == 0 or axis == ():
                return standard(x, axis=axis, keepdims=keepdims)
            dims = tuple(range(x.ndim)) if axis is None else axis
            return extreme(x.view(torch.uint8), dim=dims, keepdim=keepdims).view(torch.bool)

        return reduce

    ns.any = reducer(xp_torch.any, torch.amax)
    ns.all = reducer(xp_torch.all, torch.amin)
    ns.logical_and = _bool_and(
        torch.Tensor, torch.Tensor.numel, torch.uint8, torch.bool, xp_torch.logical_and
    )

    def nonzero(x: Any, /) -> tuple[Any, ...]:
        # torch's CPU nonzero is about 5x slower than numpy's over the same bytes (0.17 ms against 0.03
        # ms for 236k bools with few set); a CPU bool tensor is a numpy array without a copy, both ways.
        # (1-D only, as the kernels call it: numpy's indices of more axes are views of one buffer.)
        if x.dtype != torch.bool or x.ndim != 1 or not _numpy_views(torch, x):
            return xp_torch.nonzero(x)  # type: ignore[no-any-return]
        return (torch.from_numpy(x.numpy().nonzero()[0]),)

    ns.nonzero = nonzero

    # torch's CPU sqrt (MKL's vdSqrt) is not correctly rounded: on this package's development CPU (AMD
    # Zen 5) it is one unit in the last place off for about 20% of float32 and 1.4% of float64 values,
    # and MKL picks its code by CPU, so another machine may round otherwise. numpy's loop is the
    # processor's square-root instruction, correctly rounded everywhere, and 1.5x (float32) to 1.9x
    # (float64) faster than torch's on one thread (0.25 ms against 0.49 ms for (3, 6, 13108) float64; on
    # two threads, where torch's runs in parallel, numpy's takes 0.82x to 1.34x its time; the roots are
    # about 1% of a step). With numpy's logaddexp too (the two differ in the last place for some
    # arguments), torch float64 on the CPU computes the numpy backend's game bit for bit.
    ns.sqrt = _numpy_on_cpu(torch, np.sqrt, ns.sqrt)

    # The standard's functions of two arrays of one dtype have nothing to promote: torch's own compute
    # them exactly, without the adapter's result_type and casts of both operands (which cost about four
    # times torch.where itself on a world's arrays: the wrappers were a fifth of a step at B = 1).
    ns.where = _one_dtype(torch, torch.where, xp_torch.where, first=1)
    for name in ("maximum", "minimum"):
        setattr(ns, name, _one_dtype(torch, getattr(torch, name), getattr(xp_torch, name)))
    ns.logaddexp = _numpy_on_cpu(torch, np.logaddexp, _one_dtype(torch, torch.logaddexp, xp_torch.logaddexp))

    # torch's CPU comparisons are about 3.4x (float64) and 8x (float32) slower than numpy's over the same
    # memory (0.79 ms against 0.24 ms for (5, 6, 65536) float64 < (5, 6, 1), 0.78 against 0.10 ms in
    # float32, on one thread; on two 0.40 against 0.26 and 0.39 against 0.11 ms), and they were several
    # percent of a batched step (benchmarks/results/2026-12-25-compare-and-float32.txt). A comparison is
    # exact in either library, so numpy's computes the same flags.
    for name in ("less", "less_equal", "greater", "greater_equal", "equal", "not_equal"):
        setattr(ns, name, _numpy_compare(torch, getattr(np, name), getattr(ns, name)))

    def take(x: Any, indices: Any, /, *, axis: int | None = None) -> Any:
        # The adapter wraps negative indices by a comparison, an addition and a where over the indices at
        # every call; the kernels' indices are never negative (partner tables, nonzero's), and torch's
        # index_select refuses a negative index (an IndexError on the CPU, a device-side assert on CUDA)
        # rather than reading a wrong element.
        if axis is None:
            if x.ndim != 1:
                raise ValueError("axis must be specified when ndim > 1")
            axis = 0
        return torch.index_select(x, axis, indices)

    ns.take = take
    return ns


def _numpy_views(torch: Any, a: Any) -> bool:
    """Whether ``a`` is a tensor that numpy can use as an array without a copy (``a.numpy()``, and
    ``torch.from_numpy`` back): dense, on the CPU, not lazily negated, and needing no gradient."""
    return (
        type(a) is torch.Tensor
        and a.device.type == "cpu"
        and a.layout is torch.strided
        and not a.requires_grad
        and not a.is_neg()
    )


def _numpy_on_cpu(torch: Any, ufunc: Any, standard: Any, dtypes: tuple[Any, ...] | None = None) -> Any:
    """``standard``, computed by numpy's ``ufunc`` over the memory of its operands when numpy can view
    them all (:func:`_numpy_views`) and they have one dtype of ``dtypes`` (default float32 and
    float64); the result has ``standard``'s dtype (the operands' for a function of floats, bool for a
    comparison)."""
    accepted = (torch.float32, torch.float64) if dtypes is None else dtypes

    def f(*args: Any) -> Any:
        dtype = args[0].dtype if type(args[0]) is torch.Tensor else None
        if dtype not in accepted or not all(_numpy_views(torch, a) and a.dtype == dtype for a in args):
            return standard(*args)
        with np.errstate(all="ignore"):  # (NaN where torch's gives NaN, without a warning)
            return torch.from_numpy(np.asarray(ufunc(*(a.numpy() for a in args))))

    return f


def _numpy_compare(torch: Any, ufunc: Any, standard: Any) -> Any:
    """:func:`_numpy_on_cpu` of a comparison: CPU tensors of one float or integer dtype (numpy has no
    bfloat16, and bools take the adapter's function); a bool tensor, as ``standard``'s."""
    numbers = (torch.float32, torch.float64, torch.int8, torch.int16, torch.int32, torch.int64, torch.uint8)
    return _numpy_on_cpu(torch, ufunc, standard, numbers)


def _one_dtype(torch: Any, direct: Any, standard: Any, first: int = 0) -> Any:
    """``standard``, computed by ``direct`` when its two array operands (from position ``first``) are
    tensors of one dtype (so there is no type promotion to make; exactly the same result)."""

    def f(*args: Any) -> Any:
        x1, x2 = args[first], args[first + 1]
        if type(x1) is torch.Tensor and type(x2) is torch.Tensor and x1.dtype == x2.dtype:
            return direct(*args)
        return standard(*args)

    return f


#: ``mallopt`` parameters of glibc (``malloc.h``).
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4
#: Free memory at the top of the heap that glibc keeps for the next allocations (the largest it accepts).
_TRIM_THRESHOLD = 2**31 - 1
_allocator_tuned: bool | None = None


def tune_allocator() -> bool:
    """Let glibc's ``malloc`` keep and reuse the memory of a step's temporaries (once per process).

    A batched step allocates tens of megabytes of temporary arrays and frees them again. By default glibc
    serves every block above its mmap threshold (128 KiB to 32 MiB) with a fresh ``mmap`` and returns it
    with ``munmap`` when it is freed, and trims the top of the heap beyond 128 KiB, so every step pays a
    page fault for each page it touches: about half the time of a 50v50 step at ``B = 1024``. Turning
    ``mmap`` off for ``malloc`` (``M_MMAP_MAX = 0``) and raising the trim threshold keeps those pages in
    the process, and the next step reuses them. The process's resident memory then stays at its peak
    (it does not shrink after a large step), which is the price.

    Called by :class:`~odg_env.sim.batched.BatchedODG` for CPU backends. It changes nothing off Linux
    with glibc, nor when the environment variable ``ODG_ENV_MALLOC=default`` is set (or glibc's own
    ``MALLOC_MMAP_MAX_`` / ``MALLOC_TRIM_THRESHOLD_`` tunables are), and never raises.

    Returns:
        Whether the allocator was tuned (by this call or an earlier one).
    """
    global _allocator_tuned
    if _allocator_tuned is not None:
        return _allocator_tuned
    _allocator_tuned = False
    if os.environ.get("ODG_ENV_MALLOC") == "default" or not sys.platform.startswith("linux"):
        return False
    if "MALLOC_MMAP_MAX_" in os.environ or "MALLOC_TRIM_THRESHOLD_" in os.environ:
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    _allocator_tuned = bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD)) and bool(mallopt(_M_MMAP_MAX, 0))
    return _allocator_tuned


def numpy_cpu_dispatch() -> str:
    """The instruction sets numpy dispatches its kernels to on this CPU, e.g. ``"X86_V3 X86_V4"``
    (``"unknown"`` for a numpy that does not say).

    Worth recording beside results that are compared bit for bit: numpy picks its vectorised loops by
    the CPU, and some of them (float32 ``tanh``, for one) round differently from one instruction set to
    another.
    """
    try:
        from numpy._core import _multiarray_umath as umath  # type: ignore[attr-defined]

        return " ".join(t for t in umath.__cpu_dispatch__ if umath.__cpu_features__.get(t))
    except (ImportError, AttributeError):  # (another numpy layout)
        return "unknown"


def make_backend(backend: str = "numpy", device: Any = None, dtype: str | None = None) -> Backend:
    """Resolve a backend name, device and dtype, refusing bad values with a clear error.

    Args:
        backend: ``"numpy"`` (the default; CPU, float64 only) or ``"torch"`` (needs the ``train``
            extra).
        device: ``None`` or ``"cpu"`` for numpy; for torch any ``torch.device`` spec (``"cpu"``,
            ``"cuda"``, ``"cuda:1"``), ``None`` meaning ``"cpu"``.
        dtype: ``"float64"`` or ``"float32"``; ``None`` is float64 on numpy and float32 on torch, on every
            device (torch's own default dtype; torch float64 on the CPU computes numpy's game bit for bit).

    Raises:
        ValueError: an unknown backend or dtype, a device numpy cannot use, a CUDA device without CUDA.
        TypeError: a backend or dtype that is not a string.
        ModuleNotFoundError: ``backend="torch"`` without torch installed (names the extra).
    """
    if not isinstance(backend, str):
        raise TypeError(f"backend must be a string, got {backend!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if dtype is not None:
        if not isinstance(dtype, str):
            raise TypeError(f"dtype must be 'float32', 'float64' or None, got {dtype!r}")
        if dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {DTYPES}, got {dtype!r}")
    if backend == "numpy":
        if device not in (None, "cpu"):
            raise ValueError(f"the numpy backend runs on the CPU only, got device={device!r}")
        if dtype not in (None, "float64"):
            raise ValueError(f"the numpy backend computes in float64, got dtype={dtype!r}")
        return Backend("numpy", NUMPY, "cpu", np.float64)
    try:
        import torch

        xp_torch = _torch_namespace()
    except ModuleNotFoundError as err:  # pragma: no cover - depends on the install
        raise ModuleNotFoundError(
            'backend="torch" needs torch and array-api-compat: pip install "odg-env[train]"'
        ) from err
    try:
        dev = torch.device("cpu" if device is None else device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device must name a torch device, got {device!r}") from err
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device={device!r} asks for CUDA, but torch.cuda.is_available() is False")
    return Backend("torch", xp_torch, dev, getattr(torch, dtype or "float32"))
