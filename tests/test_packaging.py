"""Packaging: what the wheel installs, and one clear error line for a missing extra.

The missing-extra tests run a fresh interpreter in which ``sys.modules[name] = None`` makes
``import name`` raise ``ModuleNotFoundError``, as it does where the extra is not installed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib")  # Python 3.11+
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def run_python(code: str, hidden: tuple[str, ...]) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a fresh interpreter (from the repository root) in which ``hidden`` cannot be imported."""
    prelude = "import sys\n" + "".join(f"sys.modules[{name!r}] = None\n" for name in hidden)
    return subprocess.run(
        [sys.executable, "-c", prelude + code], capture_output=True, text=True, timeout=120, cwd=ROOT
    )


def run_cli(module: str, args: list[str], hidden: tuple[str, ...]) -> subprocess.CompletedProcess[str]:
    """``python -m module args`` without the ``hidden`` modules."""
    code = f"import runpy\nsys.argv = [{module!r}, *{args!r}]\nrunpy.run_module({module!r}, run_name='__main__')\n"
    return run_python(code, hidden)


IMPORT_ERROR = """
import json
try:
    import {module}
except ModuleNotFoundError as err:
    print(json.dumps({{"message": str(err), "name": err.name, "context_suppressed": err.__suppress_context__,
                      "cause": repr(err.__cause__)}}))
else:
    print(json.dumps(None))
"""


# ---------------------------------------------------------------- what the wheel installs


def package_folders(folder: Path) -> set[str]:
    """Dotted names of ``folder`` and every package (folder with ``__init__.py``) below it."""
    return {
        ".".join(init.parent.relative_to(folder.parent).parts)
        for init in folder.rglob("__init__.py")
        if "__pycache__" not in init.parts
    }


def test_the_package_list_names_every_package_folder_and_no_baselines_module() -> None:
    setuptools = PYPROJECT["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    assert package_folders(ROOT / "odg_env") | package_folders(ROOT / "fa_maddpg") <= listed
    assert setuptools["package-dir"] == {"odg_baselines": "baselines"}
    assert {p for p in listed if p.startswith("odg_baselines")} == {
        "odg_baselines" + name.removeprefix("baselines") for name in package_folders(ROOT / "baselines")
    }
    assert all(p.split(".")[0] in {"odg_env", "fa_maddpg", "odg_baselines"} for p in listed)
    for package, data in setuptools["package-data"].items():
        folder = ROOT / setuptools["package-dir"].get(package, package.replace(".", "/"))
        # a name is a file or a glob (the shipped opponents' weights) that matches at least one file
        assert all((folder / name).is_file() or any(folder.glob(name)) for name in data), package


def test_console_scripts_point_at_functions_that_exist() -> None:
    scripts = PYPROJECT["project"]["scripts"]
    assert set(scripts) == {"odg-env", "fa-maddpg", "odg-baselines"}
    for target in scripts.values():
        module, _, attr = target.partition(":")
        folder = "baselines" if module.split(".")[0] == "odg_baselines" else module.split(".")[0]
        path = ROOT / folder / ("/".join(module.split(".")[1:]) + ".py")
        assert f"def {attr}(" in path.read_text(), target


def test_project_metadata_names_the_license_and_the_urls() -> None:
    project = PYPROJECT["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert {"Homepage", "Repository", "Issues", "Changelog", "Documentation", "Paper"} <= set(project["urls"])


# ---------------------------------------------------------------- missing extras


def test_fa_maddpg_help_works_without_the_train_extra() -> None:
    res = run_cli("fa_maddpg.cli", ["--help"], hidden=("torch", "tqdm", "matplotlib"))
    assert res.returncode == 0, res.stderr
    assert "usage: fa-maddpg" in res.stdout and 'pip install "odg-env[train]"' in res.stdout


@pytest.mark.parametrize(
    ("args", "hidden", "missing"),
    [
        (["train", "--episodes", "1"], ("torch",), "torch"),
        (["evaluate", "runs/none"], ("torch",), "torch"),
        (["reproduce", "--out", "runs/none"], ("torch",), "torch"),
        (["train", "--episodes", "1"], ("tqdm",), "tqdm"),
        (["plot", "runs/none"], ("matplotlib",), "matplotlib"),
    ],
)
def test_fa_maddpg_commands_without_the_train_extra_print_one_error_line(
    args: list[str], hidden: tuple[str, ...], missing: str
) -> None:
    res = run_cli("fa_maddpg.cli", args, hidden)
    assert res.returncode == 2
    assert res.stdout == ""
    assert res.stderr == (
        f"fa-maddpg: error: fa_maddpg needs the train extra ({missing} is not installed): "
        'pip install "odg-env[train]"\n'
    )


TRAIN_EXTRA = ("fa_maddpg", "train")
BASELINES_EXTRA = ("odg_baselines", "baselines")


@pytest.mark.parametrize(
    ("module", "hidden", "missing", "extra"),
    [
        ("fa_maddpg.train", ("torch",), "torch", TRAIN_EXTRA),
        ("fa_maddpg.policy", ("torch",), "torch", TRAIN_EXTRA),
        ("fa_maddpg.common.checkpoint", ("torch",), "torch", TRAIN_EXTRA),
        ("fa_maddpg.common.plots", ("matplotlib",), "matplotlib", TRAIN_EXTRA),
        ("odg_baselines.sb3_ippo", ("stable_baselines3",), "stable_baselines3", BASELINES_EXTRA),
        ("odg_baselines.team_env", ("stable_baselines3",), "stable_baselines3", BASELINES_EXTRA),
        ("odg_baselines.sb3_ippo", ("supersuit",), "supersuit", BASELINES_EXTRA),
        ("odg_baselines.team_env", ("torch",), "torch", BASELINES_EXTRA),
    ],
)
def test_importing_without_the_extra_names_the_extra(
    module: str, hidden: tuple[str, ...], missing: str, extra: tuple[str, str]
) -> None:
    package, name = extra
    res = run_python(IMPORT_ERROR.format(module=module), hidden)
    assert res.returncode == 0, res.stderr
    err = json.loads(res.stdout)
    assert err == {
        "message": f"{package} needs the {name} extra ({missing} is not installed): "
        f'pip install "odg-env[{name}]"',
        "name": missing,
        "context_suppressed": True,
        "cause": "None",
    }


def test_the_train_extra_is_not_needed_to_import_the_machinery_and_the_cli() -> None:
    code = "import fa_maddpg.cli, fa_maddpg.common, fa_maddpg.config\nprint('ok')"
    res = run_python(code, hidden=("torch", "tqdm", "matplotlib"))
    assert (res.returncode, res.stdout) == (0, "ok\n"), res.stderr


@pytest.mark.parametrize("args", [["--help"], ["--team", "attacker", "--timesteps", "10"]])
def test_the_baselines_command_without_its_extra_prints_one_error_line(args: list[str]) -> None:
    res = run_cli("odg_baselines", args, hidden=("stable_baselines3",))
    assert res.returncode == 2
    assert res.stdout == ""
    assert res.stderr == (
        "odg-baselines: error: odg_baselines needs the baselines extra (stable_baselines3 is not installed): "
        'pip install "odg-env[baselines]"\n'
    )


def test_an_unrelated_missing_module_is_not_blamed_on_an_extra() -> None:
    code = (
        "from odg_env._extras import raise_missing_extra\n"
        "try:\n"
        "    import no_such_module_odg\n"
        "except ModuleNotFoundError as err:\n"
        "    raise_missing_extra(err, 'train', 'fa_maddpg')\n"
    )
    res = run_python(code, hidden=())
    assert res.returncode == 1
    assert res.stderr.splitlines()[-1] == "ModuleNotFoundError: No module named 'no_such_module_odg'"
