"""A read-only snapshot of one world, for users, renderers and evaluation code."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from odg_env.rules import OUTCOMES

if TYPE_CHECKING:
    from odg_env.core import BatchedODG


@dataclass(frozen=True)
class WorldView:
    """The state of one world as read-only arrays (copies: later steps do not change them).

    Attributes:
        positions: ``(N, 2)`` absolute positions in global agent order (defenders, then attackers).
        velocities: ``(N, 2)``.
        alive: ``(N,)`` bool; false for frozen (crashed) agents.
        team: ``(N,)`` int8, 0 for defenders and 1 for attackers.
        radius: ``(N,)`` agent radii.
        target: ``(2,)`` target position.
        target_radius: radius of the target.
        step: steps taken in this episode.
        outcome: ``"running"``, ``"attackers_win"``, ``"defenders_win"`` or ``"timeout"``.
        agent_names: names in global order.
    """

    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    alive: NDArray[np.bool_]
    team: NDArray[np.int8]
    radius: NDArray[np.float64]
    target: NDArray[np.float64]
    target_radius: float
    step: int
    outcome: str
    agent_names: tuple[str, ...]

    @classmethod
    def from_sim(cls, sim: BatchedODG, world: int = 0) -> WorldView:
        """Snapshot world ``world`` of a batched simulator."""

        def frozen(a: NDArray[np.generic]) -> NDArray[np.generic]:
            a = np.array(a, copy=True)
            a.flags.writeable = False
            return a

        return cls(
            positions=frozen(sim.pos[world]),  # type: ignore[arg-type]
            velocities=frozen(sim.vel[world]),  # type: ignore[arg-type]
            alive=frozen(sim.alive[world]),  # type: ignore[arg-type]
            team=frozen(sim.layout.team),  # type: ignore[arg-type]
            radius=frozen(sim.layout.radius),  # type: ignore[arg-type]
            target=frozen(sim.target[world]),  # type: ignore[arg-type]
            target_radius=sim.config.target_radius,
            step=int(sim.steps[world]),
            outcome=OUTCOMES[int(sim.outcome[world])],
            agent_names=tuple(sim.config.agent_names),
        )
