"""A read-only snapshot of one world, for users, renderers and evaluation code."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from odg_env.sim.state import OUTCOMES

if TYPE_CHECKING:
    from odg_env.sim.batched import BatchedODG


@dataclass(frozen=True)
class WorldView:
    """The state of one world as read-only host numpy arrays (copies: later steps do not change them).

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
        host = sim.backend.to_numpy

        def frozen(a: Any, dtype: Any = None) -> Any:
            out = np.array(host(a) if not isinstance(a, np.ndarray) else a, dtype=dtype, copy=True)
            out.flags.writeable = False
            return out

        s = sim.current_state
        return cls(
            positions=frozen(s.pos[world], np.float64),
            velocities=frozen(s.vel[world], np.float64),
            alive=frozen(s.alive[world], bool),
            team=frozen(sim.params.team),
            radius=frozen(sim.radius),
            target=frozen(s.target[world], np.float64),
            target_radius=sim.config.target_radius,
            step=int(s.steps[world]),
            outcome=OUTCOMES[int(s.outcome[world])],
            agent_names=tuple(sim.config.agent_names),
        )
