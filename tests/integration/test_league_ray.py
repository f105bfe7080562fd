"""The league on Ray (``--backend ray``) gives the process backend's results bit for bit.

Needs Ray (``pip install "ray[default]"``); skipped where it is missing. Runs a local Ray instance.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from odg_env.eval.benchmark import LeagueDefinition  # noqa: E402
from odg_env.eval.league import cross_play, make_submission, population, run_league  # noqa: E402
from odg_env.eval.store import ResultsStore  # noqa: E402

pytestmark = pytest.mark.integration

DEFINITION = LeagueDefinition(presets=("3v3",), crash_modes=("freeze", "continue"), episodes=16, num_worlds=8)


def test_ray_backend_equals_process_backend(tmp_path: Path) -> None:
    weights = "opponent:maddpg-seed0"
    entries = population(
        [make_submission("weights", attacker=weights, definition=DEFINITION)], opponents=False
    )
    got = {}
    try:
        for backend in ("process", "ray"):
            store = ResultsStore(tmp_path / f"{backend}.sqlite")
            done = run_league(entries, store, DEFINITION, backend=backend, workers=2)
            assert done.played == 2 * 3 * 4
            got[backend] = cross_play(entries, store, DEFINITION).results
    finally:
        if ray.is_initialized():
            ray.shutdown()
    for scenario in ("3v3-freeze", "3v3-continue"):
        a, b = got["process"][scenario], got["ray"][scenario]
        assert a.keys() == b.keys() and len(a) == 12
        for key in a:
            assert a[key].equals(b[key]), (scenario, key)
