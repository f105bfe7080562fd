"""The numpy and torch backends of the simulator: one kernel source, the same game.

torch in float64 is checked against the per-agent reference in ``test_parity.py`` (1e-9, identical
events). Here: torch float64 on the CPU against numpy bit for bit, torch float32 (the torch backend's
default) against numpy float64 with a tolerance and a bound on event mismatches, tensors in and out, and
the backend's bad-input errors. The memory estimate
is backend-independent.
"""

from __future__ import annotations

import os
import sys
import warnings

import numpy as np
import pytest

from odg_env import BatchedODG, ODGConfig
from odg_env.sim import estimate_memory, make_backend

sys.path.insert(0, os.path.dirname(__file__))
from torch_device import TORCH_DEVICE

torch = pytest.importorskip("torch")
pytestmark = pytest.mark.torch
#: A host numpy copy of a tensor of the test device (the backend's own read-back).
host = make_backend("torch", TORCH_DEVICE).to_numpy

#: float32 tolerances for one step from a float64 state: positions and velocities are O(1) with a float32
#: ulp of 1.2e-7; a step does a few dozen operations, and the soft contact force amplifies a position
#: error by up to ``contact_force / contact_margin * dt**2 = 1e3`` near contact.
F32_STATE_ATOL = 1e-4
F32_REWARD_ATOL = 1e-4
F32_OBS_ATOL = 1e-4
#: A float32 step decides a contact, a hit or a crash differently from float64 only when a distance lies
#: within about 1e-6 of its threshold; at the density of these games that is far below one event in
#: 10,000 agent-steps. The bound leaves a margin of 10x.
F32_EVENT_MISMATCH_RATE = 1e-3


def _sync_from(dst: BatchedODG, src: BatchedODG) -> None:
    """Put ``src``'s state (positions, alive flags, counters, streams) into ``dst``."""
    dst.set_state(src.get_state())


@pytest.mark.parametrize(
    "kwargs",
    [
        {"preset": "3v3"},
        {"preset": "3v5", "agent_radius": 0.15, "target_radius": 0.2, "max_cycles": 15},
        {"n_defenders": 4, "n_attackers": 4, "crash_mode": "continue", "alive_flags": True},
    ],
    ids=["3v3", "3v5-busy", "4v4-continue"],
)
def test_float32_tracks_float64_step_by_step(kwargs: dict) -> None:
    """From the same state, one float32 step agrees with float64 within the stated tolerances."""
    config = ODGConfig.from_kwargs(**kwargs)
    b, n = 64, config.n_agents
    ref = BatchedODG(config, b)
    f32 = BatchedODG(config, b, backend="torch", device=TORCH_DEVICE, dtype="float32")
    ref.reset(seed=3)
    rng = np.random.default_rng(0)
    mismatches = agent_steps = events = 0
    for _ in range(200):
        _sync_from(f32, ref)
        actions = rng.uniform(-1.5, 1.5, (b, n, 2))
        want = ref.step(actions)
        got = f32.step(torch.from_numpy(actions).to(TORCH_DEVICE, torch.float32))
        assert got.obs.dtype == torch.float32 and got.rewards.dtype == torch.float32
        assert got.obs.device.type == torch.device(TORCH_DEVICE).type
        np.testing.assert_allclose(host(f32.pos), ref.pos, rtol=0, atol=F32_STATE_ATOL)
        np.testing.assert_allclose(host(f32.vel), ref.vel, rtol=0, atol=F32_STATE_ATOL)
        np.testing.assert_allclose(host(got.rewards), want.rewards, rtol=0, atol=F32_REWARD_ATOL)
        np.testing.assert_allclose(host(got.obs), want.obs, rtol=0, atol=F32_OBS_ATOL)
        flags_got = [got.terminated, got.truncated, *got.events[1:]]
        flags_want = [want.terminated, want.truncated, *want.events[1:]]
        mismatches += sum(int((host(g) != w).sum()) for g, w in zip(flags_got, flags_want, strict=True))
        agent_steps += b * n
        events += int(want.events.contacts.sum() + want.events.hit_target.sum())
        done = ref.done
        if done.any():
            ref.reset(mask=done)
    assert events > 0  # the comparison saw contacts or hits
    assert mismatches <= F32_EVENT_MISMATCH_RATE * agent_steps, (mismatches, agent_steps)


def test_torch_takes_and_returns_tensors_on_its_device() -> None:
    sim = BatchedODG(ODGConfig(), 8, backend="torch", device=TORCH_DEVICE)
    obs = sim.reset(seed=0)
    device = torch.device(TORCH_DEVICE).type
    assert isinstance(obs, torch.Tensor) and obs.device.type == device and obs.dtype == torch.float32
    # float32 by default on every device (torch's own default); float64 when asked
    assert sim.pos.dtype == torch.float32 and sim.backend.float_dtype == torch.float32
    wide = BatchedODG(ODGConfig(), 2, backend="torch", device=TORCH_DEVICE, dtype="float64")
    assert wide.pos.dtype == torch.float64
    out = sim.step(torch.zeros(8, 6, 2, device=TORCH_DEVICE))
    assert out.rewards.dtype == torch.float32
    for field in (out.obs, out.rewards, out.terminated, out.truncated, out.acted, out.outcome, *out.events):
        assert isinstance(field, torch.Tensor) and field.device.type == device
    np_sim = BatchedODG(ODGConfig(), 8)
    np_sim.reset(seed=0)
    np_out = np_sim.step(np.zeros((8, 6, 2)))
    np.testing.assert_allclose(host(out.rewards), np_out.rewards, rtol=0, atol=F32_REWARD_ATOL)
    # A device mask resets like a host one.
    sim.reset(mask=torch.tensor([True] + [False] * 7, device=TORCH_DEVICE))
    assert sim.done.tolist() == [False] * 8


def test_world_k_plays_the_same_episode_on_either_backend() -> None:
    config = ODGConfig.from_kwargs(preset="3v4", random_target=True)
    a = BatchedODG(config, 5)
    b = BatchedODG(config, 5, backend="torch", device=TORCH_DEVICE, dtype="float64")
    np.testing.assert_array_equal(a.reset(seed=9), host(b.reset(seed=9)))
    np.testing.assert_array_equal(a.target, host(b.target))
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(60):
        act = rng.uniform(-1, 1, (5, config.n_agents, 2))
        np.testing.assert_array_equal(
            a.step(act).outcome, host(b.step(torch.from_numpy(act).to(TORCH_DEVICE)).outcome)
        )
        np.testing.assert_allclose(a.pos, host(b.pos), rtol=0, atol=1e-9)
        done = a.done
        assert done.tolist() == b.done.tolist()
        if done.any():
            ended += int(done.sum())
            np.testing.assert_array_equal(a.reset(mask=done), host(b.reset(mask=done)))
    assert ended > 5


@pytest.mark.parametrize(
    "kwargs",
    [
        {"preset": "3v5", "agent_radius": 0.15, "target_radius": 0.2, "max_cycles": 15},
        {"n_defenders": 4, "n_attackers": 4, "crash_mode": "continue", "agent_radius": 0.12},
    ],
    ids=["3v5-busy", "4v4-continue"],
)
def test_torch_float64_on_the_cpu_is_the_numpy_game_bit_for_bit(kwargs: dict) -> None:
    """torch float64 on the CPU computes every output of the numpy backend exactly: the same operations
    in the same order, correctly rounded square roots and numpy's ``logaddexp`` in the soft contacts."""
    config = ODGConfig.from_kwargs(**kwargs)
    b, n = 256, config.n_agents
    ref = BatchedODG(config, b)
    sim = BatchedODG(config, b, backend="torch", device="cpu", dtype="float64")
    np.testing.assert_array_equal(ref.reset(seed=5), host(sim.reset(seed=5)))
    rng = np.random.default_rng(2)
    touching = 0
    for _ in range(80):
        # Half the agents coast: their velocity change is the contact force alone, to the last bit.
        actions = rng.uniform(-1.5, 1.5, (b, n, 2)) * (rng.random((b, n, 1)) < 0.5)
        want, got = ref.step(actions), sim.step(torch.from_numpy(actions))
        for name in ("obs", "rewards", "terminated", "truncated", "acted", "outcome"):
            np.testing.assert_array_equal(host(getattr(got, name)), getattr(want, name), err_msg=name)
        for g, w in zip(got.events, want.events, strict=True):
            np.testing.assert_array_equal(host(g), w)
        for name in ("pos", "vel", "alive", "steps"):
            np.testing.assert_array_equal(host(getattr(sim, name)), getattr(ref, name), err_msg=name)
        touching += int(want.events.contacts.sum())
        done = ref.done
        assert done.tolist() == sim.done.tolist()
        if done.any():
            np.testing.assert_array_equal(ref.reset(mask=done), host(sim.reset(mask=done)))
    assert touching > 1000  # the games touched often


def test_torch_sqrt_is_correctly_rounded_on_the_cpu() -> None:
    """The torch namespace's CPU ``sqrt`` is the correctly rounded root (numpy's loop, the processor's
    instruction; torch's own, MKL's, is not on every CPU), for float32 and float64, any layout, and
    leaves other tensors to torch."""
    from fractions import Fraction

    xp = make_backend("torch").xp
    g = torch.Generator().manual_seed(4)
    x32 = torch.rand(3, 6, 2000, generator=g) * 4
    got32 = xp.sqrt(x32)
    # (the float64 root rounded to float32 is the correctly rounded float32 root)
    exact32 = torch.from_numpy(np.sqrt(x32.double().numpy()).astype(np.float32))
    assert got32.dtype == torch.float32 and torch.equal(got32, exact32)
    x64 = (torch.rand(2000, 3, generator=g, dtype=torch.float64) * 10).T  # strided
    got64 = xp.sqrt(x64)
    assert got64.dtype == torch.float64 and got64.shape == x64.shape and got64.stride() == x64.stride()
    for v, r in zip(x64.reshape(-1).tolist()[:600], got64.reshape(-1).tolist()[:600], strict=True):
        half_ulp = Fraction(np.spacing(r)) / 2  # |r - sqrt(v)| <= half an ulp of r
        assert (Fraction(r) - half_ulp) ** 2 <= Fraction(v) <= (Fraction(r) + half_ulp) ** 2, v
    special = torch.tensor([0.0, -0.0, float("inf"), -1.0, float("nan"), 4.0], dtype=torch.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (no numpy warning for the negative number)
        out = xp.sqrt(special)
    assert out[:3].tolist() == [0.0, 0.0, float("inf")] and bool(torch.signbit(out[1]))
    assert out[3:5].isnan().all() and out[5].item() == 2.0
    assert xp.sqrt(torch.tensor(9.0)).item() == 3.0  # 0-d
    for other in (torch.tensor([4.0], dtype=torch.bfloat16), torch.tensor([4.0], requires_grad=True)):
        assert xp.sqrt(other).dtype == other.dtype and xp.sqrt(other).item() == 2.0
    # Tensors numpy cannot view go to torch: a sparse one, a lazily negated view.
    sparse = torch.tensor([4.0, 0.0, 9.0], dtype=torch.float64).to_sparse()
    assert xp.sqrt(sparse).to_dense().tolist() == [2.0, 0.0, 3.0]
    negated = torch._neg_view(torch.tensor([-4.0, -9.0], dtype=torch.float64))
    assert negated.is_neg() and xp.sqrt(negated).tolist() == [2.0, 3.0]


def test_torch_rejects_bad_actions_clearly() -> None:
    sim = BatchedODG(ODGConfig(), 2, backend="torch", device=TORCH_DEVICE)
    sim.reset(seed=0)
    bad = torch.zeros(2, 6, 2, device=TORCH_DEVICE)
    bad[1, 4, 0] = float("nan")
    with pytest.raises(ValueError, match="attacker_1 in world 1 is not finite"):
        sim.step(bad)
    with pytest.raises(TypeError, match="numeric"):
        sim.step(torch.zeros(2, 6, 2, dtype=torch.bool, device=TORCH_DEVICE))
    with pytest.raises(TypeError, match="numeric"):
        sim.step(torch.zeros(2, 6, 2, dtype=torch.complex64, device=TORCH_DEVICE))
    with pytest.raises(ValueError, match="shape"):
        sim.step(torch.zeros(2, 6, 3, device=TORCH_DEVICE))
    sim.step(torch.zeros(2, 6, 2))  # host actions are moved to the device


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"backend": "jax"}, ValueError, "backend must be one of"),
        ({"backend": 3}, TypeError, "backend must be a string"),
        ({"backend": "numpy", "device": "cuda"}, ValueError, "numpy backend runs on the CPU"),
        ({"backend": "numpy", "dtype": "float32"}, ValueError, "numpy backend computes in float64"),
        ({"backend": "torch", "dtype": "float16"}, ValueError, "dtype must be one of"),
        ({"backend": "torch", "device": "tpu:0"}, ValueError, "device"),
    ],
)
def test_bad_backend_arguments(kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        BatchedODG(ODGConfig(), 2, **kwargs)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error raised without CUDA")
def test_cuda_without_cuda_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="CUDA"):
        BatchedODG(ODGConfig(), 2, backend="torch", device="cuda")


def test_memory_estimate_refuses_impossible_batches_at_once() -> None:
    need = estimate_memory(ODGConfig(), 10**8)
    assert need > 100 * 2**30  # well over what any test machine has
    with pytest.raises(ValueError, match=r"num_worlds=100000000 of a 3v3 game needs about .* GiB"):
        BatchedODG(ODGConfig(), 10**8)


def test_memory_estimate_counts_the_float_dtype(monkeypatch: pytest.MonkeyPatch) -> None:
    """A float64 batch needs the estimate of 8-byte floats on either backend, a float32 one of 4."""
    from odg_env.sim import batched

    b = 50_000
    narrow, wide = estimate_memory(ODGConfig(), b, 4), estimate_memory(ODGConfig(), b, 8)
    assert narrow < wide
    monkeypatch.setattr(batched, "available_memory", lambda backend: (narrow + wide) // 2)
    BatchedODG(ODGConfig(), b, backend="torch", dtype="float32")  # fits
    for kwargs in ({"backend": "torch", "dtype": "float64"}, {}):
        with pytest.raises(ValueError, match="num_worlds=50000 of a 3v3 game needs about"):
            BatchedODG(ODGConfig(), b, **kwargs)


def test_memory_estimate_bounds_the_measured_peak() -> None:
    """The estimate is an upper bound of what a reset and a few steps allocate (tracemalloc)."""
    import tracemalloc

    config = ODGConfig(n_defenders=10, n_attackers=10)
    b = 2048
    tracemalloc.start()
    sim = BatchedODG(config, b)
    sim.reset(seed=0)
    for _ in range(3):
        sim.step(np.zeros((b, config.n_agents, 2)))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    est = estimate_memory(config, b)
    assert peak <= est <= 8 * peak, (peak, est)


_FAULTS = """
import resource, sys
import numpy as np
from odg_env.sim.backend import tune_allocator
tune_allocator()
n = 8 * 2**20  # 64 MiB of float64, above glibc's largest mmap threshold
np.ones(n).sum()  # the first time, the pages are faulted in
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
np.ones(n).sum()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the tuning is glibc's")
def test_tune_allocator_reuses_freed_pages() -> None:
    """A freed 64 MiB buffer is reused by the next allocation once tuned, re-faulted without the tuning."""
    import subprocess

    from odg_env.sim.backend import tune_allocator

    def faults(env: dict[str, str]) -> int:
        run = subprocess.run(
            [sys.executable, "-c", _FAULTS], env={**os.environ, **env}, capture_output=True, text=True
        )
        assert run.returncode == 0, run.stderr
        return int(run.stdout)

    if not tune_allocator():
        pytest.skip("not glibc, or the tuning is switched off by the environment")
    untuned = faults({"ODG_ENV_MALLOC": "default"})
    tuned = faults({})
    assert untuned >= 16, f"the control run re-faulted only {untuned} pages"
    assert tuned * 8 < untuned, f"{tuned} page faults tuned, {untuned} untuned"


@pytest.mark.parametrize("shape", [(5,), (3, 4), (2, 5, 6, 7), (0, 3), (3, 0)])
def test_torch_namespace_any_and_all_are_the_standard_ones(shape: tuple[int, ...]) -> None:
    """The backend's faster ``any``/``all`` (max/min of the bytes) answer as ``array_api_compat.torch``'s,
    for every axis form, keepdims, empty and strided tensors."""
    from array_api_compat import torch as standard

    xp = make_backend("torch").xp
    g = torch.Generator().manual_seed(sum(shape))
    x = torch.rand(*shape, generator=g) > 0.7
    axes: list = [None, 0, -1, (0,), ()] + ([1, (0, 1), (-1, 0)] if len(shape) > 1 else [])
    for a in (x, x.mT if x.ndim > 1 else x.flip(0)):
        for axis in axes:
            for keepdims in (False, True):
                for ours, theirs in ((xp.any, standard.any), (xp.all, standard.all)):
                    got, want = ours(a, axis=axis, keepdims=keepdims), theirs(a, axis=axis, keepdims=keepdims)
                    assert got.dtype == want.dtype == torch.bool
                    assert got.shape == want.shape and torch.equal(got, want), (axis, keepdims)
    # All-true and all-false rows, where max and min of 0/1 bytes decide.
    both = torch.tensor([[True, True], [False, False], [True, False]])
    assert xp.any(both, axis=1).tolist() == [True, False, True]
    assert xp.all(both, axis=1).tolist() == [True, False, False]


@pytest.mark.parametrize("name", ["numpy", "torch"])
def test_logical_and_is_the_standard_one(name: str) -> None:
    """The backends' ``logical_and`` (``&`` of the bytes) answers as ``numpy.logical_and``, for the
    broadcasts the kernels make (a constant ``(..., 1)`` mask against worlds), strided views, 0-d
    operands and empty arrays; non-bool operands get the standard function's answer."""
    be = make_backend(name)
    rng = np.random.default_rng(7)
    from odg_env.sim.backend import BYTES_AND_MIN

    big = BYTES_AND_MIN // 6 + 1  # worlds enough for the bytes' path (small arrays take `&`)
    cases = [
        ((3, 6, 50), (3, 3, 6, 1)),
        ((3, 6, big), (3, 3, 6, 1)),
        ((3, 6, 1), (3, 6, big)),
        ((6, 1), (6, 50)),
        ((6, 1), (6, big)),
        ((4, 5), ()),
        ((BYTES_AND_MIN, 2), ()),
        ((0, 3), (1, 3)),
    ]
    for s1, s2 in cases:
        x1, x2 = rng.random(s1) > 0.4, rng.random(s2) > 0.4
        want = np.logical_and(x1, x2)
        got = be.xp.logical_and(be.asarray(x1, dtype=be.xp.bool), be.asarray(x2, dtype=be.xp.bool))
        assert got.dtype == be.xp.bool and tuple(got.shape) == want.shape
        assert np.array_equal(be.to_numpy(got), want), (s1, s2)
    for x in (rng.random((5, 8)) > 0.5, rng.random((5, 3 * BYTES_AND_MIN)) > 0.5):
        strided = be.asarray(x, dtype=be.xp.bool)[:, ::3]
        assert np.array_equal(be.to_numpy(be.xp.logical_and(strided, strided.T.T)), x[:, ::3])
        other = be.asarray(x[::-1].copy(), dtype=be.xp.bool)[:, ::3]
        assert np.array_equal(be.to_numpy(be.xp.logical_and(strided, other)), x[:, ::3] & x[::-1, ::3])
    ints = be.asarray(np.array([0, 1, 2]), dtype=be.xp.int64)
    assert be.to_numpy(be.xp.logical_and(ints, ints)).tolist() == [False, True, True]
    flags = be.asarray(np.array([True, False]), dtype=be.xp.bool)
    assert be.to_numpy(be.xp.logical_and(flags, True)).tolist() == [True, False]  # a Python bool
    if name == "numpy":  # a numpy bool scalar (what a full reduction returns)
        assert be.xp.logical_and(np.bool_(True), flags).tolist() == [True, False]


def test_torch_nonzero_is_the_standard_one() -> None:
    """The torch CPU backend's ``nonzero`` (numpy's, over the same bytes) gives the standard indices."""
    from array_api_compat import torch as standard

    xp = make_backend("torch").xp
    g = torch.Generator().manual_seed(3)
    for x in (torch.rand(1000, generator=g) > 0.97, torch.zeros(7, dtype=torch.bool),
              torch.rand(3, 4, generator=g) > 0.5, (torch.rand(40, generator=g) > 0.5)[::3]):  # fmt: skip
        got, want = xp.nonzero(x), standard.nonzero(x)
        assert len(got) == len(want) == x.ndim
        for a, b in zip(got, want, strict=True):
            assert a.dtype == b.dtype == torch.int64 and torch.equal(a, b)
        if x.any():  # the indices select exactly the set entries
            assert bool(x[got].all()) and int(x.sum()) == got[0].shape[0]
    # Other dtypes (numpy has no bfloat16) and tensors that need grad take torch's own.
    for x in (
        torch.tensor([0.0, 2.0, 0.0, 1.0], dtype=torch.bfloat16),
        torch.tensor([0.0, 3.0], requires_grad=True),
    ):
        assert [i.tolist() for i in xp.nonzero(x)] == [i.tolist() for i in standard.nonzero(x)]


def test_torch_comparisons_are_the_standard_ones() -> None:
    """The torch namespace's comparisons (numpy's loops over CPU tensors of one dtype) give
    ``array_api_compat.torch``'s bool tensors: broadcasts against a partner table's ``(K, N, 1)``
    constants, 0-d operands, strided views, NaN, infinities, the int64 step counters and int8 outcome
    codes, empty tensors; mixed dtypes and tensors numpy cannot view go to the adapter."""
    from array_api_compat import torch as standard

    xp = make_backend("torch").xp
    g = torch.Generator().manual_seed(5)
    f64 = torch.randn(5, 6, 40, generator=g, dtype=torch.float64)
    f64[0, 0, :4] = torch.tensor([float("nan"), float("inf"), -float("inf"), 0.0], dtype=torch.float64)
    f32 = f64.to(torch.float32)
    pairs = [
        (f64, torch.randn(5, 6, 1, generator=g, dtype=torch.float64)),  # a table's constants
        (f32, torch.randn(5, 6, 1, generator=g)),
        (f64[:, ::2, 1::3], torch.tensor(0.0, dtype=torch.float64)),  # strided, a 0-d literal
        (f32, torch.tensor(float("inf"))),  # "< inf": the empty minimum's marker
        (f64[0, 0], f64[0, 0]),  # NaN is unequal to itself
        (torch.arange(30, dtype=torch.int64), torch.tensor(25, dtype=torch.int64)),  # steps, max_cycles
        (torch.tensor([0, 3, 1, 3], dtype=torch.int8), torch.tensor(3, dtype=torch.int8)),  # codes
        (torch.zeros(0, 6, dtype=torch.float64), torch.zeros(1, 6, dtype=torch.float64)),  # empty
        (f32[:2, :2, :2], f64[:2, :2, :2]),  # float32 against float64: the adapter promotes
        (torch.tensor([0.5, -1.0], requires_grad=True), torch.tensor(0.0)),  # needs grad: torch's own
        (torch.tensor([1.0, 2.0], dtype=torch.bfloat16), torch.tensor(1.5, dtype=torch.bfloat16)),
        (torch.tensor([1.0, -2.0])._neg_view(), torch.tensor(1.5)),  # a lazily negated view
    ]
    pairs += [(torch.arange(-3, 4).to(t), torch.tensor(1, dtype=t)) for t in (torch.int16, torch.int32)]
    pairs += [(torch.arange(6, dtype=torch.uint8), torch.tensor(2, dtype=torch.uint8))]
    names = ("less", "less_equal", "greater", "greater_equal", "equal", "not_equal")
    for x1, x2 in pairs:
        for name in names:
            for a, b in ((x1, x2), (x2, x1)):
                got, want = getattr(xp, name)(a, b), getattr(standard, name)(a, b)
                assert got.dtype == want.dtype == torch.bool and got.shape == want.shape, (name, a.dtype)
                assert torch.equal(got, want), (name, a.dtype, b.dtype)
    assert xp.less(f64[0, 0, 0], f64[0, 0, 1]).shape == ()  # two 0-d operands: a 0-d tensor

    # Which operands numpy computes: CPU tensors of one dtype it can view; the others go to the adapter.
    from odg_env.sim.backend import _numpy_compare

    calls: list[str] = []

    def spy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        calls.append("numpy")
        return np.less(a, b)

    def adapter(a: object, b: object) -> torch.Tensor:
        calls.append("adapter")
        return standard.less(a, b)

    less = _numpy_compare(torch, spy, adapter)
    for x1, x2, who in [
        (f64, f64[:, :, :1], "numpy"),
        (f32[:, ::2], torch.tensor(0.5), "numpy"),
        (torch.arange(3), torch.tensor(1), "numpy"),
        (f32, f64, "adapter"),  # two dtypes
        (f32, 0.5, "adapter"),  # a Python number
        (torch.tensor([0.5], requires_grad=True), torch.tensor(0.0), "adapter"),
        (torch.tensor([1.0])._neg_view(), torch.tensor(0.0), "adapter"),
        (torch.tensor([True]), torch.tensor(False), "adapter"),  # bool: not among the dtypes
    ]:
        calls.clear()
        assert torch.equal(less(x1, x2), standard.less(x1, x2)) and calls == [who], (x1.dtype, calls)


def test_torch_where_take_and_binary_functions_are_the_standard_ones() -> None:
    """The torch namespace's direct ``where``, ``maximum``, ``minimum``, ``logaddexp`` and ``take`` give
    ``array_api_compat.torch``'s results: dtypes, shapes and values, for operands of one dtype (broadcast,
    0-d, strided) and for operands whose dtypes the standard promotes (which go to the adapter).
    ``logaddexp`` of CPU float tensors of one dtype is numpy's (its values may differ from torch's in
    the last place)."""
    from array_api_compat import torch as standard

    xp = make_backend("torch").xp
    g = torch.Generator().manual_seed(11)
    f32 = torch.randn(3, 6, 50, generator=g)
    f64 = torch.randn(3, 6, 50, generator=g, dtype=torch.float64)
    cond = torch.rand(3, 6, 50, generator=g) > 0.5
    pairs = [
        (f32, torch.randn(3, 6, 1, generator=g)),  # one dtype, broadcast
        (f32[:, :, ::2], torch.tensor(-1.5)),  # strided, 0-d of the same dtype
        (f32, torch.tensor(0.25, dtype=torch.float64)),  # a 0-d float64: the standard promotes to it
        (f32[:, :, :1], f64[:, :, :1]),  # float32 against float64
        (torch.arange(6, dtype=torch.int8), torch.tensor(3, dtype=torch.int64)),  # int8 against a 0-d int64
        (torch.tensor(2, dtype=torch.int8), torch.tensor(0, dtype=torch.int8)),  # the outcome codes, 0-d
        (cond[0, 0, :6], ~cond[0, 0, :6]),  # bools
    ]
    for x1, x2 in pairs:
        c = cond[..., : x1.shape[-1]] if x1.ndim == 3 else cond[0, 0, :6]
        calls = [(xp.where, standard.where, (c, x1, x2)), (xp.where, standard.where, (c, x2, x1))]
        calls += [(getattr(xp, n), getattr(standard, n), (x1, x2)) for n in ("maximum", "minimum")]
        if x1.dtype.is_floating_point:
            calls.append((xp.logaddexp, standard.logaddexp, (x1, x2)))
        for ours, theirs, args in calls:
            got, want = ours(*args), theirs(*args)
            assert got.dtype == want.dtype and got.shape == want.shape, (ours, x1.dtype, x2.dtype)
            if ours is xp.logaddexp and x1.dtype == x2.dtype:
                torch.testing.assert_close(got, want)  # (torch's own, to its last places)
                want = torch.from_numpy(np.asarray(np.logaddexp(x1.numpy(), x2.numpy())))
            assert torch.equal(got, want), (ours, x1.dtype, x2.dtype)
    # (torch's own where keeps float32 there: a 0-d tensor does not promote a tensor of its kind.)
    half = torch.tensor(0.5, dtype=torch.float64)
    assert torch.where(cond, f32, half).dtype == torch.float32
    assert xp.where(cond, f32, half).dtype == torch.float64
    # take: the kernels' forms (a partner table along an axis, nonzero's indices of a 1-D array).
    table = torch.tensor([2, 0, 0, 5, 1])
    for x, axis in ((f32, 1), (f32, 2), (f32[:, :, ::3], 2), (f64[0, 0], None), (f64[0, 0], 0)):
        got, want = xp.take(x, table, axis=axis), standard.take(x, table, axis=axis)
        assert got.dtype == want.dtype and torch.equal(got, want), axis
    with pytest.raises(ValueError, match="axis"):
        xp.take(f32, table)
    with pytest.raises(IndexError):  # a negative index is refused, never read as some other element
        xp.take(f64[0, 0], torch.tensor([0, -1]))


def test_sum_at_adds_each_bin_in_order_on_both_backends() -> None:
    """``Backend.sum_at`` adds each bin's values from 0, one after the other in the order they come (the
    order ``ordered_sum`` adds a pair's terms), on numpy (float64 and float32) and on torch."""
    rng = np.random.default_rng(8)
    indices = rng.integers(0, 40, size=500)
    indices[indices == 7] = 8  # bin 7 gets no value
    values = rng.normal(size=500) * 10.0 ** rng.integers(-8, 8, size=500)  # (order matters to the bits)
    for dtype in (np.float64, np.float32):
        v = values.astype(dtype)
        want = [dtype(0)] * 41
        for i, x in zip(indices, v, strict=True):
            want[i] = dtype(want[i] + x)
        got = make_backend("numpy").sum_at(indices, v, 41)
        assert got.dtype == dtype and got.tolist() == [float(w) for w in want]
        assert got[7] == 0 and got[40] == 0
        be = make_backend("torch", TORCH_DEVICE, dtype.__name__)
        tensor = be.sum_at(be.asarray(indices, dtype=torch.int64), be.asarray(v, dtype=be.float_dtype), 41)
        if torch.device(TORCH_DEVICE).type == "cpu":  # (a GPU adds with atomics, in any order)
            assert host(tensor).tolist() == got.tolist()
        else:  # within the rounding of any order of the bin's terms
            scale = np.bincount(indices, weights=np.abs(values), minlength=41)
            assert (np.abs(host(tensor) - got) <= 64 * np.finfo(dtype).eps * scale).all()


def test_take_pairs_is_take_along_axis_one() -> None:
    """The observations' gather gives numpy's ``take(a, indices, axis=1)`` on both backends."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(7, 18, 2)).astype(np.float32)
    indices = rng.integers(0, 18, size=42)
    want = a.take(indices, axis=1)
    assert np.array_equal(make_backend("numpy").take_pairs(a, indices), want)
    be = make_backend("torch", TORCH_DEVICE)
    got = be.take_pairs(be.asarray(a, dtype=torch.float32), be.asarray(indices, dtype=torch.int64))
    assert got.shape == (7, 42, 2) and np.array_equal(host(got), want)


def test_numpy_cpu_dispatch_names_the_targets_this_cpu_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """``numpy_cpu_dispatch`` names every target numpy dispatches to that this CPU supports (numpy's own
    tables), in numpy's order, and ``"unknown"`` for a numpy without those tables."""
    from numpy._core import _multiarray_umath as umath

    from odg_env.sim.backend import numpy_cpu_dispatch

    names = numpy_cpu_dispatch().split()
    supported = {t for t in umath.__cpu_dispatch__ if umath.__cpu_features__.get(t)}
    assert set(names) == supported and len(names) == len(supported)
    assert names == sorted(names, key=list(umath.__cpu_dispatch__).index)
    monkeypatch.delattr(umath, "__cpu_dispatch__")
    assert numpy_cpu_dispatch() == "unknown"
