"""``python -m odg_baselines``: the ``odg-baselines`` command."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
