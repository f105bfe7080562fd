"""The torch device the torch-backend tests run on, from ``ODG_TEST_TORCH_DEVICE``.

``cpu`` by default (CI has no GPU); ``benchmarks/gpu/check.sh`` runs the same tests with ``cuda`` on a
machine that has one.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

TORCH_DEVICE = os.environ.get("ODG_TEST_TORCH_DEVICE", "cpu")


def host(tensor: Any) -> np.ndarray:
    """A host numpy copy of a tensor on any device."""
    return tensor.detach().cpu().numpy()  # type: ignore[no-any-return]
