"""BenchMARL's algorithms on the ODG: a short MAPPO (or IPPO, MADDPG, ...) experiment.

Needs the benchmarl extra (``pip install "odg-env[benchmarl]"``). Examples::

    python examples/benchmarl_mappo.py                          # MAPPO, 3v3, a few iterations
    python examples/benchmarl_mappo.py --algorithm maddpg --frames 20000
    python examples/benchmarl_mappo.py --algorithm ippo --preset 3v5 --folder runs/benchmarl

The task is :class:`odg_env.envs.benchmarl.ODGTask` (BenchMARL's ``TaskClass`` API): the teams are the
groups ``defender`` and ``attacker``, each learning with its own networks. Everything else is
BenchMARL's own configuration (its yaml defaults), shrunk here to a short run.
"""

from __future__ import annotations

import argparse
import tempfile
from typing import Any

from benchmarl.algorithms import IppoConfig, IsacConfig, MaddpgConfig, MappoConfig, MasacConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig

from odg_env.envs.benchmarl import ODGTask

ALGORITHMS = {
    "mappo": MappoConfig,
    "ippo": IppoConfig,
    "maddpg": MaddpgConfig,
    "masac": MasacConfig,
    "isac": IsacConfig,
}
ON_POLICY = ("mappo", "ippo")


def make_experiment(
    algorithm: str = "mappo",
    preset: str = "3v3",
    frames_per_batch: int = 500,
    iterations: int = 2,
    seed: int = 0,
    folder: str | None = None,
) -> Experiment:
    """A BenchMARL experiment of ``iterations`` collections of ``frames_per_batch`` frames."""
    config = ExperimentConfig.get_from_yaml()
    config.train_device = config.sampling_device = config.buffer_device = "cpu"
    config.max_n_iters = iterations
    config.max_n_frames = None
    config.loggers = ["csv"]
    config.create_json = True
    config.render = False
    config.evaluation = True
    config.evaluation_episodes = 2
    config.evaluation_interval = frames_per_batch * iterations
    config.checkpoint_at_end = False
    config.share_policy_params = True  # within a group: one network per team
    config.save_folder = folder if folder is not None else tempfile.mkdtemp(prefix="odg-benchmarl-")
    if algorithm in ON_POLICY:
        config.on_policy_collected_frames_per_batch = frames_per_batch
        config.on_policy_n_envs_per_worker = 2
        config.on_policy_n_minibatch_iters = 2
        config.on_policy_minibatch_size = min(100, frames_per_batch)
    else:
        config.off_policy_collected_frames_per_batch = frames_per_batch
        config.off_policy_n_envs_per_worker = 2
        config.off_policy_n_optimizer_steps = 4
        config.off_policy_train_batch_size = 64
        config.off_policy_memory_size = 10 * frames_per_batch
    model = MlpConfig.get_from_yaml()
    return Experiment(
        task=ODGTask.make(preset=preset),
        algorithm_config=ALGORITHMS[algorithm].get_from_yaml(),
        model_config=model,
        critic_model_config=model,
        seed=seed,
        config=config,
    )


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the experiment; print and return where its logs are and how many frames it collected."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithm", choices=sorted(ALGORITHMS), default="mappo")
    parser.add_argument("--preset", default="3v3")
    parser.add_argument("--frames", type=int, default=500, help="frames collected per iteration")
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--folder", default=None, help="where BenchMARL writes its logs (default: a temp folder)"
    )
    args = parser.parse_args(argv)

    experiment = make_experiment(
        args.algorithm, args.preset, args.frames, args.iterations, args.seed, args.folder
    )
    experiment.run()
    summary = {
        "algorithm": args.algorithm,
        "iterations": experiment.n_iters_performed,
        "frames": experiment.total_frames,
        "folder": str(experiment.folder_name),
    }
    print(
        f"{args.algorithm}: {summary['iterations']} iterations, {summary['frames']} frames; logs in {summary['folder']}"
    )
    return summary


if __name__ == "__main__":
    main()
