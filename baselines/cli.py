"""The ``odg-baselines`` command (also ``python -m odg_baselines``).

- ``odg-baselines train ...``: parameter-shared IPPO / MAPPO on the batched core (:mod:`.ppo`);
- ``odg-baselines train sb3 --algo ppo|sac|td3 ...``: one SB3 learner per team on the native vector env
  (:mod:`.sb3_team`);
- ``odg-baselines [--team ...]`` (no subcommand): the SB3 IPPO baseline of :mod:`.sb3_ippo`.

It imports a baseline only when it runs, so that without its extra the command prints one
``odg-baselines: error: ...`` line naming the extra and exits with status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from odg_env._extras import MissingExtraError


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``odg-baselines`` with ``argv`` (default: the command line)."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        if args[:2] == ["train", "sb3"]:
            from .sb3_team import main as sb3_main

            return sb3_main(args[2:])
        if args[:1] == ["train"]:
            from .ppo import main as ppo_main

            return ppo_main(args[1:])
        from .sb3_ippo import main as ippo_main
    except MissingExtraError as err:
        print(f"odg-baselines: error: {err}", file=sys.stderr)
        return 2
    return ippo_main(args)
