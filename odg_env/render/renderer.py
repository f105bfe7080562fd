"""Top-down pygame rendering of one ODG world.

:class:`Renderer` draws a :class:`~odg_env.sim.world.WorldView` with a fixed camera:

- the picture is ``size`` x ``size`` pixels: a status band at the top, a legend band at the bottom, and
  between them the square viewport (outlined) showing ``[-view, view]^2`` with
  ``view = canvas * (1 + margin)``; the spawn canvas ``[-canvas, canvas]^2`` is outlined in light grey;
- the target is a green disc (its true radius), defenders are blue and attackers red, each drawn at its
  true radius with its index inside; crashed (frozen) agents are grey where they froze (the paper's
  Figure 5);
- agents are not confined to the canvas; one whose centre leaves the viewport is drawn *at the edge*
  of the viewport, as a hollow circle of its colour, so it never disappears from the picture (one that
  is only partly outside is clipped at the viewport's border);
- a status line at the top: step counter ``step t / max_cycles``, live agents per team and the outcome
  once the episode has ended.

``render_mode="rgb_array"`` returns a ``uint8`` array of shape ``(size, size, 3)``; ``"human"`` draws into
a pygame window (pumping its events and keeping ``fps`` with a clock) and returns ``None``. Headless
machines can use ``"human"`` with ``SDL_VIDEODRIVER=dummy``; ``"rgb_array"`` needs no display at all.

pygame is imported lazily. The ``render`` extra (``pip install "odg-env[render]"``) installs
``pygame-ce``, which provides the ``pygame`` module; without it :class:`Renderer` raises
:class:`gymnasium.error.DependencyNotInstalled`.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.error import DependencyNotInstalled
from numpy.typing import NDArray

from odg_env.config import ODGConfig
from odg_env.sim import WorldView

RENDER_MODES: tuple[str, ...] = ("human", "rgb_array")

#: RGB colours of the picture.
COLORS: dict[str, tuple[int, int, int]] = {
    "background": (255, 255, 255),
    "canvas": (215, 215, 215),
    "frame": (150, 150, 150),
    "target": (46, 160, 67),
    "defender": (31, 119, 180),
    "attacker": (214, 39, 40),
    "frozen": (150, 150, 150),
    "label": (255, 255, 255),
    "text": (20, 20, 20),
}

_OUTCOME_TEXT = {
    "running": "",
    "attackers_win": "attackers win",
    "defenders_win": "defenders win",
    "timeout": "timeout",
}


def _import_pygame() -> Any:
    try:
        import pygame
    except ImportError as err:
        raise DependencyNotInstalled(
            'pygame is not installed; rendering needs it: pip install "odg-env[render]" '
            "(which installs pygame-ce, providing the pygame module)"
        ) from err
    return pygame


class Renderer:
    """Draws ODG worlds with pygame.

    Args:
        config: The game's configuration (canvas, team sizes, ``max_cycles``).
        render_mode: ``"rgb_array"`` (return frames) or ``"human"`` (a window).
        fps: Frames per second of the ``"human"`` window (ignored by ``"rgb_array"``).
        size: Width and height of the picture in pixels.
        margin: Extra room around the canvas, as a fraction of ``canvas``.

    Raises:
        ValueError: for an unknown ``render_mode`` or a bad ``fps``, ``size`` or ``margin``.
        gymnasium.error.DependencyNotInstalled: if pygame is missing.
    """

    def __init__(
        self,
        config: ODGConfig,
        render_mode: str,
        fps: int | float = 10,
        size: int = 600,
        margin: float = 0.15,
    ) -> None:
        if not isinstance(config, ODGConfig):
            raise TypeError(f"config must be an ODGConfig, got {type(config).__name__}")
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        if isinstance(fps, bool) or not isinstance(fps, int | float) or not fps > 0:
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        if isinstance(size, bool) or not isinstance(size, int) or size < 64:
            raise ValueError(f"size must be an integer >= 64 pixels, got {size!r}")
        if isinstance(margin, bool) or not isinstance(margin, int | float) or not 0.0 <= margin <= 1.0:
            raise ValueError(f"margin must be a number in [0, 1], got {margin!r}")
        self.pygame = _import_pygame()
        self.config = config
        self.render_mode = render_mode
        self.fps = float(fps)
        self.size = size
        self.view = float(config.canvas) * (1.0 + float(margin))
        # Status band, legend band, and the square viewport between them (pixels).
        self.top = max(14, size // 26) + 10
        self.bottom = max(10, size // 40) + 12
        self.side = size - self.top - self.bottom
        self.left = (size - self.side) // 2
        self._font: Any = None
        self._small_font: Any = None
        self._window: Any = None
        self._clock: Any = None
        self._surface: Any = None

    # ------------------------------------------------------------------ geometry
    def to_pixels(self, points: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
        """World coordinates ``(..., 2)`` to pixel coordinates (y up in the world, down on screen)."""
        p = np.asarray(points, dtype=np.float64)
        scale = self.side / (2.0 * self.view)
        x = self.left + (p[..., 0] + self.view) * scale
        y = self.top + (self.view - p[..., 1]) * scale
        return np.stack([x, y], axis=-1)

    def _scale(self, length: float) -> float:
        return float(length) * self.side / (2.0 * self.view)

    # ------------------------------------------------------------------ drawing
    def _fonts(self) -> tuple[Any, Any]:
        if self._font is None:
            pg = self.pygame
            pg.font.init()
            # ``Font(None, ...)`` is the font bundled with pygame: no system fonts needed headless.
            self._font = pg.font.Font(None, max(14, self.size // 26))
            self._small_font = pg.font.Font(None, max(10, self.size // 40))
        return self._font, self._small_font

    def draw(self, world: WorldView) -> Any:
        """Draw ``world`` on an off-screen ``pygame.Surface`` and return it."""
        if not isinstance(world, WorldView):
            raise TypeError(f"world must be a WorldView, got {type(world).__name__}")
        pg = self.pygame
        if self._surface is None:
            self._surface = pg.Surface((self.size, self.size))
        surf = self._surface
        surf.fill(COLORS["background"])
        font, small = self._fonts()

        viewport = pg.Rect(self.left, self.top, self.side, self.side)
        surf.set_clip(viewport)
        c = self.config.canvas
        top_left = self.to_pixels(np.array([-c, c]))
        side = self._scale(2.0 * c)
        pg.draw.rect(surf, COLORS["canvas"], pg.Rect(*top_left.round(), round(side), round(side)), width=1)

        tx, ty = self.to_pixels(world.target)
        self._disc(surf, COLORS["target"], (tx, ty), max(2.0, self._scale(world.target_radius)))

        # Frozen agents first, so that live agents passing over them stay visible.
        order = np.argsort(world.alive, kind="stable")
        pix = self.to_pixels(world.positions)
        x0, y0 = float(self.left), float(self.top)
        x1, y1 = x0 + self.side - 1.0, y0 + self.side - 1.0
        for i in order:
            alive = bool(world.alive[i])
            kind = "attacker" if world.team[i] == 1 else "defender"
            colour = COLORS[kind] if alive else COLORS["frozen"]
            r = max(2.0, self._scale(world.radius[i]))
            x, y = pix[i]
            outside = not (x0 <= x <= x1 and y0 <= y <= y1)
            if outside:
                # Off the view: pin to the edge, drawn hollow (see the module docstring).
                x, y = float(np.clip(x, x0 + r, x1 - r)), float(np.clip(y, y0 + r, y1 - r))
                pg.draw.circle(surf, colour, (x, y), r, width=max(1, round(r / 3)))
                continue
            self._disc(surf, colour, (x, y), r)
            if not alive:
                # A ring in the team's colour tells whose agent froze there.
                pg.draw.circle(surf, COLORS[kind], (x, y), r, width=max(1, round(r / 5)))
            name = world.agent_names[i]
            label = small.render(name.rsplit("_", 1)[-1], True, COLORS["label"])
            surf.blit(label, label.get_rect(center=(x, y)))

        surf.set_clip(None)
        pg.draw.rect(surf, COLORS["frame"], viewport, width=1)
        live_d = int(np.sum(world.alive & (world.team == 0)))
        live_a = int(np.sum(world.alive & (world.team == 1)))
        status = (
            f"step {world.step}/{self.config.max_cycles}   "
            f"defenders {live_d}/{self.config.n_defenders}   attackers {live_a}/{self.config.n_attackers}"
        )
        surf.blit(font.render(status, True, COLORS["text"]), (8, 6))
        self._legend(surf, small)
        outcome = _OUTCOME_TEXT.get(world.outcome, world.outcome)
        if outcome:
            text = font.render(outcome, True, COLORS["text"])
            surf.blit(text, text.get_rect(topright=(self.size - 8, 6)))
        return surf

    def _disc(self, surf: Any, colour: tuple[int, int, int], centre: tuple[float, float], r: float) -> None:
        draw = self.pygame.draw
        # aacircle (pygame-ce >= 2.4) gives smooth edges; plain circle elsewhere.
        (draw.aacircle if hasattr(draw, "aacircle") else draw.circle)(surf, colour, centre, r)

    def _legend(self, surf: Any, font: Any) -> None:
        x, y = 10.0, self.size - self.bottom / 2.0
        for key, text in (
            ("defender", "defender"),
            ("attacker", "attacker"),
            ("frozen", "crashed"),
            ("target", "target"),
        ):
            self._disc(surf, COLORS[key], (x + 5, y), 5.0)
            label = font.render(text, True, COLORS["text"])
            surf.blit(label, label.get_rect(midleft=(x + 14, y)))
            x += 14 + label.get_width() + 16
        hint = font.render("hollow: off view", True, COLORS["text"])
        surf.blit(hint, hint.get_rect(midright=(self.size - 10, y)))

    def render(self, world: WorldView) -> NDArray[np.uint8] | None:
        """Draw ``world``: a ``(size, size, 3)`` uint8 frame for ``"rgb_array"``, ``None`` for ``"human"``."""
        surf = self.draw(world)
        pg = self.pygame
        if self.render_mode == "rgb_array":
            # surfarray is (W, H, 3); images are (H, W, 3).
            return np.ascontiguousarray(np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)), dtype=np.uint8)
        if self._window is None:
            pg.display.init()
            pg.display.set_caption(f"ODG {self.config.n_defenders}v{self.config.n_attackers}")
            self._window = pg.display.set_mode((self.size, self.size))
            self._clock = pg.time.Clock()
        self._window.blit(surf, (0, 0))
        pg.event.pump()
        pg.display.update()
        self._clock.tick(self.fps)
        return None

    def close(self) -> None:
        """Close the window (if any) and release pygame's display."""
        if self._window is not None:
            self.pygame.display.quit()
            self._window = None
            self._clock = None
        self._surface = None


class LazyRenderer:
    """The render plumbing the env classes share: a :class:`Renderer` made on first use.

    Without a render mode, :meth:`frame` warns (Gymnasium's convention) and returns None.

    Args:
        config: The game.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        fps: Frame rate of the ``"human"`` window.
        hint: Where the user should have passed ``render_mode`` (for the warning).
    """

    def __init__(self, config: ODGConfig, render_mode: str | None, fps: float, hint: str) -> None:
        self.config = config
        self.render_mode = render_mode
        self.fps = fps
        self.hint = hint
        self._renderer: Renderer | None = None

    def frame(self, world: WorldView) -> NDArray[np.uint8] | None:
        """Draw ``world``: an RGB array in ``"rgb_array"`` mode, None otherwise."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "You are calling render method without specifying any render mode. "
                f'Pass render_mode="rgb_array" or "human" {self.hint}.'
            )
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.config, self.render_mode, fps=self.fps)
        return self._renderer.render(world)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
