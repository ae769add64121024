"""What every camera motion implements, and what a move reports.

The state machine talks to a ``CameraMotion`` for GOHOME and GOTONEXTPOSE. A motion may fail to
reach a target (``MotionResult.reached`` False, with a reason); it may also reach a nearby pose
instead of the exact target (a fallback), which it reports in ``info``. A motion with a body
(an arm) returns that body's meshes so the camera can render it and the self filter remove it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
import trimesh

if TYPE_CHECKING:
    pass


FloatArray = npt.NDArray[np.float64]


#: The seed's home camera position (GOHOME), world frame, [m].
HOME_POSITION_WORLD = (0.14, 0.0, 0.94)


@dataclass(frozen=True)
class MotionResult:
    """Outcome of one move.

    Attributes:
        reached: True when the camera is at the target or at a documented fallback pose.
        T_world_cam: (4, 4) the camera pose after the move (the old pose when not reached).
        reason: why the move failed, ``""`` on success.
        info: motion-specific numbers, JSON-ready (planning time, path length, attempts,
            which fallback was used).
    """

    reached: bool
    T_world_cam: FloatArray
    reason: str = ""
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class CameraMotion(Protocol):
    """Moves the eye-in-hand camera. ``name`` goes into the episode record."""

    name: str

    def move_to(
        self, T_world_cam_target: FloatArray, *, look_at_world: FloatArray | None = None
    ) -> MotionResult:
        """Move the camera to ``T_world_cam_target`` (optical frame).

        ``look_at_world`` is the point the target looks at (the view-sphere centre); a motion
        that cannot reach the target may use it to look for a nearby view of the same point.
        """
        ...

    def body_meshes_world(self) -> Sequence[trimesh.Trimesh]:
        """The moving body's meshes at its current pose, world frame (empty for none)."""
        ...

    def summary(self) -> dict[str, Any]:
        """Totals over the moves so far (``robot``, ``moves``, ``unreachable``, path lengths,
        times), JSON-ready, for the episode record."""
        ...

