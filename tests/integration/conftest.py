"""Integration tests with the real TorchRL, BenchMARL and RLlib (``pytest -m integration``).

Each library lives in a venv of its own (``bash .ci/integration`` makes them): their torchrl pins
conflict. A module whose library is not installed is not collected, so the default suite and
``pytest -m integration`` in a venv with one of the libraries run what they can. With
``ODG_INTEGRATION_STRICT=1`` (set by ``.ci/integration``) every module is collected, so a missing
library is an import error, and a skipped test counts as a failure.
"""

from __future__ import annotations

import importlib.util
import os

import pytest

STRICT = os.environ.get("ODG_INTEGRATION_STRICT", "") not in ("", "0")
#: Test module -> the module of the library it needs.
_NEEDS = {
    "test_torchrl.py": "torchrl",
    "test_benchmarl.py": "benchmarl",
    "test_rllib.py": "ray.rllib",
    "test_league_ray.py": "ray",
}


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # a missing parent package
        return False


collect_ignore = [] if STRICT else [name for name, module in _NEEDS.items() if not _installed(module)]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):  # type: ignore[no-untyped-def]
    outcome = yield
    report = outcome.get_result()
    if STRICT and report.skipped:
        report.outcome = "failed"
        report.longrepr = f"skipped under ODG_INTEGRATION_STRICT=1: {report.longrepr}"
