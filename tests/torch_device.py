"""The torch device the torch-backend tests run on, from ``ODG_TEST_TORCH_DEVICE``.

``cpu`` by default (CI has no GPU); ``benchmarks/gpu/check.sh`` runs the same tests with ``cuda`` on a
machine that has one.
"""

from __future__ import annotations

import os

TORCH_DEVICE = os.environ.get("ODG_TEST_TORCH_DEVICE", "cpu")
