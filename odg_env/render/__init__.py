"""Rendering (needs the ``render`` extra: pygame-ce, imageio, pillow; imported lazily).

- :mod:`odg_env.render.renderer`: the top-down pygame picture of one world;
- :mod:`odg_env.render.gif`: one episode as an animated GIF.
"""
