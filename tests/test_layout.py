"""The package layout: the deprecated old module paths, and where the game's documentation lives."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import odg_env
from odg_env._moved import MOVED

ROOT = Path(__file__).resolve().parents[1]

#: Old module -> (a name it exported, the module that defines that name now).
MOVED_NAMES: dict[str, tuple[str, str]] = {
    "gym_env": ("ODGTeamEnv", "odg_env.envs.team"),
    "vector_env": ("ODGTeamVectorEnv", "odg_env.envs.team_vector"),
    "fixed_roster": ("FixedRosterParallelEnv", "odg_env.envs.fixed_roster"),
    "registration": ("register_envs", "odg_env.envs.registration"),
    "policy": ("check_policy_output", "odg_env.eval.policy"),
    "policies": ("make_policy", "odg_env.eval.scripted"),
    "evaluation": ("bootstrap_ci", "odg_env.eval.stats"),
    "rendering": ("Renderer", "odg_env.render.renderer"),
    "gif": ("save_episode_gif", "odg_env.render.gif"),
    "core": ("BatchedODG", "odg_env.sim.batched"),
    "rules": ("OUTCOMES", "odg_env.sim.state"),
    "world": ("WorldView", "odg_env.sim.world"),
    "spawn": ("spawn", "odg_env.sim.spawn"),
    "observations": ("observation_order", "odg_env.sim.state"),
}


def fresh_import(name: str, monkeypatch: pytest.MonkeyPatch) -> object:
    """Import ``odg_env.<name>`` as if for the first time (a shim warns once per process)."""
    monkeypatch.delitem(sys.modules, f"odg_env.{name}", raising=False)
    monkeypatch.delattr(odg_env, name, raising=False)
    return importlib.import_module(f"odg_env.{name}")


def test_every_moved_module_has_a_shim_entry() -> None:
    assert set(MOVED_NAMES) == set(MOVED)


@pytest.mark.parametrize("old", sorted(MOVED_NAMES))
def test_old_module_path_warns_and_re_exports_the_same_objects(
    old: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    name, new = MOVED_NAMES[old]
    with pytest.warns(DeprecationWarning, match=rf"odg_env\.{old} is deprecated.*{re.escape(new)}"):
        shim = fresh_import(old, monkeypatch)
    assert getattr(shim, name) is getattr(importlib.import_module(new), name)
    for exported in shim.__all__:  # type: ignore[attr-defined]
        assert getattr(shim, exported) is not None


def test_attribute_access_to_an_old_module_warns_at_the_callers_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delitem(sys.modules, "odg_env.policies", raising=False)
    monkeypatch.delattr(odg_env, "policies", raising=False)
    with pytest.warns(DeprecationWarning, match="odg_env.eval.scripted") as record:
        make = odg_env.policies.make_policy
    assert make is odg_env.make_policy
    assert [Path(w.filename).name for w in record] == ["test_layout.py"]
    with pytest.raises(AttributeError, match="no_such_thing"):
        _ = odg_env.no_such_thing


def test_fixed_roster_stays_callable_after_its_shim_is_imported(monkeypatch: pytest.MonkeyPatch) -> None:
    """Importing the shim rebinds ``odg_env.fixed_roster`` to the module, which therefore wraps envs too."""
    with pytest.warns(DeprecationWarning):
        shim = fresh_import("fixed_roster", monkeypatch)
    assert odg_env.fixed_roster is shim
    wrapped = odg_env.fixed_roster(odg_env.parallel_env(preset="3v4"))
    assert isinstance(wrapped, odg_env.FixedRosterParallelEnv)
    obs, _ = wrapped.reset(seed=0)
    assert set(obs) == set(wrapped.possible_agents) and len(obs) == 7


def test_nothing_in_the_repository_imports_an_old_module_path() -> None:
    old = {f"odg_env.{name}" for name in MOVED}
    offenders = []
    for package in ("odg_env", "baselines", "benchmarks", "fa_maddpg", "tests"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if path.parent.name == "odg_env" and path.stem in MOVED:
                continue  # the shims themselves
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.ImportFrom) and node.module:
                    names = {node.module} | {f"{node.module}.{a.name}" for a in node.names}
                elif isinstance(node, ast.Import):
                    names = {a.name for a in node.names}
                else:
                    continue
                if names & old:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert offenders == []


def test_the_public_api_is_unchanged() -> None:
    assert callable(odg_env.env) and callable(odg_env.raw_env) and callable(odg_env.parallel_env)
    assert odg_env.odg_v0.parallel_env is odg_env.parallel_env
    env = odg_env.env(preset="3v3")
    env.reset(seed=0)
    assert env.agent_selection == "defender_0"
    assert odg_env.ODGTeamEnv.__module__ == "odg_env.envs.team"
    assert odg_env.ODGTeamVectorEnv.__module__ == "odg_env.envs.team_vector"
    assert odg_env.BatchedODG(odg_env.ODGConfig(), 2).reset(seed=0).shape == (2, 6, 14)
    assert np.isfinite(
        odg_env.make_policy("scripted", odg_env.ODGConfig(), "defender").act(
            odg_env.BatchedODG(odg_env.ODGConfig(), 1).reset(seed=0)[:, :3]
        )
    ).all()


def test_the_game_documentation_is_the_parallel_module_docstring_and_help_of_env() -> None:
    from odg_env.envs import parallel

    doc = parallel.__doc__
    assert doc is not None and "# ODG: the crash-tolerant multi-agent offensive-defensive game" in doc
    for section in ("### Observation space", "### Rewards", "### Episode end", "### Arguments"):
        assert section in doc
    assert odg_env.env.__doc__ is not None and doc in odg_env.env.__doc__
    assert odg_env.env.__doc__.startswith("The ODG as a PettingZoo AEC env")


def test_the_readme_documentation_command_shows_the_game() -> None:
    readme = (ROOT / "README.md").read_text()
    command = "python -m pydoc odg_env.envs.parallel"
    assert f"`{command}`" in readme
    out = subprocess.run(
        [sys.executable, "-m", "pydoc", "odg_env.envs.parallel"],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    ).stdout
    assert "ODG: the crash-tolerant multi-agent offensive-defensive game" in out
    assert "### Episode end" in out and "max_cycles" in out
