"""Rendering: the PettingZoo render test, frame contents, headless human mode, missing pygame."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pygame")

from gymnasium.error import DependencyNotInstalled
from pettingzoo.test import render_test

import odg_env
from odg_env.config import ODGConfig
from odg_env.render.renderer import COLORS, Renderer
from odg_env.sim import WorldView

CONFIG = ODGConfig(n_defenders=2, n_attackers=2, max_cycles=30)


def make_world(
    positions: list[tuple[float, float]],
    alive: list[bool],
    step: int = 3,
    outcome: str = "running",
) -> WorldView:
    c = CONFIG
    return WorldView(
        positions=np.array(positions, dtype=np.float64),
        velocities=np.zeros((c.n_agents, 2)),
        alive=np.array(alive),
        team=np.array([0] * c.n_defenders + [1] * c.n_attackers, dtype=np.int8),
        radius=np.full(c.n_agents, 0.05),
        target=np.array([0.0, 0.0]),
        target_radius=c.target_radius,
        step=step,
        outcome=outcome,
        agent_names=tuple(c.agent_names),
    )


def pixel(frame: np.ndarray, renderer: Renderer, point: tuple[float, float]) -> tuple[int, int, int]:
    x, y = renderer.to_pixels(np.array(point))
    r, g, b = (int(v) for v in frame[round(y), round(x)])
    return r, g, b


def test_pettingzoo_render_test() -> None:
    render_test(lambda render_mode: odg_env.env(render_mode=render_mode))


def test_parallel_env_rgb_array_frame() -> None:
    env = odg_env.parallel_env(render_mode="rgb_array")
    env.reset(seed=3)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.dtype == np.uint8 and frame.shape == (600, 600, 3)
    # The same world drawn by a fresh renderer gives the same picture.
    again = Renderer(env.config, "rgb_array").render(env.world)
    np.testing.assert_array_equal(frame, again)
    env.close()


def test_frame_shows_target_teams_and_frozen_agents() -> None:
    r = Renderer(CONFIG, "rgb_array")
    positions = [(-0.5, 0.5), (0.5, 0.5), (-0.5, -0.5), (0.5, -0.5)]
    # defender_1 and attacker_0 crashed where they stand.
    frame = r.render(make_world(positions, [True, False, False, True]))
    assert frame is not None
    off = 0.03  # inside the disc (radius 0.05) but clear of the index label
    assert pixel(frame, r, (0.0, 0.05)) == COLORS["target"]
    assert pixel(frame, r, (-0.5 + off, 0.5)) == COLORS["defender"]
    assert pixel(frame, r, (0.5 + off, -0.5)) == COLORS["attacker"]
    assert pixel(frame, r, (0.5 + off, 0.5)) == COLORS["frozen"]
    assert pixel(frame, r, (-0.5 + off, -0.5)) == COLORS["frozen"]
    assert pixel(frame, r, (0.25, 0.25)) == COLORS["background"]
    # The camera is fixed: it does not follow the agents.
    moved = r.render(make_world([(-0.2, 0.2), *positions[1:]], [True, False, False, True]))
    assert moved is not None
    assert pixel(moved, r, (0.0, 0.05)) == COLORS["target"]
    assert pixel(moved, r, (-0.5 + off, 0.5)) == COLORS["background"]
    assert pixel(moved, r, (-0.2 + off, 0.2)) == COLORS["defender"]


def test_agent_off_the_view_is_drawn_hollow_at_the_edge() -> None:
    r = Renderer(CONFIG, "rgb_array", size=400)
    far = [(5.0, 0.0), (0.5, 0.5), (-0.5, -0.5), (0.5, -0.5)]
    frame = r.render(make_world(far, [True, True, True, True]))
    assert frame is not None
    x_edge, y = (round(v) for v in r.to_pixels(np.array([r.view, 0.0])))
    x_canvas = round(r.to_pixels(np.array([CONFIG.canvas, 0.0]))[0])
    row = frame[y, x_canvas + 2 : x_edge]  # between the canvas and the viewport's right edge
    blue = np.all(row == COLORS["defender"], axis=-1)
    assert blue.any(), "the off-view defender should be drawn at the right edge of the viewport"
    # Hollow: background inside the ring.
    first, last = np.flatnonzero(blue)[[0, -1]]
    assert np.all(row[first:last] == COLORS["background"], axis=-1).any()
    # Nothing leaks into the bands or past the viewport.
    assert not np.all(frame[:, x_edge + 1 :] == COLORS["defender"], axis=-1).any()


def test_step_counter_and_outcome_change_the_header_only() -> None:
    r = Renderer(CONFIG, "rgb_array")
    positions = [(-0.5, 0.5), (0.5, 0.5), (-0.5, -0.5), (0.5, -0.5)]
    alive = [True, True, True, True]
    a = r.render(make_world(positions, alive, step=3))
    b = r.render(make_world(positions, alive, step=17))
    c = r.render(make_world(positions, alive, step=17, outcome="timeout"))
    assert a is not None and b is not None and c is not None
    header = slice(0, r.top)
    assert not np.array_equal(a[header], b[header])
    np.testing.assert_array_equal(a[r.top :], b[r.top :])
    # The outcome is written at the top right.
    assert not np.array_equal(b[header, 300:], c[header, 300:])
    np.testing.assert_array_equal(b[header, :300], c[header, :300])


def test_human_mode_headless() -> None:
    env = odg_env.parallel_env(render_mode="human", max_cycles=3)
    env.reset(seed=0)  # human mode draws on reset and every step
    while env.agents:
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert env.render() is None
    env.close()
    env.close()  # closing twice is harmless


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"render_mode": "ansi"}, "render_mode"),
        ({"render_mode": "rgb_array", "fps": 0}, "fps"),
        ({"render_mode": "rgb_array", "size": 10}, "size"),
        ({"render_mode": "rgb_array", "margin": -1.0}, "margin"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Renderer(CONFIG, **kwargs)


def test_bad_world_type() -> None:
    with pytest.raises(TypeError, match="WorldView"):
        Renderer(CONFIG, "rgb_array").render("not a world")  # type: ignore[arg-type]


def test_missing_pygame_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes ``import pygame`` fail
    with pytest.raises(DependencyNotInstalled, match=r"odg-env\[render\]"):
        Renderer(CONFIG, "rgb_array")


# ---------------------------------------------------------------------------- GIF export

imageio = pytest.importorskip("imageio.v3")


class CountingPolicy:
    """A team policy that stands still and counts its calls."""

    def __init__(self) -> None:
        self.calls = 0
        self.shapes: set[tuple[int, ...]] = set()

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        self.shapes.add(obs.shape)
        return np.zeros((*obs.shape[:2], 2), np.float32)


def test_save_episode_gif_writes_one_frame_per_step(tmp_path: Path) -> None:
    from odg_env.render.gif import save_episode_gif

    defenders, attackers = CountingPolicy(), CountingPolicy()
    out = save_episode_gif(
        tmp_path / "sub" / "ep.gif",
        preset="3v4",
        max_cycles=6,
        defender_policy=defenders,
        attacker_policy=attackers,
        hold_s=0,
        size=200,
    )
    assert out == tmp_path / "sub" / "ep.gif"
    frames = imageio.imread(out, index=None)
    # Nobody moves, so the episode is a timeout: the reset frame plus 6 steps.
    assert frames.shape[0] == 7 and frames.shape[1:3] == (200, 200)
    assert defenders.calls == attackers.calls == 6
    assert defenders.shapes == {(1, 3, ODGConfig(n_defenders=3, n_attackers=4).obs_dim)}
    assert attackers.shapes == {(1, 4, ODGConfig(n_defenders=3, n_attackers=4).obs_dim)}
    assert sorted(p.name for p in out.parent.iterdir()) == ["ep.gif"]  # no temp file left behind


def test_record_episode_is_deterministic_and_ends_with_the_outcome() -> None:
    from odg_env.render.gif import record_episode

    a, outcome = record_episode(preset="3v3", seed=5, size=160)
    b, outcome_b = record_episode(preset="3v3", seed=5, size=160)
    assert outcome == outcome_b and outcome in ("attackers_win", "defenders_win", "timeout")
    assert len(a) == len(b) >= 2
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    random_frames, _ = record_episode(preset="3v3", seed=5, size=160, attacker_policy="random")
    assert not all(np.array_equal(x, y) for x, y in zip(a[1:], random_frames[1:], strict=False))


def test_gif_bad_arguments(tmp_path: Path) -> None:
    from odg_env.render.gif import save_episode_gif

    with pytest.raises(ValueError, match="defender_policy"):
        save_episode_gif(tmp_path / "x.gif", defender_policy="smart")
    with pytest.raises(TypeError, match="attacker_policy"):
        save_episode_gif(tmp_path / "x.gif", attacker_policy=42)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fps"):
        save_episode_gif(tmp_path / "x.gif", fps=0)
    with pytest.raises(TypeError, match="max_cyclez"):
        save_episode_gif(tmp_path / "x.gif", max_cyclez=3)
    assert list(tmp_path.iterdir()) == []


def test_cli_gif(tmp_path: Path) -> None:
    import subprocess

    out = tmp_path / "cli.gif"
    cmd = [sys.executable, "-m", "odg_env.cli", "gif", "--out", str(out), "--preset", "4v3"]
    res = subprocess.run(
        [*cmd, "--seed", "2", "--max-cycles", "8"], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert str(out) in res.stdout
    frames = imageio.imread(out, index=None)
    assert frames.ndim == 4 and 2 <= frames.shape[0] <= 9 + 10  # up to 8 steps + reset, + hold
    bad = subprocess.run([*cmd, "--fps", "0"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "fps" in bad.stderr
