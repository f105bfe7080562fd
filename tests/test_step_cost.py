"""``benchmarks/step_cost.py``: the MPE2 target and the odg/MPE2 ratio the speed goal is read from."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def step_cost(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.syspath_prepend(str(BENCH))  # step_cost imports bench_env from beside it
    import step_cost

    return step_cost


def test_mpe2_target_counts_calls_and_prints_the_ratio(
    step_cost: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("mpe2")
    out = tmp_path / "cost.json"
    argv = ["--target", "parallel", "mpe2", "--worlds", "1", "--measure", "calls", "--steps", "30"]
    assert step_cost.main([*argv, "--warmup", "2", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    odg, mpe, ratio = rows
    assert (odg["target"], mpe["target"], ratio["ratio"]) == ("parallel", "mpe2", "parallel/mpe2")
    # MPE2's step is pure Python over per-agent objects: many more calls than one batched step.
    assert mpe["py_calls"] > odg["py_calls"] > 0
    assert ratio["py_calls"] == pytest.approx(odg["py_calls"] / mpe["py_calls"])
    assert ratio["c_calls"] == pytest.approx(odg["c_calls"] / mpe["c_calls"])
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert printed == rows


def test_one_world_targets_refuse_other_batch_sizes(
    step_cost: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as err:
        step_cost.main(["--target", "mpe2", "--worlds", "4096"])
    assert err.value.code == 2
    assert "--worlds 1, not [4096]" in capsys.readouterr().err


def test_core_rows_have_no_ratio_without_mpe2(step_cost: Any, capsys: pytest.CaptureFixture[str]) -> None:
    assert step_cost.main(["--worlds", "2", "--measure", "calls", "--steps", "5", "--warmup", "1"]) == 0
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r.get("target") for r in printed] == ["core"]
    assert printed[0]["worlds"] == 2 and printed[0]["py_calls"] > 0


def test_ab_commits_compares_two_checkouts_in_fresh_processes(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """``benchmarks/ab_commits.py``: each pair runs both checkouts; a checkout must hold odg_env."""
    monkeypatch.syspath_prepend(str(BENCH))
    import ab_commits

    root = BENCH.parent
    argv = ["--old", str(root), "--new", str(root), "--loop", "core", "--worlds", "8"]
    assert ab_commits.main([*argv, "--pairs", "2", "--seconds", "0.05"]) == 0
    lines = capsys.readouterr().out.splitlines()
    pairs = [line for line in lines if line.startswith("pair ")]
    assert len(pairs) == 2 and lines[-1].startswith("median new/old")
    ratios = [float(line.rsplit(" ", 1)[1]) for line in pairs]
    assert all(r > 0 for r in ratios)
    # The torch backend's core loop, in the dtype and with the threads asked for.
    torch_argv = [*argv, "--backend", "torch", "--dtype", "float32", "--torch-threads", "1"]
    assert ab_commits.main([*torch_argv, "--pairs", "1", "--seconds", "0.05"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("loop core (torch float32, 1 thread(s)), B=8")
    assert float(lines[1].rsplit(" ", 1)[1]) > 0
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    try:
        assert ab_commits.child("core", 4, 0.05, "torch", "float64", 1) > 0
    finally:
        torch.set_num_threads(threads)  # (the child's setting, made in this process)
    with pytest.raises(SystemExit):
        ab_commits.main(["--old", str(tmp_path)])
    assert "is not an odg_env checkout" in capsys.readouterr().err
    for bad, message in (
        (["--torch-threads", "0"], "--torch-threads must be at least 1, got 0"),
        (["--loop", "sharded", "--backend", "torch"], "apply to the core loop only, not 'sharded'"),
        (["--dtype", "float32"], "the numpy backend computes in float64, got --dtype float32"),
    ):
        with pytest.raises(SystemExit):
            ab_commits.main([*argv, *bad])
        assert message in capsys.readouterr().err, bad
    # A checkout whose odg_env fails in the child: its error is shown, not just an exit status.
    broken = tmp_path / "broken"
    (broken / "odg_env").mkdir(parents=True)
    (broken / "odg_env" / "__init__.py").write_text("raise ImportError('this odg_env is broken')\n")
    with pytest.raises(RuntimeError, match="this odg_env is broken"):
        ab_commits.main(["--old", str(broken), "--new", str(root), "--worlds", "8", "--pairs", "1"])
