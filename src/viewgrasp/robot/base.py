"""What every camera motion implements, and what a move reports.

The state machine talks to a ``CameraMotion`` for GOHOME and GOTONEXTPOSE. A motion may fail to
reach a target (``MotionResult.reached`` False, with a reason); it may also reach a nearby pose
instead of the exact target (a fallback), which it reports in ``info``. A motion with a body
(an arm) returns that body's meshes so the camera can render it and the self filter remove it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
import trimesh

from ..geometry import quantise_pose

if TYPE_CHECKING:
    pass


FloatArray = npt.NDArray[np.float64]


#: The seed's home camera position (GOHOME), world frame, [m].
HOME_POSITION_WORLD = (0.14, 0.0, 0.94)


#: The camera pose a move reports, rounded to this: the Panda's repeatability is +-0.1 mm, and
#: 0.1 mrad moves a point 0.05 mm at the view sphere's 0.5 m.
POSE_STEP_M: Final = 1e-4
POSE_STEP_RAD: Final = 1e-4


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

    def on_grid(self) -> MotionResult:
        """This result with its pose on the grid a real arm resolves (``POSE_STEP_*``), so that
        the last-bit differences of IK and forward kinematics between machines (BLAS kernels,
        libm) end here instead of moving the next image."""
        T = np.asarray(self.T_world_cam, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            return self
        T = quantise_pose(T, step_m=POSE_STEP_M, step_rad=POSE_STEP_RAD)
        return MotionResult(self.reached, T, self.reason, self.info)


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

    def mounted_meshes_cam(self) -> Sequence[trimesh.Trimesh]:
        """The body's meshes rigid in the camera's frame, in that frame (the same at every
        pose; not among ``body_meshes_world``; empty for none)."""
        ...

    def summary(self) -> dict[str, Any]:
        """Totals over the moves so far (``robot``, ``moves``, ``unreachable``, path lengths,
        times), JSON-ready, for the episode record."""
        ...

