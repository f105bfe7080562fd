"""The ``fa-maddpg`` command line: ``train``, ``evaluate``, ``reproduce``, ``plot``.

Examples::

    fa-maddpg train --algorithm fa_maddpg --scenario 3v3 --seed 0 --out-dir runs/fa33   # one run
    fa-maddpg train --out-dir runs/fa33 --resume                                       # continue it
    fa-maddpg evaluate runs/fa33                                                       # 50,000 steps
    fa-maddpg reproduce --out results                                                  # the paper's grid
    fa-maddpg plot results/runs --out results                                          # figures only

``train`` has one flag per :class:`fa_maddpg.config.TrainConfig` field (``--lr-actor``,
``--noise-sigma``, ``--strict-crash-transition`` ...), and ``--env KEY=VALUE`` for game parameters.
``--device cuda`` (or ``cuda:i``) runs the whole training loop on that GPU, simulator included
(``--sim-backend``, default ``auto``, says where the loop keeps its data; see
:class:`fa_maddpg.config.TrainConfig`). Until the entry point is installed, run it as
``python -m fa_maddpg.cli``.

Every command needs the ``train`` extra (torch, tqdm, matplotlib); without it the command prints one
``fa-maddpg: error: ...`` line naming the extra and exits with status 2 (``--help`` works without it).
Every other mistake ends the same way, never in a traceback: a bad flag or value, a missing or corrupt
run, a run folder another trainer holds, an ``--out-dir`` that cannot be written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fa_maddpg.common.run_dir import RunDir, RunFolderError, grid_key
from fa_maddpg.config import ALGORITHMS, CONTINUE_CONTACTS, SIM_BACKENDS, TrainConfig
from odg_env._argparse import OneLineParser, int_range
from odg_env._extras import MissingExtraError
from odg_env.config import PRESETS

#: Config fields that say where a run computes, not what: a resume takes them from the command line.
_PLACE_FIELDS = ("progress", "device", "sim_backend")


class _Parser(OneLineParser):
    name = "fa-maddpg"


def _fail(message: str) -> SystemExit:
    """Print ``fa-maddpg: error: message`` on one line (argparse's style) and exit with status 2."""
    text = " ".join(str(message).split())
    print(f"fa-maddpg: error: {text}", file=sys.stderr)
    return SystemExit(2)


def _check_out_dir(path: str | Path, flag: str) -> None:
    """Refuse an output folder that is a file or whose nearest existing parent cannot be written."""
    target = Path(path)
    if not str(path).strip():
        raise _fail(f"{flag} must be a folder, got {str(path)!r}")
    if target.exists() and not target.is_dir():
        raise _fail(f"{flag} {str(path)!r} is not a folder")
    parent = target
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise _fail(f"{flag} {str(path)!r}: {str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _fail(f"{flag} {str(path)!r}: the folder {str(parent)!r} is not writable")


def _parse_env(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` items as a dict, each value parsed as JSON when it is JSON (else a string)."""
    env: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise _fail(f"expected KEY=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            env[key] = json.loads(raw)
        except json.JSONDecodeError:
            env[key] = raw
    return env


def _add_config_flags(p: argparse.ArgumentParser) -> None:
    defaults = TrainConfig()
    for f in dataclasses.fields(TrainConfig):
        if f.name == "env":
            p.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="ODGConfig field")
            continue
        flag = "--" + f.name.replace("_", "-")
        default = getattr(defaults, f.name)
        if f.name == "scenario":
            p.add_argument(flag, choices=sorted(PRESETS), default=None, help=f"default {default}")
        elif isinstance(default, bool):
            p.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=None, help=f"default {default}"
            )
        elif f.name == "algorithm":
            p.add_argument(flag, choices=ALGORITHMS, default=None, help=f"default {default}")
        elif f.name == "continue_contact":
            p.add_argument(
                flag,
                choices=CONTINUE_CONTACTS,
                default=None,
                help="MADDPG's continue mode: touching opponents pass through or bounce (default pass)",
            )
        elif f.name == "sim_backend":
            p.add_argument(
                flag,
                choices=SIM_BACKENDS,
                default=None,
                help="where the loop keeps its data: torch on --device, or the numpy simulator on the host "
                "(default auto: numpy on cpu, torch elsewhere)",
            )
        elif f.name == "device":
            p.add_argument(
                flag, default=None, metavar="cpu|cuda[:i]", help="torch device of the run (default cpu)"
            )
        elif f.name == "learning_starts":
            p.add_argument(flag, type=int, default=None, help="default batch_size * max_cycles")
        else:
            p.add_argument(flag, type=type(default), default=None, help=f"default {default}")


def _config_from_args(args: argparse.Namespace) -> TrainConfig:
    kw: dict[str, Any] = {}
    for f in dataclasses.fields(TrainConfig):
        if f.name == "env":
            if args.env:
                kw["env"] = _parse_env(args.env)
            continue
        v = getattr(args, f.name)
        if v is not None:
            kw[f.name] = v
    try:
        return TrainConfig(**kw)
    except (TypeError, ValueError) as err:
        raise _fail(str(err)) from err


def cmd_train(args: argparse.Namespace) -> int:
    from fa_maddpg.train import check_device, train
    from fa_maddpg.trainer import evaluate_run

    config = _config_from_args(args)
    _check_out_dir(config.out_dir, "--out-dir")
    if args.resume and not any(
        getattr(args, f.name) is not None
        for f in dataclasses.fields(TrainConfig)
        if f.name not in ("out_dir", "env", *_PLACE_FIELDS)
    ):
        run = RunDir(config.out_dir)
        if run.config.exists():  # resume with the stored config unless flags override it
            try:
                base = TrainConfig.from_dict(run.read_config())
            except RunFolderError as err:  # (names the file)
                raise _fail(str(err)) from None
            except (TypeError, ValueError) as err:
                raise _fail(f"{run.config}: {err}") from None
            # (the out_dir is where the run is now: a copied run folder resumes in place)
            config = base.replace(**{k: getattr(config, k) for k in (*_PLACE_FIELDS, "out_dir")})
        elif not run.can_resume():
            raise _fail(f"--resume: {config.out_dir} holds no run to resume (no config.json, no checkpoint)")
    try:
        check_device(config.device)
    except ValueError as err:
        raise _fail(str(err)) from err
    summary = train(config, resume=args.resume)
    print(json.dumps(summary, indent=2))
    if args.evaluate:
        ev = evaluate_run(config.out_dir)
        ev.pop("episode_rewards")
        print(json.dumps(ev, indent=2))
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from fa_maddpg.common.checkpoint import MANIFEST
    from fa_maddpg.trainer import evaluate_run

    run = Path(args.run_dir)
    if not run.exists():
        raise _fail(f"no such run: {args.run_dir}")
    if run.is_dir() and not (RunDir(run).can_resume() or (run / MANIFEST).exists()):
        raise _fail(f"{args.run_dir} holds no checkpoint (is it a trained run folder?)")
    if not args.no_write and run.is_dir():
        _check_out_dir(run, "run_dir")
    ev = evaluate_run(
        args.run_dir, steps=args.steps, seed=args.seed, crash_mode=args.crash_mode, write=not args.no_write
    )
    ev.pop("episode_rewards")
    print(json.dumps(ev, indent=2))
    return 0


def cmd_reproduce(args: argparse.Namespace, argv: Sequence[str]) -> int:
    command = "fa-maddpg " + shlex.join(argv)
    for sc in args.scenarios:
        if sc not in PRESETS:
            raise _fail(f"--scenarios: unknown scenario {sc!r}, choose from {', '.join(sorted(PRESETS))}")
    overrides = _parse_env(args.set)
    fixed = {"algorithm", "scenario", "seed", "episodes", "eval_steps", "num_envs", "out_dir", "progress"}
    for key in overrides:
        if key in fixed:
            raise _fail(f"--set {key}=...: {key} is set by reproduce's own flags")
    try:  # every algorithm of the grid must accept the overrides
        for alg in args.algorithms:
            TrainConfig(
                algorithm=alg,
                episodes=args.episodes,
                eval_steps=args.eval_steps,
                num_envs=args.num_envs,
                **overrides,
            )
    except (TypeError, ValueError) as err:
        raise _fail(f"--set: {err}") from None
    _check_out_dir(args.out, "--out")
    from fa_maddpg.reproduce import reproduce

    res = reproduce(
        out=args.out,
        scenarios=args.scenarios,
        algorithms=args.algorithms,
        seeds=args.seeds,
        episodes=args.episodes,
        workers=args.workers,
        eval_steps=args.eval_steps,
        num_envs=args.num_envs,
        report=None if args.report == "" else args.report,
        command=command,
        backend=args.backend,
        ray_address=args.ray_address,
        skill_episodes=args.skill_episodes,
        **overrides,
    )
    print(f"{res['runs']} runs ({res['trained']} trained now) in {res['wall_s'] / 60:.1f} min")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from fa_maddpg.common.logs import read_log
    from fa_maddpg.common.plots import plot_all  # (a missing extra is the first thing said)

    root = Path(args.root)
    if not root.is_dir():
        raise _fail(f"no such folder: {args.root}")
    out = Path(args.out) if args.out else root
    _check_out_dir(out, "--out")
    if RunDir(root).log.exists():  # a single run: view it as a one-run grid
        import tempfile

        cfg = RunDir(root).read_config()
        try:  # names from config.json become folder names: plain names only
            key = grid_key(cfg.get("scenario"), cfg.get("algorithm"), cfg.get("seed"))
        except ValueError as err:
            raise _fail(f"{RunDir(root).config}: {err}") from None
        read_log(RunDir(root).log)  # a garbled log is refused naming this file, not the view's link
        with tempfile.TemporaryDirectory() as tmp:
            link = Path(tmp) / key
            link.parent.mkdir(parents=True)
            link.symlink_to(root.resolve())
            paths = plot_all(tmp, out)
    else:
        paths = plot_all(root, out)
    for p in paths:
        print(p)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="fa-maddpg",
        description="FA-MADDPG, MADDPG and masked MADDPG on the ODG game",
        epilog='every command needs the train extra: pip install "odg-env[train]"',
    )
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train one run")
    _add_config_flags(t)
    t.add_argument("--resume", action="store_true", help="continue from the checkpoint in out_dir")
    t.add_argument("--evaluate", action="store_true", help="run the execution evaluation afterwards")

    e = sub.add_parser("evaluate", help="execution evaluation of a trained run (writes eval.json)")
    e.add_argument("run_dir")
    e.add_argument("--steps", type=int_range(1), default=None, help="default: the run's eval_steps (50,000)")
    e.add_argument("--seed", type=int_range(0), default=None, help="default 10000 + the run's seed")
    e.add_argument("--crash-mode", choices=("freeze", "continue"), default="freeze")
    e.add_argument("--no-write", action="store_true", help="print only")

    r = sub.add_parser("reproduce", help="the paper's experiment grid, resumable")
    r.add_argument("--out", default="results")
    r.add_argument("--scenarios", nargs="+", default=["3v3", "3v4", "3v5", "4v3"])
    r.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=list(ALGORITHMS))
    r.add_argument("--seeds", nargs="+", type=int_range(0), default=[0, 1, 2])
    r.add_argument("--episodes", type=int_range(1), default=8000)
    r.add_argument("--workers", type=int_range(1, 1024), default=2)
    r.add_argument("--backend", choices=("process", "ray", "serial"), default="process",
                   help="the job runner: local processes (default), Ray, or this process")  # fmt: skip
    r.add_argument(
        "--ray-address", default=None, help="ray.init(address=...) for --backend ray (default: local)"
    )
    r.add_argument("--eval-steps", type=int_range(1), default=50_000)
    r.add_argument("--num-envs", type=int_range(1), default=1)
    r.add_argument("--report", default="REPRODUCTION.md", help="'' to skip the report")
    r.add_argument("--skill-episodes", type=int_range(0), default=0,
                   help="episodes of each run's teams against the scripted anchors (skill.json); 0: none")  # fmt: skip
    r.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="a TrainConfig field for every run, e.g. strict_crash_transition=true")  # fmt: skip

    pl = sub.add_parser("plot", help="figures from a runs directory or a single run")
    pl.add_argument("root", help="results/runs (scenario/algorithm/seedK dirs) or one run dir")
    pl.add_argument("--out", default=None, help="output directory (default: root)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:  # each command imports what it needs before it starts
        if args.command == "train":
            return cmd_train(args)
        if args.command == "evaluate":
            return cmd_evaluate(args)
        if args.command == "reproduce":
            return cmd_reproduce(args, argv)
        return cmd_plot(args)
    except MissingExtraError as err:
        raise _fail(str(err)) from None
    except (ValueError, OSError) as err:  # a corrupt or locked run, a config refused, a disk error
        raise _fail(str(err) or type(err).__name__) from None


if __name__ == "__main__":
    raise SystemExit(main())
