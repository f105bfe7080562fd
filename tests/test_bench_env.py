"""``benchmarks/bench_env.py``: the JaxMARL pairs and the goal line read from them."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench_env(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.syspath_prepend(str(BENCH))
    import bench_env

    return bench_env


def _goal(goals: list[dict[str, Any]], starts: str) -> dict[str, Any]:
    (found,) = [g for g in goals if g["goal"].startswith(starts)]
    return found


def test_the_pairs_goal_is_the_median_of_the_measured_pairs(bench_env: Any) -> None:
    pairs = [
        {"num_worlds": 4096, "numpy": 3.0, "jaxmarl": 1.0, "ratio": 3.0},
        {"num_worlds": 4096, "numpy": 1.0, "jaxmarl": 1.0, "ratio": 1.0},
        {"num_worlds": 4096, "numpy": 2.5, "jaxmarl": 1.0, "ratio": 2.5},
        {"num_worlds": 4096, "error": "RuntimeError: bench_jaxmarl.py exited with 1: boom"},
    ]
    name = "numpy B=4096 / JaxMARL B=4096, median of the alternating pairs"
    line = _goal(bench_env.goals([], pairs), name)
    assert (line["value"], line["count"], line["met"]) == (2.5, 3, True)
    line = _goal(bench_env.goals([], pairs[1:2]), name)
    assert (line["value"], line["met"]) == (1.0, False)
    line = _goal(bench_env.goals([], None), name)
    assert (line["value"], line["count"], line["met"]) == (None, 0, None)


def test_a_failing_jaxmarl_ends_the_pairs_with_its_error(bench_env: Any, tmp_path: Path) -> None:
    # An interpreter that fails at once, with a message on stderr, stands for a broken JaxMARL
    # environment; the first pair runs numpy first (a real, short core row), then JaxMARL fails.
    broken = tmp_path / "python"
    broken.write_text("#!/bin/sh\necho 'jax is broken' >&2\nexit 3\n")
    broken.chmod(0o755)
    out = bench_env.jaxmarl_pairs(str(broken), 32, 3, 1, 0.05)
    assert out == [{"num_worlds": 32, "error": "RuntimeError: bench_jaxmarl.py exited with 3: jax is broken"}]


def test_the_torch_goals_read_the_one_thread_and_every_core_rows(bench_env: Any) -> None:
    row = bench_env.Row
    rows = [
        row("batched core", "odg_env BatchedODG 3v3, numpy", 65536, 6, 100.0),
        row("torch backend", "odg_env BatchedODG 3v3, torch cpu float32, 1 thread", 65536, 6, 90.0),
        row("both cores", "odg_env BatchedODG 3v3, torch cpu float32, 2 threads", 8192, 6, 999.0),
        row("both cores", "odg_env BatchedODG 3v3, torch cpu float32, 2 threads", 65536, 6, 150.0),
    ]
    goals = bench_env.goals(rows)
    one = _goal(goals, "torch float32 1 thread / numpy at B=65536")
    assert (one["value"], one["met"]) == (0.9, False)
    every = _goal(goals, "torch float32 on every core's threads / numpy at B=65536")
    assert (every["value"], every["met"]) == (1.5, True)
    # No float64 rows: both of its lines say so rather than guess.
    assert _goal(goals, "torch float64 1 thread")["value"] is None
    assert _goal(goals, "torch float64 on every core's threads")["met"] is None


def test_torch_vs_numpy_in_one_process_times_every_contender_each_round(
    bench_env: Any, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    torch = pytest.importorskip("torch")
    import torch_vs_numpy

    threads = torch.get_num_threads()
    torch.set_num_threads(2)  # (other tests leave 1: the restore must show)
    try:
        rounds = torch_vs_numpy.same_process(16, 3, 0.02, threads=1)  # the real loops, briefly
        assert torch.get_num_threads() == 2  # the caller's thread count is back
    finally:
        torch.set_num_threads(threads)
    assert len(rounds) == 3
    for rates in rounds:
        assert list(rates) == list(torch_vs_numpy.CONTENDERS)
        assert all(rate > 0 for rate in rates.values())

    # The turns alternate, and the summary is the median and the count of the rounds' ratios: loops that
    # report set rates, in the order they are timed.
    given = {
        "numpy": [100.0] * 3,
        "torch float32": [150.0, 90.0, 120.0],
        "torch float64": [80.0, 110.0, 70.0],
    }
    timed: list[str] = []

    def core_loop(config: Any, worlds: int, seed: int, backend: str, dtype: str | None, device: Any) -> Any:
        def run(k: int) -> int:
            return k * worlds

        run.name = "numpy" if backend == "numpy" else f"torch {dtype}"  # type: ignore[attr-defined]
        return run

    def fake_timed(run: Any, k: int, repeats: int) -> tuple[list[float], float]:
        timed.append(run.name)
        return [given[run.name][timed.count(run.name) - 1]], 1.0

    monkeypatch.setattr(bench_env, "core_loop", core_loop)
    monkeypatch.setattr(bench_env, "timed", fake_timed)
    assert torch_vs_numpy.main(["--worlds", "16", "--pairs", "3", "--seconds", "0.02", "--same-process"]) == 0
    order = list(torch_vs_numpy.CONTENDERS)
    assert timed == order + order[::-1] + order
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines[:3]] == ["round 1", "round 2", "round 3"]
    assert lines[1].endswith("float32/numpy 0.900")
    assert lines[3] == (
        "B=16, torch on 1 thread(s), one process: median float32/numpy 1.200 (min 0.900, above 1 in 2 of 3), "
        "float64/numpy 0.800 (above 1 in 1)"
    )
    for bad in (["--pairs", "0"], ["--worlds", "0"], ["--seconds", "0"]):
        with pytest.raises(SystemExit) as err:
            torch_vs_numpy.main(bad)
        assert err.value.code == 2


def test_torch_vs_numpy_in_fresh_processes_gives_one_ratio_a_pair(
    bench_env: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("torch")
    import torch_vs_numpy

    assert torch_vs_numpy.main(["--worlds", "16", "--pairs", "1", "--seconds", "0.02"]) == 0
    pair, summary = capsys.readouterr().out.splitlines()
    rates = {
        name: float(rate.replace(",", ""))
        for name, rate in re.findall(r"(numpy|float32|float64) ([\d,]+)", pair.split("  float32/numpy")[0])
    }
    assert pair.startswith("pair 1: numpy ") and list(rates) == ["numpy", "float32", "float64"]
    assert all(rate > 0 for rate in rates.values())
    ratio = float(pair.rsplit(" ", 1)[1])  # the printed float32/numpy ratio, of the printed rates
    assert ratio == pytest.approx(rates["float32"] / rates["numpy"], abs=6e-4)  # (printed to 3 places)
    assert summary.startswith(
        f"B=16, torch on 1 thread(s), fresh processes: median float32/numpy {ratio:.3f} "
    )
