"""The scripts of ``examples/`` run as a researcher would run them (small step counts).

Each script is loaded from its file and its ``main(argv)`` called in this process (the libraries are
imported once for all), as ``python examples/NAME.py ARGS`` would.
"""

from __future__ import annotations

import runpy
from pathlib import Path
from typing import Any

import pytest

import odg_env

ROOT = Path(__file__).resolve().parents[1]


def run_example(name: str, *args: str) -> Any:
    """``main(args)`` of ``examples/name``, loaded as a script."""
    namespace = runpy.run_path(str(ROOT / "examples" / name), run_name="odg_example")
    return namespace["main"](list(args))


def test_sb3_supersuit_ppo_example(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    returns = run_example("sb3_supersuit_ppo.py", "--steps", "256", "--games", "1", "--copies", "2")
    out = capsys.readouterr().out
    assert "Starting training on odg_v0_fixed_roster." in out
    names = odg_env.parallel_env().possible_agents
    assert list(returns) == names
    assert [line.split()[0] for line in out.splitlines() if "mean return" in line] == names
