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
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fa_maddpg.config import ALGORITHMS, SIM_BACKENDS, TrainConfig
from odg_env._extras import MissingExtraError

#: Config fields that say where a run computes, not what: a resume takes them from the command line.
_PLACE_FIELDS = ("progress", "device", "sim_backend")


def _fail(message: str) -> SystemExit:
    """Print ``fa-maddpg: error: message`` on one line (argparse's style) and exit with status 2."""
    print(f"fa-maddpg: error: {message}", file=sys.stderr)
    return SystemExit(2)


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
        if isinstance(default, bool):
            p.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=None, help=f"default {default}"
            )
        elif f.name == "algorithm":
            p.add_argument(flag, choices=ALGORITHMS, default=None, help=f"default {default}")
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
    from fa_maddpg.common.run_dir import RunDir
    from fa_maddpg.train import check_device, train
    from fa_maddpg.trainer import evaluate_run

    config = _config_from_args(args)
    if args.resume and not any(
        getattr(args, f.name) is not None
        for f in dataclasses.fields(TrainConfig)
        if f.name not in ("out_dir", "env", *_PLACE_FIELDS)
    ):
        run = RunDir(config.out_dir)
        if run.config.exists():  # resume with the stored config unless flags override it
            base = TrainConfig.from_dict(run.read_config())
            config = base.replace(**{k: getattr(config, k) for k in _PLACE_FIELDS})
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
    from fa_maddpg.trainer import evaluate_run

    ev = evaluate_run(
        args.run_dir, steps=args.steps, seed=args.seed, crash_mode=args.crash_mode, write=not args.no_write
    )
    ev.pop("episode_rewards")
    print(json.dumps(ev, indent=2))
    return 0


def cmd_reproduce(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from fa_maddpg.reproduce import reproduce

    command = "fa-maddpg " + shlex.join(argv)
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
        **_parse_env(args.set),
    )
    print(f"{res['runs']} runs ({res['trained']} trained now) in {res['wall_s'] / 60:.1f} min")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from fa_maddpg.common.plots import plot_all
    from fa_maddpg.common.run_dir import RunDir

    root = Path(args.root)
    out = Path(args.out) if args.out else root
    if RunDir(root).log.exists():  # a single run: view it as a one-run grid
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            cfg = RunDir(root).read_config()
            link = Path(tmp) / cfg["scenario"] / cfg["algorithm"] / f"seed{cfg['seed']}"
            link.parent.mkdir(parents=True)
            link.symlink_to(root.resolve())
            paths = plot_all(tmp, out)
    else:
        paths = plot_all(root, out)
    for p in paths:
        print(p)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fa-maddpg",
        description="FA-MADDPG, MADDPG and masked MADDPG on the ODG game",
        epilog='every command needs the train extra: pip install "odg-env[train]"',
    )
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train one run")
    _add_config_flags(t)
    t.add_argument("--resume", action="store_true", help="continue from out_dir/checkpoint.pt")
    t.add_argument("--evaluate", action="store_true", help="run the execution evaluation afterwards")

    e = sub.add_parser("evaluate", help="execution evaluation of a trained run (writes eval.json)")
    e.add_argument("run_dir")
    e.add_argument("--steps", type=int, default=None, help="default: the run's eval_steps (50,000)")
    e.add_argument("--seed", type=int, default=None, help="default 10000 + the run's seed")
    e.add_argument("--crash-mode", choices=("freeze", "continue"), default="freeze")
    e.add_argument("--no-write", action="store_true", help="print only")

    r = sub.add_parser("reproduce", help="the paper's experiment grid, resumable")
    r.add_argument("--out", default="results")
    r.add_argument("--scenarios", nargs="+", default=["3v3", "3v4", "3v5", "4v3"])
    r.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=list(ALGORITHMS))
    r.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    r.add_argument("--episodes", type=int, default=8000)
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--backend", choices=("process", "ray", "serial"), default="process",
                   help="the job runner: local processes (default), Ray, or this process")  # fmt: skip
    r.add_argument(
        "--ray-address", default=None, help="ray.init(address=...) for --backend ray (default: local)"
    )
    r.add_argument("--eval-steps", type=int, default=50_000)
    r.add_argument("--num-envs", type=int, default=1)
    r.add_argument("--report", default="REPRODUCTION.md", help="'' to skip the report")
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


if __name__ == "__main__":
    raise SystemExit(main())
