"""What the project's command lines share: one-line errors, checked numbers, checked output paths.

Every mistake on a command line ends in one line ``<prog>: error: ...`` on stderr and exit status 2
(argparse's convention), never in a traceback: argparse's own errors (through :class:`OneLineParser`),
numbers out of range (the ``type=`` factories below), and output paths that cannot be written
(:func:`check_out_path`, called before any work is done).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line, ``<name>: error: <message>``, and exit 2.

    Subclasses set :attr:`name`; subcommand parsers are of the same class, so they share it.
    """

    name = "odg-env"

    def error(self, message: str) -> NoReturn:
        fail(self.name, message)


def fail(name: str, message: str) -> NoReturn:
    """Print ``<name>: error: <message>`` (on one line) to stderr and exit with status 2."""
    text = " ".join(str(message).split())
    print(f"{name}: error: {text}", file=sys.stderr)
    raise SystemExit(2)


def int_range(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` for an int in ``[lo, hi]`` (no upper bound when ``hi`` is None)."""
    bounds = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer {bounds}, got {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be an integer {bounds}, got {value}")
        return value

    parse.__name__ = "int"  # how argparse names the type in its messages
    return parse


def float_range(lo: float, hi: float, *, lo_open: bool = False) -> Callable[[str], float]:
    """An argparse ``type`` for a finite float in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    bounds = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number in {bounds}, got {text!r}") from None
        if not math.isfinite(value) or value > hi or value < lo or (lo_open and value == lo):
            raise argparse.ArgumentTypeError(f"must be a number in {bounds}, got {text}")
        return value

    parse.__name__ = "float"
    return parse


def existing_dir(text: str) -> str:
    """An argparse ``type`` for an existing folder."""
    if not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"no such folder: {text!r}")
    return text


def check_out_path(path: str, flag: str = "--out") -> None:
    """Refuse, with a ``ValueError`` naming ``flag``, an output file that could not be written.

    It must not be a folder, and its nearest existing parent must be a writable folder (missing folders
    are created when the file is written).
    """
    target = Path(path)
    if not str(path).strip():
        raise ValueError(f"{flag} must be a file path, got {path!r}")
    if target.is_dir():
        raise ValueError(f"{flag} {path!r} is a folder; give a file path")
    parent = target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"{flag} {path!r}: {str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {path!r}: the folder {str(parent)!r} is not writable")
