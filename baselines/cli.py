"""The ``odg-baselines`` command (also ``python -m odg_baselines``): the IPPO baseline of :mod:`.sb3_ippo`.

It imports the baseline only when it runs, so that without the ``baselines`` extra the command prints
one ``odg-baselines: error: ...`` line naming the extra and exits with status 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from odg_env._extras import MissingExtraError


def main(argv: Sequence[str] | None = None) -> int:
    """Run :func:`odg_baselines.sb3_ippo.main` with ``argv`` (default: the command line)."""
    try:
        from .sb3_ippo import main as ippo_main
    except MissingExtraError as err:
        print(f"odg-baselines: error: {err}", file=sys.stderr)
        return 2
    return ippo_main(argv)
