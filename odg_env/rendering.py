"""Deprecated: moved to :mod:`odg_env.render.renderer`; this shim re-exports its names and will be removed."""

from odg_env._moved import warn_moved
from odg_env.render.renderer import COLORS, RENDER_MODES, LazyRenderer, Renderer

__all__ = ["COLORS", "RENDER_MODES", "LazyRenderer", "Renderer"]

warn_moved(__name__)
