"""Atomic writes leave either the old file or the complete new one."""

import json
import os

import pytest

from odg_env.io import atomic_path, write_json_atomic, write_text_atomic


def test_write_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "sub" / "r.json"
    write_json_atomic(target, {"a": 1})
    write_json_atomic(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 2}
    assert [p.name for p in target.parent.iterdir()] == ["r.json"]
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


def test_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "log.txt"
    write_text_atomic(target, "old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["log.txt"]


def test_numpy_values_serialise(tmp_path):
    import numpy as np

    path = write_json_atomic(tmp_path / "x.json", {"n": np.int64(3), "v": np.arange(2), "f": np.float32(0.5)})
    assert json.loads(path.read_text()) == {"n": 3, "v": [0, 1], "f": 0.5}
    with pytest.raises(TypeError):
        write_json_atomic(tmp_path / "y.json", {"bad": object()})
    assert not (tmp_path / "y.json").exists()
