"""Bad input gets a clear error everywhere; plug-ins run only what the user named.

The property-based fuzz draws configs, seeds, actions and command lines, hostile values included
(NaN, infinities, huge and tiny floats, huge ints, bools, strings, lists, ``None``, numpy scalars), and
asserts that every entry point either works, with finite outputs, or refuses with a ``ValueError`` or
``TypeError`` (one ``odg-env: error: ...`` line and exit status 2 on the command line). The default
suite runs a few hundred inputs; ``pytest -m slow`` runs thousands more, on the torch float32 backend
too. The ``fa-maddpg`` command lines are fuzzed with cheap inputs only (whatever may succeed trains one
episode).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import odg_env
from odg_env import BatchedODG, ODGConfig
from odg_env.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
CLEAR = (ValueError, TypeError)
FAST = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
SLOW = settings(max_examples=1500, deadline=None, suppress_health_check=list(HealthCheck))

# ---------------------------------------------------------------- hostile values
hostile_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e-300, 1e-39, 1e39, 1e300, 1.7e308, -1e308, math.nan, math.inf]),
)
hostile_scalars = st.one_of(
    hostile_floats,
    st.integers(-(2**70), 2**70),
    st.sampled_from([10**400, -1, 0, 1, 2, 3]),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.sampled_from(["3v3", "freeze", "continue", "defender-attacker", 1j]),
    st.builds(np.float32, st.floats(-1e6, 1e6, width=32)),
    st.builds(np.int64, st.integers(-(2**40), 2**40)),
)
hostile_values = st.one_of(
    hostile_scalars,
    st.lists(hostile_scalars, max_size=3),
    st.tuples(hostile_scalars, hostile_scalars),
)
FIELDS = [
    "n_defenders", "n_attackers", "max_cycles", "crash_mode", "crash_pairs", "agent_radius",
    "target_radius", "mass", "max_force", "max_speed", "dt", "damping", "contact_force",
    "contact_margin", "target_collides", "target_position", "random_target", "canvas", "sentinel",
    "alive_flags", "shared_defender_reward", "target_hit_reward", "intercept_penalty",
    "defender_target_penalty", "defender_collision_penalty", "preset", "frameskip",
]  # fmt: skip
#: Plausible values near (and beyond) the documented ranges, so that valid extreme configs are drawn.
plausible = {
    "n_defenders": st.integers(-2, 8),
    "n_attackers": st.integers(-2, 8),
    "max_cycles": st.sampled_from([0, 1, 3, 10**6, 10**6 + 1]),
    "agent_radius": st.sampled_from([1e-4, 1e-3, 0.05, 0.3, 1e3]),
    "target_radius": st.sampled_from([1e-4, 0.1, 1e3]),
    "canvas": st.sampled_from([1e-3, 1.0, 10.0, 1e4]),
    "mass": st.sampled_from([1e-3, 1.0, 1e3]),
    "max_force": st.sampled_from([1e-6, 3.0, 1e4]),
    "max_speed": st.sampled_from([1e-6, 1.0, 1e4]),
    "dt": st.sampled_from([1e-4, 0.1, 10.0]),
    "damping": st.sampled_from([0.0, 0.25, 0.999999]),
    "contact_force": st.sampled_from([1e-6, 100.0, 1e6]),
    "contact_margin": st.sampled_from([1e-6, 1e-3, 1e2]),
    "target_position": st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)),
    "sentinel": st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)),
    "target_hit_reward": st.floats(-1e6, 1e6),
    "defender_collision_penalty": st.floats(-1e6, 1e6),
    "crash_mode": st.sampled_from(["freeze", "continue"]),
    "random_target": st.booleans(),
    "alive_flags": st.booleans(),
}
config_kwargs = st.dictionaries(
    st.sampled_from(FIELDS),
    hostile_values,
    max_size=3,
) | st.fixed_dictionaries({}, optional={k: v for k, v in plausible.items()})


# ---------------------------------------------------------------- the checks (a category per input)
def _finite(*arrays: Any) -> bool:
    return all(np.isfinite(np.asarray(a, dtype=np.float64)).all() for a in arrays)


def check_config(kwargs: dict[str, Any], backend: str = "numpy") -> str:
    """``"ok"``, ``"clear"`` (a ValueError/TypeError), or ``"non-finite"`` after a few steps."""
    try:
        config = ODGConfig.from_kwargs(**kwargs)
    except CLEAR:
        return "clear"
    if config.n_agents > 40:
        return "ok"  # valid, but too slow to step in a fuzz
    extra = {"backend": "torch", "dtype": "float32"} if backend == "torch" else {}
    sim = BatchedODG(config, 3, **extra)
    obs = sim.reset(seed=0)
    rng = np.random.default_rng(0)
    ok = _finite(sim.backend.to_numpy(obs) if backend == "torch" else obs)
    for _ in range(6):
        actions = rng.uniform(-1.5, 1.5, (3, config.n_agents, 2))
        out = sim.step(actions if backend == "numpy" else sim.backend.asarray(actions))
        arrays = [out.obs, out.rewards, sim.state()]
        if backend == "torch":
            arrays = [sim.backend.to_numpy(a) for a in arrays]
        ok = ok and _finite(*arrays)
        sim.reset(mask=np.asarray(sim.done))
    return "ok" if ok else "non-finite"


seeds = st.one_of(
    st.none(),
    st.integers(-(2**70), 2**70),
    hostile_floats,
    st.booleans(),
    st.text(max_size=3),
    st.lists(st.integers(0, 5), max_size=3),
    st.tuples(st.integers(0, 5)),
    st.builds(np.int64, st.integers(0, 2**40)),
    st.builds(np.uint8, st.integers(0, 255)),
)
agent_actions = st.one_of(
    st.tuples(st.floats(-3, 3), st.floats(-3, 3)),
    st.tuples(hostile_scalars, hostile_scalars),
    hostile_scalars,
    st.lists(st.floats(-2, 2), max_size=4),
    st.sampled_from(
        [np.array([True, False]), np.array([1j, 0]), np.array([0, 1], dtype=object), np.array(["a", "b"])]
    ),
)
ENVS = ["parallel", "aec", "team", "vector"]


def _make(api: str) -> Any:
    if api == "parallel":
        return odg_env.parallel_env()
    if api == "aec":
        return odg_env.env()
    if api == "team":
        return odg_env.ODGTeamEnv()
    return odg_env.ODGTeamVectorEnv(2)


def check_seed(api: str, seed: Any) -> str:
    env = _make(api)
    try:
        env.reset(seed=seed)
    except CLEAR:
        return "clear"
    if api == "vector" or seed is None:
        return "ok"
    # A one-world env takes ints only: a sequence, a float or a bool must not pass.
    plain = isinstance(seed, int | np.integer) and not isinstance(seed, bool | np.bool_)
    return "ok" if plain else "accepted"


def check_actions(api: str, actions: list[Any], steps: int = 3) -> str:
    """Step an env with these per-agent actions (cycled); a category as above."""
    env = _make(api)
    env.reset(seed=1)
    try:
        for k in range(steps):
            if api == "parallel":
                if not env.agents:
                    break
                acts = {a: actions[(i + k) % len(actions)] for i, a in enumerate(env.agents)}
                obs, rew, *_ = env.step(acts)
                values = [*obs.values(), list(rew.values())]
            elif api == "aec":
                for i in range(6):
                    agent = env.agent_selection
                    done = env.terminations[agent] or env.truncations[agent]
                    env.step(None if done else actions[(i + k) % len(actions)])
                values = [env.last()[0], env.last()[1]]
            else:
                shape = (3, 2) if api == "team" else (2, 3, 2)
                flat = [actions[(i + k) % len(actions)] for i in range(int(np.prod(shape[:-1])))]
                arr = np.empty(shape[:-1], dtype=object)
                for i, v in enumerate(flat):
                    arr.flat[i] = v
                try:
                    batch: Any = np.array(arr.tolist())
                except (TypeError, ValueError):
                    batch = arr.tolist()
                obs, rew, term, trunc, _ = env.step(batch)
                values = [obs, rew]
                if api == "team" and (term or trunc):
                    break
    except CLEAR as err:
        if err.__cause__ is not None or err.__context__ is not None:
            return "chained"
        return "clear"
    return "ok" if _finite(*values) else "non-finite"


def check_batched(num_worlds: Any, seed: Any, actions: Any) -> str:
    try:
        sim = BatchedODG(ODGConfig(), num_worlds)
    except CLEAR:
        return "clear"
    try:
        sim.reset(seed=seed)
    except CLEAR:
        return "clear"
    try:
        out = sim.step(actions)
    except CLEAR:
        return "clear"
    return "ok" if _finite(out.obs, out.rewards) else "non-finite"


FLAG_VALUES = ["-1", "0", "1", "2", "3", "x", "1.5", "nan", "inf", "1e3", "99999999999999999999", ""]


@st.composite
def command_lines(draw: Any, tmp: Path) -> list[str]:
    command = draw(st.sampled_from(["play", "gif", "evaluate", "leaderboard", "bogus", "-h"]))
    if command == "-h":
        return [draw(st.sampled_from(["play", "gif", "evaluate", "leaderboard"])), "-h"]
    argv = [command]
    flags = {
        "play": ["--episodes", "--seed", "--preset", "--crash-mode"],
        "gif": ["--out", "--seed", "--max-cycles", "--fps", "--size", "--defender", "--preset"],
        "evaluate": ["--episodes", "--seed", "--num-worlds", "--defenders", "--out", "--path", "--preset"],
        "leaderboard": ["--episodes", "--seed", "--team", "--submit", "--out", "--path"],
        "bogus": ["--episodes"],
    }[command]
    chosen = draw(st.lists(st.sampled_from(flags), max_size=3, unique=True))
    for flag in chosen:
        if flag in ("--out", "--path"):
            value = draw(
                st.sampled_from([str(tmp), str(tmp / "r.json"), str(tmp / "f" / "x"), "/proc/x/y", ""])
            )
        elif flag in ("--defenders", "--submit", "--defender", "--team", "--preset"):
            value = draw(
                st.sampled_from(
                    ["random", "zero", "x=zero", "nope", "os:getcwd", "a.zip", "b.npz", "9v9", "3v4"]
                )
            )
        elif command == "play" and flag == "--episodes":  # play runs what it is asked, however long
            value = draw(st.sampled_from([v for v in FLAG_VALUES if len(v) < 5]))
        else:
            value = draw(st.sampled_from(FLAG_VALUES))
        argv += [flag, value]
    # Keep every run that may succeed short.
    if command in ("evaluate", "leaderboard") and "--episodes" not in chosen:
        argv += ["--episodes", "2"]
    if command == "play" and "--episodes" not in chosen:
        argv += ["--episodes", "1"]
    if command == "gif":
        if "--max-cycles" not in chosen:
            argv += ["--max-cycles", "2"]
        if "--size" not in chosen:
            argv += ["--size", "64"]
        if "--out" not in chosen:
            argv += ["--out", str(tmp / "e.gif")]
    return argv


def check_cli(argv: list[str], one_line: bool = True, main: Any = None, prog: str = "odg-env") -> str:
    """``"ok"`` (exit 0), ``"clear"`` (exit 2 with an error line), or ``"unclear"``."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = (main or cli_main)(argv)
        except SystemExit as stop:
            code = stop.code  # type: ignore[assignment]
        except Exception:
            return "unclear"
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    if code == 0:
        return "ok"
    if code == 2 and lines and "error:" in lines[-1] and "Traceback" not in err.getvalue():
        if one_line and (len(lines) != 1 or not lines[0].startswith(f"{prog}: error: ")):
            return "unclear"
        return "clear"
    return "unclear"


@st.composite
def fa_command_lines(draw: Any, tmp: Path) -> list[str]:
    """``fa-maddpg`` command lines; cheap ones only: whatever may succeed trains or plots for seconds."""
    command = draw(st.sampled_from(["train", "evaluate", "reproduce", "plot", "bogus", "-h"]))
    if command == "-h":
        return [draw(st.sampled_from(["train", "evaluate", "reproduce", "plot"])), "-h"]
    small = ["-1", "0", "1", "x", "1.5", "nan", ""]
    paths = [
        str(tmp / "missing"),
        str(tmp / "f"),
        str(tmp / "f" / "x"),
        str(tmp / "bad"),
        str(tmp / "evil"),
        "",
    ]
    values: dict[str, list[str]] = {
        "--episodes": small, "--steps": small, "--workers": small, "--num-envs": small, "--eval-steps": small,
        "--seed": FLAG_VALUES, "--seeds": FLAG_VALUES, "--lr-actor": FLAG_VALUES, "--tau": FLAG_VALUES,
        "--gamma": FLAG_VALUES, "--scenario": ["9v9", "3v4", "../x", ""], "--scenarios": ["9v9", "3v3", "../x"],
        "--algorithm": ["maddpg", "nope"], "--algorithms": ["maddpg", "nope"], "--device": ["cpu", "cuda", "x"],
        "--sim-backend": ["numpy", "jax"], "--env": ["x", "max_cycles=5", "bogus=1", "agent_radius=nan"],
        "--set": ["bogus=1", "lr_actor=-1", "out_dir=/x", "tau=0.5", "x"],
        "--crash-mode": ["freeze", "x"], "--out": paths, "--out-dir": paths,
    }  # fmt: skip
    flags = {
        "train": ["--episodes", "--seed", "--scenario", "--algorithm", "--lr-actor", "--tau", "--gamma",
                  "--device", "--sim-backend", "--env", "--resume", "--out-dir"],
        "evaluate": ["--steps", "--seed", "--crash-mode", "--no-write"],
        "reproduce": ["--scenarios", "--algorithms", "--seeds", "--episodes", "--workers", "--eval-steps",
                      "--num-envs", "--set"],
        "plot": ["--out"],
        "bogus": ["--episodes"],
    }[command]  # fmt: skip
    argv = [command]
    if command in ("evaluate", "plot"):
        argv.append(draw(st.sampled_from(paths)))
    for flag in draw(st.lists(st.sampled_from(flags), max_size=3, unique=True)):
        argv += [flag] if flag in ("--resume", "--no-write") else [flag, draw(st.sampled_from(values[flag]))]
    if command == "train":  # at most a few episodes, in the fuzz's folder
        if "--episodes" not in argv:
            argv += ["--episodes", "1"]
        if "--out-dir" not in argv:
            argv += ["--out-dir", str(tmp / "run")]
        argv.append("--no-progress")
    if command == "reproduce":  # never a grid: the output folder is a file (checked after the flags)
        argv += ["--out", str(tmp / "f")]
    return argv


def fa_maddpg_fuzz_dir(tmp: Path) -> Path:
    """The fuzz's folder: a file, a run with a garbled checkpoint, a run naming paths outside itself."""
    (tmp / "f").write_text("a file")
    for name, cfg in (("bad", {"scenario": "3v3", "algorithm": "maddpg", "seed": 0}),
                      ("evil", {"scenario": "../../..", "algorithm": "x", "seed": 0})):  # fmt: skip
        (tmp / name).mkdir()
        (tmp / name / "config.json").write_text(__import__("json").dumps(cfg))
        (tmp / name / "log.jsonl").write_text('{"episode": 1, "reward": 0.0}\n{"epi')
        (tmp / name / "CURRENT").write_text("../../x\n")
    return tmp


# ---------------------------------------------------------------- the fuzz
OK = ("ok", "clear")


@FAST
@given(kwargs=config_kwargs)
def test_fuzz_configs(kwargs):
    assert check_config(kwargs) in OK


@FAST
@given(api=st.sampled_from(ENVS), seed=seeds)
def test_fuzz_reset_seeds(api, seed):
    assert check_seed(api, seed) in OK


@FAST
@given(api=st.sampled_from(ENVS), actions=st.lists(agent_actions, min_size=1, max_size=6))
def test_fuzz_actions_of_every_api(api, actions):
    assert check_actions(api, actions) in OK


@FAST
@given(
    num_worlds=st.one_of(st.integers(-2, 4), st.sampled_from([10**15, 2.0, True, None, "2"])),
    seed=seeds,
    actions=st.one_of(
        st.lists(st.lists(st.tuples(hostile_scalars, hostile_scalars), max_size=7), max_size=3),
        st.builds(lambda v: np.full((2, 6, 2), v), st.floats(allow_nan=True, allow_infinity=True)),
    ),
)
def test_fuzz_batched_core(num_worlds, seed, actions):
    assert check_batched(num_worlds, seed, actions) in OK


def test_fuzz_command_lines(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "f").write_text("a file, not a folder")

    @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
    @given(argv=command_lines(tmp))
    def run(argv):
        assert check_cli(argv) in OK, argv

    run()


def test_fuzz_fa_maddpg_command_lines(tmp_path_factory):
    pytest.importorskip("torch")
    from fa_maddpg.cli import main

    tmp = tmp_path_factory.mktemp("fa_cli") / "work"
    tmp.mkdir()
    fa_maddpg_fuzz_dir(tmp)

    @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
    @given(argv=fa_command_lines(tmp))
    def run(argv):
        assert check_cli(argv, main=main, prog="fa-maddpg") in OK, argv

    run()
    assert sorted(p.name for p in tmp.parent.iterdir()) == [tmp.name]  # nothing written beside it


@pytest.mark.slow
def test_fuzz_long_run(tmp_path_factory):
    """Thousands of inputs per entry point, the torch float32 backend included."""
    pytest.importorskip("torch")
    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "f").write_text("a file")
    for test in (
        given(kwargs=config_kwargs)(lambda kwargs: _assert(check_config(kwargs))),
        given(kwargs=config_kwargs)(lambda kwargs: _assert(check_config(kwargs, "torch"))),
        given(api=st.sampled_from(ENVS), seed=seeds)(lambda api, seed: _assert(check_seed(api, seed))),
        given(api=st.sampled_from(ENVS), actions=st.lists(agent_actions, min_size=1, max_size=6))(
            lambda api, actions: _assert(check_actions(api, actions))
        ),
        given(argv=command_lines(tmp))(lambda argv: _assert(check_cli(argv))),
    ):
        SLOW(test)()
    from fa_maddpg.cli import main

    fa_tmp = tmp / "fa"
    fa_tmp.mkdir()
    fa_maddpg_fuzz_dir(fa_tmp)
    fa = given(argv=fa_command_lines(fa_tmp))(
        lambda argv: _assert(check_cli(argv, main=main, prog="fa-maddpg"))
    )
    settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))(fa)()


def _assert(category: str) -> None:
    assert category in OK


# ---------------------------------------------------------------- named cases
@pytest.mark.parametrize(
    "argv",
    [
        ["play", "--seed", "-1"],
        ["play", "--episodes", "0"],
        ["--episodes", "x"],
        ["play", "--preset", "9v9"],
        ["evaluate", "--episodes", "0"],
        ["evaluate", "--num-worlds", "0"],
        ["evaluate", "--episodes", "10000000000000"],  # the records would not fit in memory
        ["evaluate", "--defenders", "nope"],
        ["evaluate", "--defenders", "runs/missing.zip"],
        ["evaluate", "--path", "/no/such/folder"],
        ["leaderboard", "--submit", "no-equals-sign"],
        ["gif", "--fps", "0"],
        ["gif", "--fps", "nan"],
        ["gif", "--size", "10"],
        ["gif", "--max-cycles", "0"],
        ["gif", "--max-cycles", "1000000", "--size", "4096"],  # the frames would not fit in memory
        ["bogus"],
    ],
)
def test_cli_mistakes_are_one_error_line_and_status_2(argv, capsys):
    with pytest.raises(SystemExit) as stop:
        cli_main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("odg-env: error: "), err


def test_cli_out_paths_that_cannot_be_written_are_refused_first(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    for argv in (
        ["play", "--episodes", "1"],  # (play has no --out: a control that succeeds)
        ["evaluate", "--episodes", "2", "--out", str(tmp_path)],
        ["evaluate", "--episodes", "2", "--out", str(tmp_path / "file" / "r.json")],
        ["gif", "--out", str(tmp_path), "--max-cycles", "2", "--size", "64"],
        ["gif", "--out", str(tmp_path / "file" / "e.gif"), "--max-cycles", "2", "--size", "64"],
    ):
        if argv[0] == "play":
            assert cli_main(argv) == 0
            capsys.readouterr()
            continue
        with pytest.raises(SystemExit) as stop:
            cli_main(argv)
        err = capsys.readouterr().err
        assert stop.value.code == 2 and err.startswith("odg-env: error: --out"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing written


def test_gif_without_the_render_extra_is_one_error_line(tmp_path):
    # pygame made unimportable, as when the render extra is not installed.
    code = (
        "import sys; sys.modules['pygame'] = None\n"
        "from odg_env.cli import main\n"
        f"raise SystemExit(main(['gif', '--out', {str(tmp_path / 'e.gif')!r}]))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith("odg-env: error: ") and "render" in res.stderr
    assert len(res.stderr.splitlines()) == 1


@pytest.mark.parametrize(
    "argv",
    [["--timesteps", "0"], ["--seed", "-1"], ["--num-copies", "0"], ["--eval-episodes", "-2"]],
)
def test_sb3_cli_mistakes_are_one_error_line(argv, capsys):
    pytest.importorskip("stable_baselines3")
    from odg_baselines.sb3_ippo import main

    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.splitlines()) == 1 and err.startswith("odg-baselines: error: ")


def test_sb3_cli_refuses_an_unwritable_out_and_an_untrusted_export(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from odg_baselines.sb3_ippo import main

    with pytest.raises(SystemExit) as stop:
        main(["--out", str(tmp_path), "--timesteps", "10"])  # refused before training
    assert stop.value.code == 2 and "is a folder" in capsys.readouterr().err
    (tmp_path / "m.zip").write_bytes(b"PK")
    (tmp_path / "m.json").write_text("{}")
    with pytest.raises(SystemExit) as stop:
        main(["--export-weights", str(tmp_path / "m.zip")])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and "--trust-pickle" in err and len(err.splitlines()) == 1


# ---------------------------------------------------------------- plug-ins
CONSOLE_SCRIPT = "import sys\nfrom odg_env.cli import main\nsys.exit(main())\n"


def _console(tmp_path: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """Run ``odg-env`` as its console script runs (``sys.path[0]`` is the script's folder, not cwd)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    script = bin_dir / "odg-env"
    script.write_text(CONSOLE_SCRIPT)
    # (An empty PYTHONPATH entry would mean the current folder: join only what is set.)
    paths = [str(ROOT), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
    return subprocess.run(
        [sys.executable, str(script), *args], cwd=cwd, capture_output=True, text=True, timeout=300, env=env
    )


def test_a_csv_py_in_the_current_folder_is_not_imported(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    marker = tmp_path / "imported"
    for name in ("csv", "email", "zipfile", "platform"):  # modules the version look-up would import
        (work / f"{name}.py").write_text(f"open({str(marker)!r}, 'a').write({name!r})\n")
    for args in (
        ["evaluate", "--episodes", "2", "--num-worlds", "2"],
        ["leaderboard", "--episodes", "2", "--out", "board.json"],
    ):
        res = _console(tmp_path, work, *args)
        assert res.returncode == 0, res.stderr
        assert not marker.exists(), marker.read_text()
    assert (work / "board.json").is_file()


def test_policies_import_from_a_folder_only_when_named_with_path(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "my_team.py").write_text(
        "import numpy as np\n"
        "class Chase:\n"
        "    def __init__(self, config, team):\n"
        "        pass\n"
        "    def act(self, obs):\n"
        "        return np.clip(-obs[..., 0:2] * 10, -1, 1)\n"
    )
    args = ["evaluate", "--attackers", "my_team:Chase", "--episodes", "2"]
    refused = _console(tmp_path, work, *args)
    assert refused.returncode == 2 and "my_team" in refused.stderr and "Traceback" not in refused.stderr
    assert _console(tmp_path, work, *args, "--path", ".").returncode == 0
    assert _console(tmp_path, tmp_path, *args, "--path", str(work)).returncode == 0
