"""Batched dynamics kernels: soft contact forces and semi-implicit Euler integration.

All functions are pure and work on arrays with a leading batch axis ``B`` (worlds) and an agent axis
``N``. They follow the MPE physics (``mpe2/_mpe_utils/core.py``) exactly, in this order within one step:

1. ``force = clip(action, -1, 1) * max_force`` for every live agent (zero for frozen ones);
2. ``force += contact forces`` computed at the positions *before* the step;
3. ``v <- v * (1 - damping)``; ``v <- v + force / mass * dt``; ``v`` clipped to ``max_speed``;
4. ``p <- p + v * dt`` (semi-implicit: the new velocity moves the agent).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def pairwise_offsets(pos: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Offsets ``pos_i - pos_j`` and centre distances of every pair.

    Args:
        pos: ``(B, N, 2)`` positions.

    Returns:
        ``(B, N, N, 2)`` offsets and ``(B, N, N)`` distances.
    """
    delta = pos[:, :, None, :] - pos[:, None, :, :]
    dist = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2)
    return delta, dist


def soft_contact(
    delta: FloatArray, dist: FloatArray, dist_min: FloatArray, stiffness: float, margin: float
) -> FloatArray:
    """MPE's soft contact force ``stiffness * delta / dist * softplus(-(dist - dist_min) / margin) * margin``.

    ``delta`` is ``(..., 2)``, ``dist`` and ``dist_min`` broadcast to ``delta.shape[:-1]``. A pair at
    the same centre (``dist == 0``) gets no force rather than a NaN.
    """
    penetration = np.logaddexp(0.0, -(dist - dist_min) / margin) * margin
    scale = stiffness * penetration / np.where(dist > 0.0, dist, np.inf)
    return delta * scale[..., None]


def contact_forces(
    delta: FloatArray,
    dist: FloatArray,
    alive: BoolArray,
    soft_pairs: BoolArray,
    radius_sum: FloatArray,
    stiffness: float,
    margin: float,
) -> FloatArray:
    """Net soft contact force on every agent from every other live agent it may touch softly.

    Args:
        delta: ``(B, N, N, 2)`` offsets ``pos_i - pos_j``.
        dist: ``(B, N, N)`` distances.
        alive: ``(B, N)`` live agents; frozen agents neither exert nor receive forces.
        soft_pairs: ``(N, N)`` pairs that push each other (the diagonal is false).
        radius_sum: ``(N, N)`` sums of radii.

    Returns:
        ``(B, N, 2)`` forces.
    """
    pair_force = soft_contact(delta, dist, radius_sum, stiffness, margin)
    active = soft_pairs[None] & alive[:, :, None] & alive[:, None, :]
    return np.einsum("bij,bijk->bik", active.astype(np.float64), pair_force)


def integrate(
    pos: FloatArray,
    vel: FloatArray,
    force: FloatArray,
    movable: BoolArray,
    inv_mass: FloatArray,
    max_speed: FloatArray,
    dt: float,
    damping: float,
) -> tuple[FloatArray, FloatArray]:
    """One semi-implicit Euler step with MPE's damping and speed clipping.

    Args:
        pos, vel, force: ``(B, N, 2)``.
        movable: ``(B, N)``; agents that are not movable keep their position and velocity.
        inv_mass, max_speed: ``(N,)`` per-agent constants.

    Returns:
        New ``(pos, vel)``.
    """
    new_vel = vel * (1.0 - damping) + force * (inv_mass[:, None] * dt)
    speed = np.sqrt(new_vel[..., 0] ** 2 + new_vel[..., 1] ** 2)
    factor = np.minimum(1.0, max_speed / np.where(speed > 0.0, speed, np.inf))
    new_vel *= factor[..., None]
    keep = ~movable[..., None]
    new_pos = np.where(keep, pos, pos + new_vel * dt)
    return new_pos, np.where(keep, vel, new_vel)
